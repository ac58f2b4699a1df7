"""Type stubs of the helictl package (hand-written; see __init__.py for the docs)."""

import os
from pathlib import Path
from typing import Any, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

from ._errors import HelictlError as HelictlError
from ._errors import RunError as RunError
from ._errors import ScenarioError as ScenarioError

__version__: str

STATE_LABELS: List[str]
OUTPUT_LABELS: List[str]
INPUT_LABELS: List[str]

ScenarioLike = Union[str, os.PathLike[str], Mapping[str, Any]]
FloatArray = npt.NDArray[np.float64]

def column_names() -> List[str]:
    """The trace columns, in trace.csv order, then the diagnostics."""

def presets() -> Dict[str, str]:
    """The shipped scenario presets: {name: description}."""

class SimResult:
    """One run's trace (NumPy views, no copy), summary and resolved scenario."""

    transpose: bool
    metrics: Dict[str, Any]
    scenario: str
    success: bool
    message: str
    state_labels: List[str]
    output_labels: List[str]
    input_labels: List[str]
    def __init__(self, raw: Mapping[str, Any], transpose: bool = ...) -> None: ...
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
    def to_pandas(self) -> Any:
        """The trace as a pandas DataFrame."""

class Plant:
    """The 2-DOF helicopter plant: a preset name, a dict of [plant] keys, or a scenario's
    true plant (Plant.from_scenario)."""

    def __init__(self, params: Union[str, Mapping[str, Any]]) -> None: ...
    @staticmethod
    def from_scenario(scenario: ScenarioLike, set: Optional[Mapping[str, Any]] = ...) -> "Plant":
        """The true plant of a scenario (scale factors and disturbance included)."""
    def derivative(self, x: Sequence[float], v: Sequence[float], t: float = ...) -> FloatArray:
        """ẋ for state [θ, ψ, θ̇, ψ̇] and applied voltages [V_f, V_d] at time t."""
    @property
    def parameters(self) -> Dict[str, float]:
        """The parameters in use."""

class Controller:
    """One controller of a scenario behind the control path simulate uses."""

    def __init__(
        self,
        scenario: ScenarioLike,
        controller: Optional[str] = ...,
        case: Optional[str] = ...,
        set: Optional[Mapping[str, Any]] = ...,
    ) -> None: ...
    def step(
        self,
        t: float,
        measurement: Sequence[float],
        reference: Optional[Sequence[Sequence[float]]] = ...,
    ) -> Tuple[FloatArray, FloatArray]:
        """(u_cmd, u_applied) for the measurement [θ, ψ, θ̇, ψ̇] at time t."""
    def measure(self, x: Sequence[float]) -> FloatArray:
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
    controller: Optional[str] = ...,
    case: Optional[str] = ...,
    set: Optional[Mapping[str, Any]] = ...,
    *,
    transpose: bool = ...,
    allow_incomplete: bool = ...,
) -> SimResult:
    """Runs one controller of a scenario, as helictl run does."""

def sweep(
    sweep_file_or_dict: Union[str, os.PathLike[str], Mapping[str, Any]],
    jobs: Optional[int] = ...,
    shard: Optional[Tuple[int, int]] = ...,
) -> Any:
    """Runs a sweep; a pandas DataFrame (or a dict of arrays without pandas)."""

def paper(
    out: Union[str, os.PathLike[str]] = ...,
    set: Optional[Sequence[str]] = ...,
    quiet: bool = ...,
) -> Path:
    """Runs helictl paper --out OUT."""
