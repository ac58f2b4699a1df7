from typing import Any, Optional

__all__ = ["HelictlError", "ScenarioError", "RunError"]

class HelictlError(Exception):
    """Base class of the errors raised by helictl."""

class ScenarioError(HelictlError, ValueError):
    """Bad input; .field is the dotted path of the value at fault (or None)."""

    message: str
    field: Optional[str]
    def __init__(self, message: str, field: Optional[str] = ...) -> None: ...

class RunError(HelictlError, RuntimeError):
    """A run or step that could not be completed; .result is the partial SimResult."""

    message: str
    result: Any
    def __init__(self, message: str, result: Any = ...) -> None: ...
