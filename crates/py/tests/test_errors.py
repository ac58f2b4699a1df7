"""Bad input raises ScenarioError naming the field, with the command line's message; the
exceptions pickle; no panic reaches Python."""

from __future__ import annotations

import pickle
import subprocess

import pytest

import helictl

BAD = [
    ({"quantizer.epsilon": 1.5}, "quantizer.epsilon"),
    ({"controller.proposed.k11": float("nan")}, "controller.proposed.k11"),
    ({"sim.dration": 5}, "sim.dration"),
    ({"initial.q1": [0.05, 0.0]}, "initial.q1"),
    ({"sim.duration": 1e9}, "sim.duration"),
    ({"quantizer.kind": "nope"}, "quantizer.kind"),
]


@pytest.mark.parametrize("set_,field", BAD)
def test_bad_input_names_the_field(set_, field):
    with pytest.raises(helictl.ScenarioError) as e:
        helictl.simulate("paper-sim", set=set_)
    assert e.value.field == field
    assert field.split(".")[-1] in str(e.value)
    assert isinstance(e.value, ValueError)


def test_message_is_the_command_lines(helictl_bin):
    proc = subprocess.run(
        [helictl_bin, "check", "paper-sim", "--set", "quantizer.epsilon=1.5"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    with pytest.raises(helictl.ScenarioError) as e:
        helictl.simulate("paper-sim", set={"quantizer.epsilon": "1.5"})
    assert proc.stderr.strip() == f"error: {e.value}"


def test_other_bad_inputs():
    cases = [
        (lambda: helictl.simulate("no-such-preset"), "scenario"),
        (lambda: helictl.simulate("name = 'x'\n[sim\n"), None),
        (lambda: helictl.simulate("paper-sim", controller="nope"), "controller"),
        (lambda: helictl.Controller("paper-sim", set={"constraint.h": -1.0}), "constraint.h"),
        (lambda: helictl.Plant({"m": -1.0}), "plant.m"),
        (lambda: helictl.Plant("nope"), "plant.preset"),
        (lambda: helictl.sweep({"scenario": "paper-sim", "grid": [{"key": "x"}]}), None),
    ]
    for call, field in cases:
        with pytest.raises(helictl.ScenarioError) as e:
            call()
        if field is not None:
            assert e.value.field == field, (e.value, e.value.field)
    with pytest.raises(TypeError):
        helictl.simulate(42)
    with pytest.raises(TypeError):
        helictl.Controller("paper-sim").step(0.0, [0.0, 0.0])
    with pytest.raises(TypeError):
        helictl.Plant("paper").derivative([0.0] * 4, [0.0])


def test_non_finite_measurement_is_a_run_error_not_a_panic():
    c = helictl.Controller("paper-sim", controller="pd")
    with pytest.raises(helictl.RunError, match=r"measurement\[0\]"):
        c.step(0.0, [float("nan"), 0.0, 0.0, 0.0])
    with pytest.raises(helictl.ScenarioError) as e:
        c.step(float("inf"), [0.0] * 4)
    assert e.value.field == "t"


def test_exceptions_pickle():
    try:
        helictl.simulate("paper-sim", set={"quantizer.epsilon": 1.5})
    except helictl.ScenarioError as err:
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is helictl.ScenarioError
        assert str(back) == str(err) and back.field == err.field == "quantizer.epsilon"
        assert back.args == err.args
    else:
        pytest.fail("no error")
    e = helictl.RunError("boom")
    back = pickle.loads(pickle.dumps(e))
    assert type(back) is helictl.RunError and str(back) == "boom" and back.result is None
