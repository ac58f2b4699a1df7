"""The shapes of helictl's dicts (summary.json, SPEC §8), for type checkers: at run time
they are plain dicts."""

from __future__ import annotations

from typing import Any, Dict, List, Optional, TypedDict


class AxisMetrics(TypedDict):
    """The metrics of one axis (``metrics["theta"]``, ``metrics["psi"]``); see SPEC §8."""

    rms: float
    iae: float
    ise: float
    itae: float
    max_abs: float
    rms_last_half: float
    settling_time: Optional[float]
    control_energy: float
    command_energy: float
    switches: int
    switches_per_s: float
    saturated_fraction: float
    tv_per_s: float
    tv_per_s_start: float
    sign_changes_start: int
    u_ripple_rms: float
    v_ripple_rms: float
    v_tv_per_s: float


class Metrics(TypedDict):
    """``summary.json``'s ``metrics`` (what :func:`helictl.metrics` returns)."""

    theta: AxisMetrics
    psi: AxisMetrics
    settling_time: Optional[float]
    min_margin: float
    violations: int
    first_violation: Optional[float]
    duration: float
    samples: int


class Summary(TypedDict):
    """``summary.json`` of one run (:attr:`helictl.SimResult.metrics`)."""

    scenario: str
    controller: str
    kind: str
    complete: bool
    termination: Dict[str, Any]
    metrics: Metrics
    fixed_time_bound: Optional[float]
    controller_violations: int
    quantizer_switches: List[int]
    wall_time: float
    steps_per_second: float
    real_time_factor: float
    rhs_evals: int
