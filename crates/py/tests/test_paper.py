"""helictl.paper draws the report in this process, without the helictl program: the same
files as `helictl paper`, timing aside, and the command line's errors as exceptions."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

import helictl

TIMING = ("wall_time", "steps_per_second", "real_time_factor")


def test_the_report_in_process_is_the_command_lines(helictl_bin, tmp_path):
    # no program to find: neither HELICTL_BIN nor PATH leads to one
    child = subprocess.run(
        [
            sys.executable,
            "-c",
            "import helictl, sys; helictl.paper(sys.argv[1], set=['sim.duration=0.3'])",
            str(tmp_path / "py"),
        ],
        env={k: v for k, v in os.environ.items() if k != "HELICTL_BIN"} | {"PATH": ""},
        capture_output=True,
        text=True,
    )
    assert child.returncode == 0, child.stderr
    cli = tmp_path / "cli"
    subprocess.run(
        [helictl_bin, "-q", "paper", "--set", "sim.duration=0.3", "--out", str(cli)], check=True
    )
    py = tmp_path / "py"
    for name in ("report.html", "fig3.png", "claims.json", "claims.md", "feasibility.json"):
        assert (py / name).is_file(), name
    assert (py / "claims.json").read_bytes() == (cli / "claims.json").read_bytes()
    assert (py / "feasibility.json").read_bytes() == (cli / "feasibility.json").read_bytes()
    traces = sorted(p.relative_to(cli) for p in cli.rglob("trace.csv"))
    assert traces and traces == sorted(p.relative_to(py) for p in py.rglob("trace.csv"))
    for t in traces:
        assert (py / t).read_bytes() == (cli / t).read_bytes(), t
        a = json.loads((py / t).with_name("summary.json").read_text())
        b = json.loads((cli / t).with_name("summary.json").read_text())
        for k in TIMING:
            a.pop(k), b.pop(k)
        assert a == b, t


def test_bad_input_and_another_runs_folder_are_the_command_lines_errors(tmp_path):
    with pytest.raises(helictl.ScenarioError, match="quantizer.epsilon"):
        helictl.paper(tmp_path / "bad", set=["quantizer.epsilon=2"])
    run = tmp_path / "run"  # a run's files at the top: not a report's folder
    run.mkdir()
    (run / "summary.json").write_text("{}")
    with pytest.raises(helictl.ScenarioError, match="--force"):
        helictl.paper(run, set=["sim.duration=0.1"])
    assert not (run / "report.html").exists()
    helictl.paper(run, set=["sim.duration=0.1"], force=True)
    assert (run / "report.html").is_file() and not (run / "summary.json").exists()
