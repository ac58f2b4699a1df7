"""The native module (see helictl/__init__.py for the public API)."""

from typing import Any, Dict, List, Optional, Tuple

from . import Controller as Controller
from . import Plant as Plant

__version__: str

def simulate(
    scenario: Any, controller: Optional[str], case: Optional[str], set: Optional[Dict[str, Any]]
) -> Dict[str, Any]: ...
def sweep(sweep: Any, jobs: Optional[int], shard: Optional[Tuple[int, int]]) -> Tuple[List[str], List[Any]]: ...
def column_names() -> List[str]: ...
def presets() -> List[Tuple[str, str]]: ...
