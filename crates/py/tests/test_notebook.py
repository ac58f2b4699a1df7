"""What a notebook user expects: a saved run loads back, metrics of any trace equal the
summary's, a time index, the scenario's time base as attributes, compare, sweep progress,
and a clear ImportError without pandas."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import helictl


def _strip_timing(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in ("wall_time", "steps_per_second", "real_time_factor")}


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_load_reads_a_run_folder_back(fmt, helictl_bin, tmp_path):
    out = tmp_path / "run"
    subprocess.run(
        [helictl_bin, "-q", "run", "paper-exp", "--set", "sim.duration=2", "--format", fmt, "--out", str(out)],
        check=True,
    )
    r = helictl.load(out)
    live = helictl.simulate("paper-exp", set={"sim.duration": 2})
    for name in live.columns:
        if name in ("theta_hat_norm", "delta_hat") and fmt == "csv":
            continue  # not every trace.csv carries the diagnostics
        assert r[name].view(np.uint64).tolist() == live[name].view(np.uint64).tolist(), name
    assert r.scenario == live.scenario
    assert _strip_timing(r.metrics) == _strip_timing(live.metrics)
    assert (r.sample_period, r.substeps, r.integrator, r.duration) == (0.001, 1, "rk4", 2.0)
    assert r.initial_state.tolist() == live.initial_state.tolist()
    assert isinstance(r.metrics["metrics"]["theta"]["switches"], int)
    assert isinstance(r.metrics["metrics"]["samples"], int)
    assert r.success and r.message == "completed"
    with pytest.raises(helictl.ScenarioError) as e:
        helictl.load(tmp_path / "nothing-here")
    assert e.value.field == "dir"


def test_result_attributes_come_from_the_scenario():
    r = helictl.simulate(
        "paper-sim",
        controller="pd",
        set={"sim.duration": 0.5, "sim.substeps": 7, "initial.q1": [0.01, -0.02], "initial.q2": [0, 0.03]},
    )
    assert r.substeps == 7 and r.sample_period == 0.001 and r.duration == 0.5
    assert r.initial_state.tolist() == [0.01, -0.02, 0.0, 0.03]
    assert r.states[:, 0].tolist() == r.initial_state.tolist()


def test_to_pandas_time_index():
    pytest.importorskip("pandas")
    r = helictl.simulate("paper-sim", controller="pd", set={"sim.duration": 0.2})
    df = r.to_pandas(index="t")
    assert df.index.name == "t" and "t" not in df.columns
    assert df.index.to_numpy().tolist() == r.time.tolist()
    assert r.to_pandas().columns.tolist() == r.columns
    with pytest.raises(KeyError, match="nope"):
        r.to_pandas(index="nope")


def test_metrics_of_any_trace_equal_the_summary(tmp_path, helictl_bin):
    pd = pytest.importorskip("pandas")
    r = helictl.simulate("paper-exp", set={"sim.duration": 3})
    want = r.metrics["metrics"]
    assert helictl.metrics(r) == want
    df = r.to_pandas()
    assert helictl.metrics(df, "paper-exp", set={"sim.duration": 3}) == want
    # A Python loop's arrays, with angles instead of z1 and the scenario's c(t).
    arrays = {k: r[k] for k in ("t", "theta", "theta_d", "psi", "psi_d", "u1", "u2", "qu1", "qu2")}
    assert helictl.metrics(arrays, r.scenario) == want
    got = helictl.metrics({k: list(v) for k, v in arrays.items()}, r.scenario)
    assert got == want and isinstance(got["violations"], int)
    out = tmp_path / "run"
    subprocess.run([helictl_bin, "-q", "run", "paper-exp", "--set", "sim.duration=3", "--out", str(out)], check=True)
    assert helictl.metrics(out / "trace.csv") == json.loads((out / "summary.json").read_text())["metrics"]
    assert helictl.metrics(out) == want
    with pytest.raises(helictl.ScenarioError) as e:
        helictl.metrics({k: v for k, v in arrays.items() if k != "qu1"}, r.scenario)
    assert e.value.field == "qu1" and "`qu1`" in str(e.value)
    with pytest.raises(helictl.ScenarioError, match="`c`"):
        helictl.metrics(arrays)
    bad = dict(arrays, t=np.zeros(len(r)))
    with pytest.raises(helictl.ScenarioError, match="row 1, column `t`"):
        helictl.metrics(bad, r.scenario)
    assert pd is not None


def test_compare_gives_a_dataframe_of_metrics():
    pytest.importorskip("pandas")
    df = helictl.compare("paper-sim", ["pd", "proposed"], set={"sim.duration": 0.5})
    assert df.index.tolist() == ["pd", "proposed"]
    pd_run = helictl.simulate("paper-sim", controller="pd", set={"sim.duration": 0.5})
    assert df.loc["pd", "theta.rms"] == pd_run.metrics["metrics"]["theta"]["rms"]
    assert df.loc["pd", "kind"] == "pd"
    assert df.attrs["results"]["proposed"].to_pandas()["t"].iloc[-1] == pytest.approx(0.499)
    with pytest.raises(helictl.ScenarioError) as e:
        helictl.compare("paper-sim", ["nope"])
    assert e.value.field == "controller"


SWEEP = {
    "scenario": "paper-sim",
    "set": ["sim.duration=0.3"],
    "controllers": ["pd"],
    "grid": [{"key": "controller.pd.kp", "values": [[30, 30], [36, 36], [40, 40]]}],
}


def test_sweep_progress_callback_and_integer_counts():
    pytest.importorskip("pandas")
    seen = []
    df = helictl.sweep(SWEEP, jobs=1, progress=lambda done, total: seen.append((done, total)))
    assert seen and seen[-1] == (3, 3) and all(t == 3 for _, t in seen)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)
    assert df["theta.switches"].dtype == np.int64
    assert df["theta.rms"].dtype == np.float64


def test_sweep_progress_bar_with_tqdm(capsys):
    pytest.importorskip("pandas")
    pytest.importorskip("tqdm")
    helictl.sweep(SWEEP, jobs=1)
    assert "3/3" in capsys.readouterr().err


def test_without_pandas_sweep_and_to_pandas_raise_import_error():
    code = textwrap.dedent(
        """
        import sys
        sys.modules["pandas"] = None  # import pandas now raises ImportError
        import helictl
        for call in (lambda: helictl.sweep({"scenario": "paper-sim", "controllers": ["pd"]}),
                     lambda: helictl.simulate("paper-sim", set={"sim.duration": 0.1}).to_pandas()):
            try:
                call()
            except ImportError as e:
                assert "helictl[pandas]" in str(e), e
            else:
                raise SystemExit("no ImportError")
        print("ok")
        """
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.stdout.strip() == "ok", p.stderr
