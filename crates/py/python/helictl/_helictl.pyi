"""The native module (see helictl/__init__.py for the public API)."""

from typing import Any, Callable, Dict, List, Optional, Tuple

from . import Controller as Controller
from . import Plant as Plant

__version__: str
__all__ = [
    "simulate",
    "compare",
    "load",
    "metrics",
    "metric_input_columns",
    "sweep",
    "paper",
    "column_names",
    "presets",
    "Plant",
    "Controller",
    "__version__",
]

def simulate(
    scenario: Any,
    controller: Any = None,
    case: Optional[str] = None,
    set: Optional[Dict[str, Any]] = None,
    name: Optional[str] = None,
) -> Dict[str, Any]: ...
def compare(
    scenario: Any,
    controllers: Optional[List[Any]] = None,
    case: Optional[str] = None,
    set: Optional[Dict[str, Any]] = None,
) -> List[Dict[str, Any]]: ...
def load(dir: Any) -> Dict[str, Any]: ...
def metrics(
    columns: Optional[Dict[str, Any]] = None,
    path: Any = None,
    scenario: Any = None,
    set: Optional[Dict[str, Any]] = None,
    sample_period: Optional[float] = None,
) -> str: ...
def metric_input_columns() -> List[str]: ...
def sweep(
    sweep: Any,
    jobs: Optional[int] = None,
    shard: Optional[Tuple[int, int]] = None,
    progress: Optional[Callable[[int, int], Any]] = None,
    controller: Optional[Callable[[], Any]] = None,
    name: Optional[str] = None,
) -> Tuple[List[str], List[Any], List[str]]: ...
def paper(out: str, sets: List[str], force: bool = False, quiet: bool = True) -> None: ...
def column_names() -> List[str]: ...
def presets() -> List[Tuple[str, str]]: ...
