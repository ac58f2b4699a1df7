"""simulate() gives the command line's numbers, bit for bit, and the SimResult API."""

from __future__ import annotations

import csv
import json
import pickle
import subprocess
from pathlib import Path

import numpy as np
import pytest

import helictl

CONTROLLERS = ["proposed", "pd", "finite-time"]


def read_trace(path: Path) -> dict:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    # Python's float() reads Rust's shortest round-trip text back to the same double.
    data = np.array([[float(c) for c in r] for r in body]).T
    return {name: data[i] for i, name in enumerate(header)}


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_trace_matches_cli_bit_for_bit(controller, helictl_bin, tmp_path):
    out = tmp_path / controller
    subprocess.run(
        [helictl_bin, "--quiet", "run", "paper-sim", "--controller", controller, "--out", str(out)],
        check=True,
    )
    cli = read_trace(out / "trace.csv")
    r = helictl.simulate("paper-sim", controller=controller)
    assert list(cli) == r.columns
    assert len(r) == 20000
    for name, col in cli.items():
        assert col.view(np.uint64).tolist() == r[name].view(np.uint64).tolist(), name
    assert r.scenario == (out / "scenario.toml").read_text()
    summary = json.loads((out / "summary.json").read_text())
    for key in ("wall_time", "steps_per_second", "real_time_factor"):
        summary.pop(key)
        r.metrics.pop(key)
    assert summary == r.metrics


def test_result_layout_is_views_of_one_block():
    r = helictl.simulate("paper-sim", controller="pd", set={"sim.duration": 1})
    n = 1000
    assert r.time.shape == (n,)
    assert r.states.shape == (4, n) and r.outputs.shape == (2, n) and r.inputs.shape == (2, n)
    assert r.state_labels == ["theta", "psi", "theta_dot", "psi_dot"]
    assert r.output_labels == ["theta", "psi"]
    assert r.input_labels == ["qu1", "qu2"]
    assert np.array_equal(r.states[0], r["theta"]) and np.array_equal(r.inputs[1], r["qu2"])
    # No copies: every array is a view of the block NumPy received from Rust.
    base = r["t"].base
    for a in (r.time, r.states, r.outputs, r.inputs, r["z11"]):
        assert a.base is base
    assert base.shape == (16, n) and base.base is not None  # NumPy holds the Rust buffer
    t = helictl.simulate("paper-sim", controller="pd", set={"sim.duration": 1}, transpose=True)
    assert t.states.shape == (n, 4) and t.inputs.shape == (n, 2)
    assert np.array_equal(t.states, r.states.T)
    time, y = r
    assert np.array_equal(time, r.time) and np.array_equal(y, r.outputs)
    assert r.success and r.message == "completed"
    assert r.metrics["controller"] == "pd" and "theta" in r.metrics["metrics"]
    assert "z11" in r and "nope" not in r
    with pytest.raises(KeyError, match="z11"):
        r["nope"]
    pd = pytest.importorskip("pandas")
    df = r.to_pandas()
    assert isinstance(df, pd.DataFrame) and list(df.columns) == helictl.column_names()
    assert np.array_equal(df["u1"].to_numpy(), r["u1"])
    back = pickle.loads(pickle.dumps(r))
    assert np.array_equal(back.states, r.states) and back.metrics == r.metrics


def test_every_scenario_form_gives_the_same_run(repo_root, tmp_path):
    text = (repo_root / "scenarios" / "paper-sim.toml").read_text()
    path = tmp_path / "s.toml"
    path.write_text(text)
    short = {"sim.duration": 0.5}
    ref = helictl.simulate("paper-sim", set=short)
    forms = [str(path), path, text]
    tomllib = pytest.importorskip("tomllib") if __import__("sys").version_info >= (3, 11) else None
    if tomllib is not None:
        forms.append(tomllib.loads(text))
    for form in forms:
        r = helictl.simulate(form, set=short)
        assert np.array_equal(r.states, ref.states), type(form)
    # `set` values as text are read as --set reads them.
    a = helictl.simulate("paper-sim", controller="pd", set={"sim.duration": "0.5", "quantizer.kind": "none"})
    b = helictl.simulate("paper-sim", controller="pd", set={"sim.duration": 0.5, "quantizer.kind": "none"})
    assert np.array_equal(a.inputs, b.inputs)
    np.testing.assert_array_equal(a.inputs[0], np.clip(a["u1"], -24, 24))


def test_cases_and_incomplete_runs():
    with pytest.raises(helictl.ScenarioError) as e:
        helictl.simulate("paper-ic")
    assert e.value.field == "case"
    r = helictl.simulate("paper-ic", case="q0=0.30", set={"sim.duration": 0.2})
    assert r.metrics["scenario"] == "paper-ic/q0=0.30"
    # A diverging run: a disturbance that overflows the state within the first sample.
    bad = {
        "sim.duration": 5,
        "true_plant.disturbance": {"kind": "constant", "value": [1e306, 1e306]},
    }
    with pytest.raises(helictl.RunError) as e:
        helictl.simulate("paper-sim", controller="pd", set=bad)
    partial = e.value.result
    assert partial is not None and not partial.success and "non-finite" in partial.message
    assert len(partial) == 1 and partial.time.shape == (1,)
    again = pickle.loads(pickle.dumps(e.value))
    assert isinstance(again, helictl.RunError) and str(again) == str(e.value)
    r = helictl.simulate("paper-sim", controller="pd", set=bad, allow_incomplete=True)
    assert not r.success and len(r) == len(partial)
