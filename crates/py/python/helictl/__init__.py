"""helictl from Python: nonlinear adaptive control of a 2-DOF helicopter.

Every number comes from the helictl Rust crates (the same code as the ``helictl`` command
line); this package only passes arguments in and hands the results to NumPy.

- :func:`simulate` runs one controller of a scenario (shaped like python-control's
  ``input_output_response``) and returns a :class:`SimResult`; :func:`compare` runs several
  and returns a DataFrame of their metrics; :func:`load` reads a saved run back.
- :class:`Plant` and :class:`Controller` let a loop written in Python (a rig's HIL API)
  use the plant model and the controller, one sample period at a time.
- :func:`metrics` computes the summary metrics (SPEC §8) of any trace: a file, a
  DataFrame, arrays of a Python loop.
- :func:`sweep` runs a grid / Monte Carlo sweep in parallel and returns a DataFrame.
- Your own controller in Python (a callable ``f(t, y, ref)`` or an object with ``step``)
  runs in helictl's loop: ``simulate(scenario, controller=obj)``, ``compare(scenario,
  controllers=["pd", obj])``, ``sweep(file, controller=factory)``.
- :func:`paper` runs ``helictl paper`` (figures and report).

Long calls release the GIL (a Python controller's run holds it), so threads (and Dask's
threaded workers) run in parallel, and a Ctrl-C stops them within a few milliseconds with a
plain ``KeyboardInterrupt``.
Errors: :class:`ScenarioError` (bad input, a ``ValueError`` with ``.field``) and
:class:`RunError` (a run that could not be completed); both pickle.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Callable, Dict, Iterator, List, Mapping, Optional, Protocol, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

from . import _helictl
from ._errors import HelictlError, RunError, ScenarioError
from ._types import AxisMetrics, Metrics, Summary
from ._helictl import Controller, Plant

__version__: str = _helictl.__version__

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

#: The state of the plant, rows of :attr:`SimResult.states`.
STATE_LABELS: List[str] = ["theta", "psi", "theta_dot", "psi_dot"]
#: The outputs (measured angles), rows of :attr:`SimResult.outputs`.
OUTPUT_LABELS: List[str] = ["theta", "psi"]
#: The inputs (applied voltages v_app = Q(sat(u_cmd)), trace columns qu1, qu2), rows of
#: :attr:`SimResult.inputs`.
INPUT_LABELS: List[str] = ["qu1", "qu2"]


def column_names() -> List[str]:
    """The trace columns of a :class:`SimResult`, in ``trace.csv`` order:
    ``t, theta, psi, theta_dot, psi_dot, theta_d, psi_d, z11, z12, c, u1, u2, qu1, qu2``
    then the diagnostics ``theta_hat_norm, delta_hat``."""
    return list(_helictl.column_names())


def presets() -> Dict[str, str]:
    """The shipped scenario presets: ``{name: description}``."""
    return dict(_helictl.presets())


class SimResult:
    """The result of :func:`simulate`: one run's trace, summary and resolved scenario.

    Arrays are views of one float64 block owned by NumPy (no copy was made): ``time``
    (n,), ``states`` (4, n: θ, ψ, θ̇, ψ̇), ``outputs`` (2, n: θ, ψ) and ``inputs`` (2, n:
    the applied voltages); with ``transpose=True`` the 2-D arrays are (n, signals). Every
    trace column is available by name: ``result["z11"]``, ``result["u1"]`` (the
    commanded voltage), ``result["c"]``.
    """

    def __init__(self, raw: Mapping[str, Any], transpose: bool = False) -> None:
        data: np.ndarray = raw["data"]
        self._data = data
        self._index: Dict[str, int] = {n: i for i, n in enumerate(raw["columns"])}
        self.transpose: bool = bool(transpose)
        #: Summary of the run (``summary.json``, SPEC §8): per-axis RMS, IAE, ISE, ITAE,
        #: max |z|, settling times, constraint margin and violations, control energy,
        #: quantizer switches, saturated fraction, wall time.
        self.metrics: Summary = json.loads(raw["summary"])
        #: The fully resolved scenario (``scenario.toml``): running it again gives the
        #: same trace bit for bit.
        self.scenario: str = raw["scenario"]
        #: Whether every sample was computed.
        self.success: bool = bool(raw["success"])
        #: How the run ended (``completed``, or the non-finite variable and time).
        self.message: str = raw["message"]
        self.state_labels: List[str] = list(STATE_LABELS)
        self.output_labels: List[str] = list(OUTPUT_LABELS)
        self.input_labels: List[str] = list(INPUT_LABELS)
        #: The scenario's sample period Ts (s), ``sim.sample_period``.
        self.sample_period: float = float(raw["sample_period"])
        #: The scenario's duration (s), ``sim.duration``.
        self.duration: float = float(raw["duration"])
        #: The integrator of the true plant, ``sim.integrator`` (``rk4`` or ``dopri5``).
        self.integrator: str = str(raw["integrator"])
        #: RK4 steps per sample period, ``sim.substeps``.
        self.substeps: int = int(raw["substeps"])
        #: The initial state [θ, ψ, θ̇, ψ̇] (rad, rad/s) of ``[initial]``, float64 (4,).
        self.initial_state: np.ndarray = raw["initial_state"]

    def _rows(self, start: int, stop: int) -> np.ndarray:
        block = self._data[start:stop]
        return block.T if self.transpose else block

    @property
    def time(self) -> np.ndarray:
        """Sample times t_k = k·Ts (s), shape (n,)."""
        return self._data[0]

    @property
    def states(self) -> np.ndarray:
        """True plant states θ, ψ (rad), θ̇, ψ̇ (rad/s): (4, n), or (n, 4) transposed."""
        return self._rows(1, 5)

    @property
    def outputs(self) -> np.ndarray:
        """Angles θ, ψ (rad): (2, n), or (n, 2) transposed."""
        return self._rows(1, 3)

    @property
    def inputs(self) -> np.ndarray:
        """Applied voltages V_f, V_d after saturation and quantization (V): (2, n), or
        (n, 2) transposed. The commanded voltages are ``result["u1"]``, ``result["u2"]``."""
        return self._rows(12, 14)

    @property
    def columns(self) -> List[str]:
        """Every trace column name (see :func:`column_names`)."""
        return list(self._index)

    def __getitem__(self, name: str) -> np.ndarray:
        """The trace column ``name`` (a view, shape (n,))."""
        try:
            return self._data[self._index[name]]
        except KeyError:
            raise KeyError(
                f"no trace column {name!r}; columns: {', '.join(self._index)}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __len__(self) -> int:
        return int(self._data.shape[1])

    def __iter__(self) -> Iterator[np.ndarray]:
        """``t, y = result``, as with python-control's responses."""
        return iter((self.time, self.outputs))

    def to_pandas(self, index: Optional[str] = None) -> Any:
        """The trace as a pandas DataFrame, one column per trace column; ``index="t"`` makes
        the sample time the index (any column name can be the index). Needs pandas
        (``pip install "helictl[pandas]"``)."""
        pd = _pandas("SimResult.to_pandas()")
        df = pd.DataFrame({n: self._data[i] for n, i in self._index.items()})
        if index is not None:
            if index not in self._index:
                raise KeyError(f"index={index!r}: no such trace column; columns: {', '.join(self._index)}")
            df = df.set_index(index)
        return df

    def __repr__(self) -> str:
        return (
            f"SimResult(scenario={self.metrics.get('scenario')!r}, "
            f"controller={self.metrics.get('controller')!r}, samples={len(self)}, "
            f"success={self.success})"
        )


ScenarioLike = Union[str, "os.PathLike[str]", Mapping[str, Any]]
#: A float64 NumPy array (the type of every array helictl returns).
FloatArray = npt.NDArray[np.float64]


def _pandas(what: str) -> Any:
    """pandas, or an ImportError saying how to install it."""
    try:
        import pandas as pd
    except ImportError as e:
        raise ImportError(
            f"{what} returns a pandas DataFrame and pandas is not installed: "
            'pip install "helictl[pandas]" (or: pip install pandas)'
        ) from e
    return pd


#: What a Python controller returns: the command ``[u_1, u_2]`` (V), any sequence or 1-D
#: array of two floats.
Command = Union[Sequence[float], FloatArray]


class StepController(Protocol):
    """A Python controller object: ``step(t, y, ref)`` once per sample (``t`` the sample
    time in s, ``y = [θ, ψ, θ̇, ψ̇]`` the measurement after the sensor model, ``ref = [θ_d,
    ψ_d, θ̇_d, ψ̇_d, θ̈_d, ψ̈_d]``, both fresh float64 arrays) returns ``[u_1, u_2]`` (V).
    An optional ``reset()`` is called once before the run. See ``docs/python.md``, "Your
    own controller in Python"."""

    def step(self, t: float, y: FloatArray, ref: FloatArray, /) -> Command: ...


#: A Python controller as a function: ``u = f(t, y, ref)`` (see :class:`StepController`).
ControllerFunction = Callable[[float, FloatArray, FloatArray], Command]
#: A Python controller: a :data:`ControllerFunction` or a :class:`StepController`.
ControllerLike = Union[ControllerFunction, StepController]


def _raise_from_controller(result: "SimResult", exc: BaseException) -> None:
    """A Python controller's exception, with the sample time and controller in the message
    and the original chained as ``__cause__``."""
    raise RunError(f"the run did not complete: {result.message}", result) from exc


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
    """Runs one controller of a scenario, as ``helictl run`` does (same numbers, bit for bit).

    Args:
        scenario: a preset name (``"paper-sim"``), a scenario file path, TOML text, or a dict
            of the scenario format.
        controller: the controller's name in the scenario (default: its first), or your own
            controller in Python, in place of the scenario's: a callable ``obj(t, y, ref)``
            or an object with ``obj.step(t, y, ref)`` and optionally ``obj.reset()``
            (called once before the run). ``y`` is the measurement ``[θ, ψ, θ̇, ψ̇]`` after
            the sensor model and ``ref`` the reference ``[θ_d, ψ_d, θ̇_d, ψ̇_d, θ̈_d, ψ̈_d]``
            (fresh float64 arrays each call); it returns ``[u_1, u_2]`` (V), any sequence
            or array of two floats, which goes through the actuator chain as a built-in's
            command does.
        case: the ``[[case]]`` to run (required when the scenario has cases).
        set: overrides ``{"key.path": value}``, the paths of ``--set``
            (``{"sim.duration": 5, "quantizer.kind": "none"}``); string values are read
            as ``--set`` reads them.
        name: the label of a Python controller (``summary["controller"]``, messages);
            default: its ``name`` or ``__name__`` attribute, else its class name.
        transpose: return the 2-D arrays as (time, signal).
        allow_incomplete: return a run that stopped early (``success`` False) instead of
            raising :class:`RunError`.

    Raises:
        ScenarioError: bad input (the message names the field; ``.field`` holds it).
        RunError: the run stopped early (a non-finite state; a Python controller's result
            of the wrong shape or not finite, or an exception it raised: the message names
            the controller and the sample time, and the exception is ``__cause__``);
            ``.result`` has the samples so far.

    A built-in runs with the GIL released; a Python controller's run holds it (the loop
    runs on the calling thread). A Ctrl-C stops either with ``KeyboardInterrupt``.
    """
    raw = _helictl.simulate(scenario, controller, case, dict(set) if set else None, name)
    result = SimResult(raw, transpose=transpose)
    exc = raw.get("exception")
    if exc is not None:
        _raise_from_controller(result, exc)
    if not result.success and not allow_incomplete:
        raise RunError(f"the run did not complete: {result.message}", result)
    return result


def compare(
    scenario: ScenarioLike,
    controllers: Optional[Sequence[Union[str, ControllerLike, Tuple[str, ControllerLike]]]] = None,
    case: Optional[str] = None,
    set: Optional[Mapping[str, Any]] = None,
) -> Any:
    """Runs every controller of a scenario (or those given, in that order) on one case, as
    ``helictl compare`` does, and returns a pandas DataFrame of their metrics: one row per
    controller (the index), the columns ``kind``, ``success`` and the metric columns of
    ``sweep.csv`` (``theta.rms``, …, ``violations``). ``df.attrs["results"]`` maps each
    controller to its :class:`SimResult`.

    ``controllers`` mixes names of the scenario's controllers, Python controllers (as for
    :func:`simulate`; labelled by their ``name`` or ``__name__`` attribute, else their class
    name) and ``(name, controller)`` pairs; two with one name are a :class:`ScenarioError`.
    A Python controller's row has ``kind`` ``custom``. An exception of a Python controller
    raises :class:`RunError` from it. Built-ins run with the GIL released; a Ctrl-C stops it.
    """
    pd = _pandas("helictl.compare")
    raws = _helictl.compare(
        scenario, list(controllers) if controllers is not None else None, case, dict(set) if set else None
    )
    results = {}
    rows = []
    for raw in raws:
        r = SimResult(raw)
        exc = raw.get("exception")
        if exc is not None:
            _raise_from_controller(r, exc)
        name = str(r.metrics["controller"])
        results[name] = r
        rows.append(_metric_row(r.metrics, name))
    df = pd.DataFrame(rows).set_index("controller")
    df.attrs["results"] = results
    return df


def _metric_row(summary: Mapping[str, Any], name: str) -> Dict[str, Any]:
    """A comparison row: the summary's metrics under ``sweep.csv``'s column names."""
    m = summary["metrics"]
    row: Dict[str, Any] = {"controller": name, "kind": summary["kind"], "success": summary["complete"]}
    for axis in ("theta", "psi"):
        for k, v in m[axis].items():
            row[f"{axis}.{k}"] = v
    for k in ("settling_time", "min_margin", "violations", "first_violation"):
        row[k] = m[k]
    row["controller_violations"] = summary["controller_violations"]
    row["fixed_time_bound"] = summary["fixed_time_bound"]
    return row


def load(dir: Union[str, "os.PathLike[str]"], *, transpose: bool = False) -> SimResult:
    """Reads a run's output folder (``helictl run --out DIR``, a ``compare`` controller's
    folder) back into a :class:`SimResult`: ``trace.csv`` or ``trace.parquet``,
    ``summary.json`` and ``scenario.toml``. The arrays are the file's numbers bit for bit.

    Raises:
        ScenarioError: a file is missing or unreadable (``.field`` is ``"dir"``), or the
            scenario does not load.
    """
    return SimResult(_helictl.load(dir), transpose=transpose)


TraceLike = Union[str, "os.PathLike[str]", SimResult, Mapping[str, Any], Any]


def metrics(
    trace: TraceLike,
    scenario: Optional[ScenarioLike] = None,
    *,
    set: Optional[Mapping[str, Any]] = None,
    sample_period: Optional[float] = None,
) -> Metrics:
    """The summary metrics of SPEC §8 (``summary.json``'s ``metrics``, the same function) of
    any trace, as a dict; counts (``switches``, ``violations``, ``samples``) are ints and an
    absent value (never settled) is None.

    Args:
        trace: a trace file (CSV or Parquet) or a run's folder; a pandas DataFrame or a dict
            of arrays named as the trace's columns; or a :class:`SimResult`. The columns
            used: ``t``; ``z11``, ``z12`` (or ``theta``, ``theta_d``, ``psi``, ``psi_d``);
            ``c`` (or a scenario for c(t)); ``u1``, ``u2``, ``qu1``, ``qu2``. Others are
            ignored.
        scenario: the scenario (preset, path, TOML text or dict, with ``set`` overrides) for
            the sample period, c(t), the settling band and v_max. Default: a trace file's
            ``scenario.toml`` beside it, a SimResult's own scenario, else none (the period
            from ``t``, the default band and limits).
        sample_period: overrides the period (s).

    Raises:
        ScenarioError: a column is missing or bad (``.field`` names it, the message names
            the column, or the line of a file).
    """
    sset = dict(set) if set else None
    if isinstance(trace, (str, os.PathLike)):
        text = _helictl.metrics(None, trace, scenario, sset, sample_period)
        result: Metrics = json.loads(text)
        return result
    if isinstance(trace, SimResult):
        if scenario is None:
            scenario = trace.scenario
        source: Any = {n: trace[n] for n in trace.columns}
    else:
        source = trace
    wanted = _helictl.metric_input_columns()
    columns: Dict[str, np.ndarray] = {}
    for name in wanted:
        if name in source:
            try:
                columns[name] = np.ascontiguousarray(np.asarray(source[name], dtype=np.float64)).reshape(-1)
            except (TypeError, ValueError) as e:
                raise ScenarioError(f"column `{name}`: not numbers ({e})", name) from None
    text = _helictl.metrics(columns, None, scenario, sset, sample_period)
    out: Metrics = json.loads(text)
    return out


ProgressLike = Union[None, bool, Callable[[int, int], Any]]


def _progress_callback(progress: ProgressLike) -> Tuple[Optional[Callable[[int, int], Any]], Any]:
    """The callback of ``sweep(progress=...)`` and the tqdm bar to close, if one was made."""
    if progress is False:
        return None, None
    if callable(progress):
        return progress, None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        if progress is True:
            raise ImportError('sweep(progress=True) needs tqdm: pip install "helictl[progress]"') from None
        return None, None
    bar = tqdm(total=0, unit="run", desc="sweep")

    def update(done: int, total: int) -> None:
        if bar.total != total:
            bar.total = total
            bar.refresh()
        bar.update(done - bar.n)

    return update, bar


def sweep(
    sweep_file_or_dict: Union[str, "os.PathLike[str]", Mapping[str, Any]],
    jobs: Optional[int] = None,
    shard: Optional[Tuple[int, int]] = None,
    *,
    progress: ProgressLike = None,
    controller: Optional[Callable[[], ControllerLike]] = None,
    name: Optional[str] = None,
) -> Any:
    """Runs a sweep (``helictl sweep``) and returns its rows, in run-id order, as a pandas
    DataFrame.

    Args:
        sweep_file_or_dict: a sweep file (see ``sweeps/README.md``) or a dict of the same
            format (a relative ``scenario`` path is then looked up in the working directory).
        jobs: worker threads (default: every core). Give 1 inside a Dask or
            multiprocessing worker that already runs one task per core, so that nested
            parallelism does not oversubscribe the machine.
        shard: ``(index, count)``: only the runs ``r`` with ``r % count == index``.
        progress: ``None`` (default) shows a tqdm bar when tqdm is installed; ``True``
            requires it; ``False`` shows nothing; a callable is called as
            ``progress(done, total)`` from the calling thread as runs finish.
        controller: a factory of Python controllers (see :func:`simulate`): the sweep runs
            it beside the file's ``controllers``, at every grid point and draw, each run
            with a fresh object from ``controller()``. The runs then go one at a time, in
            run-id order, on the calling thread (``jobs`` is not used); the rows are those
            of the same runs run alone. An exception of a controller stops the sweep and
            raises :class:`RunError` from it (the message names the run, the controller
            and the sample time).
        name: the Python controller's name in the ``controller`` column (default: the
            factory's ``name`` or ``__name__`` attribute, else its class name); it must
            not be one of the file's controllers.

    Returns:
        A pandas DataFrame with the columns of ``sweep.csv`` (run_id, shard, controller,
        the swept keys, every metric, status, message). Empty metric cells (no settling
        time, a failed run) are NaN; count metrics are int64 (nullable ``Int64`` where a
        run failed).

    Raises:
        ImportError: pandas is not installed (``pip install "helictl[pandas]"``).

    The GIL is released while the runs execute; a Ctrl-C stops the sweep (no run starts
    after it) and raises ``KeyboardInterrupt``.
    """
    pd = _pandas("helictl.sweep")
    src = sweep_file_or_dict
    if isinstance(src, Mapping):
        src = dict(src)
    callback, bar = _progress_callback(progress)
    try:
        names, cols, counts = _helictl.sweep(src, jobs, shard, callback, controller, name)
    finally:
        if bar is not None:
            bar.close()
    table: Dict[str, Any] = {}
    for n, c in zip(names, cols):
        if not isinstance(c, np.ndarray):
            table[n] = np.array(c, dtype=object)
        elif n in counts:
            table[n] = c.astype(np.int64) if not np.isnan(c).any() else pd.array(c, dtype="Int64")
        else:
            table[n] = c
    return pd.DataFrame(table, columns=names)


def paper(
    out: Union[str, "os.PathLike[str]"] = "out/paper",
    set: Optional[Sequence[str]] = None,
    quiet: bool = True,
    force: bool = False,
) -> Path:
    """Reproduces the paper's figures and report (``helictl paper --out OUT``), in this
    process: the runs, figures, tables and ``report.html`` are the command line's, bit for
    bit, and no ``helictl`` program is needed.

    ``set`` is a list of ``"key.path=value"`` overrides applied to every scenario; ``force``
    replaces another run's or sweep's files found in ``out`` (without it such a folder is
    refused, as on the command line). The GIL is released while it runs; a Ctrl-C stops it
    with ``KeyboardInterrupt``. Returns the output directory.

    Raises:
        ScenarioError: bad input (exit code 2 on the command line), with its message.
        RunError: a run did not complete (exit code 1).
    """
    _helictl.paper(os.fspath(out), list(set or []), force, quiet)
    return Path(os.fspath(out))
