"""A loop written in Python with Plant + Controller + RK4 reproduces simulate()."""

from __future__ import annotations

import numpy as np
import pytest

import helictl


def rk4(plant, x, v, t0, t1, substeps):
    """The classic RK4 of helictl-sim (integrate.rs), operation for operation."""
    h = (t1 - t0) / substeps
    ta = t0
    for i in range(1, substeps + 1):
        tb = t1 if i == substeps else t0 + i * h
        hh = tb - ta
        half = 0.5 * hh
        tm = ta + half
        k1 = plant.derivative(x, v, ta)
        k2 = plant.derivative(x + half * k1, v, tm)
        k3 = plant.derivative(x + half * k2, v, tm)
        k4 = plant.derivative(x + hh * k3, v, tb)
        x = x + hh * ((((-0.0 + (1.0 / 6.0) * k1) + (2.0 / 6.0) * k2) + (2.0 / 6.0) * k3) + (1.0 / 6.0) * k4)
        ta = tb
    return x


@pytest.mark.parametrize("controller", ["proposed", "pd", "finite-time"])
def test_python_loop_reproduces_simulate(controller):
    set_ = {"sim.duration": 5}
    ref = helictl.simulate("paper-sim", controller=controller, set=set_)
    plant = helictl.Plant.from_scenario("paper-sim")
    ctrl = helictl.Controller("paper-sim", controller=controller, set=set_)
    ts = ctrl.sample_period
    n = len(ref)
    x = np.array([0.01, 0.01, 0.01, 0.01])
    states = np.empty((4, n))
    u_cmd = np.empty((2, n))
    v_app = np.empty((2, n))
    for k in range(n):
        t = k * ts
        states[:, k] = x
        u, v = ctrl.step(t, ctrl.measure(x))
        u_cmd[:, k], v_app[:, k] = u, v
        x = rk4(plant, x, v, t, (k + 1) * ts, ref.substeps)
    np.testing.assert_allclose(states, ref.states, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v_app, ref.inputs, rtol=0, atol=1e-12)
    np.testing.assert_allclose(u_cmd, np.stack([ref["u1"], ref["u2"]]), rtol=1e-12, atol=1e-12)


def test_controller_reset_supplied_reference_and_plant():
    ctrl = helictl.Controller("paper-sim")
    assert ctrl.kind == "proposed" and ctrl.name == "proposed" and ctrl.sample_period == 0.001
    x = [0.01, 0.01, 0.01, 0.01]
    first = ctrl.step(0.0, x)
    ctrl.step(0.001, x)
    ctrl.reset()
    again = ctrl.step(0.0, x)
    assert np.array_equal(first[0], again[0]) and np.array_equal(first[1], again[1])
    # The scenario's reference at t = 0 is q_d = 0 with q̇_d = (π/18, π/12) (a sine).
    ctrl.reset()
    a = np.pi / 18, np.pi / 12
    supplied = ctrl.step(0.0, x, reference=([0.0, 0.0], [a[0], a[1]], [0.0, 0.0], [-a[0], -a[1]]))
    assert np.array_equal(supplied[0], first[0])
    ctrl.reset()
    other = ctrl.step(0.0, x, reference=([0.1, 0.1], [0.0, 0.0], [0.0, 0.0]))
    assert not np.array_equal(other[0], first[0])
    p = helictl.Plant("paper")
    q = helictl.Plant({"preset": "paper", "m": p.parameters["m"] * 1.1})
    assert q.parameters["m"] == pytest.approx(p.parameters["m"] * 1.1)
    d = p.derivative(x, [0.0, 0.0])
    assert d.shape == (4,) and d[0] == 0.01 and d[1] == 0.01
    assert helictl.Plant("quanser").parameters != p.parameters
