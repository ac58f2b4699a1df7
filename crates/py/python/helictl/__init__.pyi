"""Type stubs of the helictl package (hand-written; see __init__.py for the docs)."""

import os
from pathlib import Path
from typing import Any, Callable, Dict, Iterator, List, Mapping, Optional, Protocol, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt
import pandas as pd
from typing_extensions import final

from ._errors import HelictlError as HelictlError
from ._errors import RunError as RunError
from ._errors import ScenarioError as ScenarioError
from ._types import AxisMetrics as AxisMetrics
from ._types import Metrics as Metrics
from ._types import Summary as Summary

__version__: str
__all__ = [
    "AxisMetrics",
    "Controller",
    "HelictlError",
    "Metrics",
    "Plant",
    "RunError",
    "ScenarioError",
    "SimResult",
    "Summary",
    "column_names",
    "compare",
    "load",
    "metrics",
    "paper",
    "presets",
    "simulate",
    "sweep",
]

STATE_LABELS: List[str]
OUTPUT_LABELS: List[str]
INPUT_LABELS: List[str]

ScenarioLike = Union[str, os.PathLike[str], Mapping[str, Any]]
FloatArray = npt.NDArray[np.float64]
TraceLike = Union[str, os.PathLike[str], "SimResult", Mapping[str, Any], Any]
ProgressLike = Union[None, bool, Callable[[int, int], Any]]
Command = Union[Sequence[float], FloatArray]

class StepController(Protocol):
    """A Python controller object: step(t, y, ref) -> [u_1, u_2]; optionally reset()."""

    def step(self, t: float, y: FloatArray, ref: FloatArray, /) -> Command: ...

ControllerFunction = Callable[[float, FloatArray, FloatArray], Command]
ControllerLike = Union[ControllerFunction, StepController]

def column_names() -> List[str]:
    """The trace columns, in trace.csv order, then the diagnostics."""

def presets() -> Dict[str, str]:
    """The shipped scenario presets: {name: description}."""

class SimResult:
    """One run's trace (NumPy views, no copy), summary and resolved scenario."""

    transpose: bool
    metrics: Summary
    scenario: str
    success: bool
    message: str
    state_labels: List[str]
    output_labels: List[str]
    input_labels: List[str]
    sample_period: float
    duration: float
    integrator: str
    substeps: int
    initial_state: FloatArray
    def __init__(self, raw: Mapping[str, Any], transpose: bool = False) -> None: ...
    @property
    def time(self) -> FloatArray:
        """Sample times (s), shape (n,)."""
    @property
    def states(self) -> FloatArray:
        """θ, ψ, θ̇, ψ̇: (4, n), or (n, 4) transposed."""
    @property
    def outputs(self) -> FloatArray:
        """θ, ψ: (2, n), or (n, 2) transposed."""
    @property
    def inputs(self) -> FloatArray:
        """Applied voltages: (2, n), or (n, 2) transposed."""
    @property
    def columns(self) -> List[str]:
        """Every trace column name."""
    def __getitem__(self, name: str) -> FloatArray:
        """A trace column by name."""
    def __contains__(self, name: object) -> bool: ...
    def __len__(self) -> int: ...
    def __iter__(self) -> Iterator[FloatArray]:
        """t, y = result."""
    def to_pandas(self, index: Optional[str] = None) -> pd.DataFrame:
        """The trace as a pandas DataFrame; index="t" for a time index."""

@final
class Plant:
    """The 2-DOF helicopter plant: a preset name, a dict of [plant] keys, or a scenario's
    true plant (Plant.from_scenario)."""

    def __new__(cls, params: Union[str, Mapping[str, Any]]) -> "Plant": ...
    @staticmethod
    def from_scenario(scenario: ScenarioLike, set: Optional[Mapping[str, Any]] = None) -> "Plant":
        """The true plant of a scenario (scale factors and disturbance included)."""
    def derivative(self, x: npt.ArrayLike, v: npt.ArrayLike, t: float = 0.0) -> FloatArray:
        """ẋ for state [θ, ψ, θ̇, ψ̇] and applied voltages [V_f, V_d] at time t."""
    @property
    def parameters(self) -> Dict[str, float]:
        """The parameters in use."""

@final
class Controller:
    """One controller of a scenario behind the control path simulate uses."""

    def __new__(
        cls,
        scenario: ScenarioLike,
        controller: Optional[str] = None,
        case: Optional[str] = None,
        set: Optional[Mapping[str, Any]] = None,
    ) -> "Controller": ...
    def step(
        self,
        t: float,
        measurement: npt.ArrayLike,
        reference: Optional[Sequence[npt.ArrayLike]] = None,
    ) -> Tuple[FloatArray, FloatArray]:
        """(u_cmd, u_applied) for the measurement [θ, ψ, θ̇, ψ̇] at time t."""
    def measure(self, x: npt.ArrayLike) -> FloatArray:
        """The scenario's sensor model applied to the true state."""
    def reset(self) -> None:
        """Every internal state back to its start."""
    @property
    def sample_period(self) -> float:
        """Ts (s)."""
    @property
    def name(self) -> str:
        """The controller's name in the scenario."""
    @property
    def kind(self) -> str:
        """The controller's kind."""
    @property
    def scenario(self) -> str:
        """The resolved scenario (TOML)."""

def simulate(
    scenario: ScenarioLike,
    controller: Union[None, str, ControllerLike] = None,
    case: Optional[str] = None,
    set: Optional[Mapping[str, Any]] = None,
    *,
    name: Optional[str] = None,
    transpose: bool = False,
    allow_incomplete: bool = False,
) -> SimResult:
    """Runs one controller of a scenario, as helictl run does."""

def compare(
    scenario: ScenarioLike,
    controllers: Optional[Sequence[Union[str, ControllerLike, Tuple[str, ControllerLike]]]] = None,
    case: Optional[str] = None,
    set: Optional[Mapping[str, Any]] = None,
) -> pd.DataFrame:
    """Runs several controllers; a DataFrame of their metrics, one row each."""

def load(dir: Union[str, os.PathLike[str]], *, transpose: bool = False) -> SimResult:
    """A run's output folder read back."""

def metrics(
    trace: TraceLike,
    scenario: Optional[ScenarioLike] = None,
    *,
    set: Optional[Mapping[str, Any]] = None,
    sample_period: Optional[float] = None,
) -> Metrics:
    """The SPEC §8 metrics of any trace (summary.json's metrics)."""

def sweep(
    sweep_file_or_dict: Union[str, os.PathLike[str], Mapping[str, Any]],
    jobs: Optional[int] = None,
    shard: Optional[Tuple[int, int]] = None,
    *,
    progress: ProgressLike = None,
    controller: Optional[Callable[[], ControllerLike]] = None,
    name: Optional[str] = None,
) -> pd.DataFrame:
    """Runs a sweep; a pandas DataFrame of sweep.csv's rows."""

def paper(
    out: Union[str, os.PathLike[str]] = "out/paper",
    set: Optional[Sequence[str]] = None,
    quiet: bool = True,
    force: bool = False,
) -> Path:
    """Runs helictl paper --out OUT, in this process."""
