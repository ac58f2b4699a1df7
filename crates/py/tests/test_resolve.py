"""One resolve path: the same scenario input gives the same error, with the same field,
from Python as from the command line (and, in crates/capi/tests/abi.rs, from C)."""

from __future__ import annotations

import subprocess

import pytest

import helictl


@pytest.mark.parametrize(
    "scenario,set_,field",
    [
        ("paper-ic", {}, "case"),
        ("no-such-scenario", {}, "scenario"),
        ("paper-sim", {"controller.proposed.k11": -1.0}, "controller.proposed.k11"),
    ],
)
def test_python_and_the_command_line_report_one_error(helictl_bin, scenario, set_, field):
    with pytest.raises(helictl.ScenarioError) as e:
        helictl.simulate(scenario, set=set_)
    assert e.value.field == field
    args = [helictl_bin, "fly", scenario, "--rig", "sim", "--duration", "0.01", "-q"]
    for k, v in set_.items():
        args += ["--set", f"{k}={v}"]
    proc = subprocess.run(args, capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    assert str(e.value) in proc.stderr, (str(e.value), proc.stderr)
