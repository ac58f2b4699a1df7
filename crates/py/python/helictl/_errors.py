"""The exceptions of helictl. They pickle (Dask and Ray send them back to the client)."""

from __future__ import annotations

from typing import Any, Optional

__all__ = ["HelictlError", "ScenarioError", "RunError"]


class HelictlError(Exception):
    """Base class of the errors raised by helictl."""


class ScenarioError(HelictlError, ValueError):
    """Bad input: a scenario, override, plant, sweep or argument that does not load or
    validate.

    ``str(e)`` is the message the command line prints after ``error:``; ``e.field`` is the
    dotted path of the value at fault (``"quantizer.epsilon"``, ``"sim.dration"``,
    ``"controller"``, ``"scenario"``), or ``None`` when there is none (a TOML syntax error,
    whose message gives line and column).
    """

    def __init__(self, message: str, field: Optional[str] = None) -> None:
        super().__init__(message)
        self.message = message
        self.field = field

    def __reduce__(self) -> Any:
        return (type(self), (self.message, self.field))


class RunError(HelictlError, RuntimeError):
    """A run or controller step that could not be completed (a non-finite state or
    command, an internal error).

    ``e.result`` is the partial :class:`helictl.SimResult` when the error comes from
    :func:`helictl.simulate` (the samples up to the failure), else ``None``.
    """

    def __init__(self, message: str, result: Any = None) -> None:
        super().__init__(message)
        self.message = message
        self.result = result

    def __reduce__(self) -> Any:
        return (type(self), (self.message, self.result))
