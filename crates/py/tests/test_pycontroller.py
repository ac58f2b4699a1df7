"""Python controllers in helictl's own loop: simulate(controller=obj), compare with names
and objects mixed, sweep(controller=factory). A Python PD with the built-in PD's
arithmetic is the built-in `pd` bit for bit; a non-built-in law as Python and as a C
plugin gives the same trace; exceptions and bad commands name the controller and t."""

from __future__ import annotations

import math
import re
import shutil
import subprocess

import numpy as np
import pytest

import helictl

QUICK = {"sim.duration": 1.0}
DIAGNOSTICS = {"theta_hat_norm", "delta_hat"}


class PyPD:
    """Eq. 62 with the built-in PD's arithmetic, operation for operation
    (crates/core/src/controller/pd.rs): u = -K_p z1 - K_d ż1."""

    def __init__(self, kp=(36.0, 36.0), kd=(40.0, 40.0)):
        self.kp, self.kd = kp, kd
        self.resets = 0
        self.calls = 0
        self.seen = []

    def reset(self):
        self.resets += 1

    def step(self, t, y, ref):
        self.calls += 1
        self.seen.append((t, y, ref))
        return (
            -self.kp[0] * (y[0] - ref[0]) - self.kd[0] * (y[2] - ref[2]),
            -self.kp[1] * (y[1] - ref[1]) - self.kd[1] * (y[3] - ref[3]),
        )


def pd_function(t, y, ref):
    return np.array(
        [-36.0 * (y[0] - ref[0]) - 40.0 * (y[2] - ref[2]), -36.0 * (y[1] - ref[1]) - 40.0 * (y[3] - ref[3])]
    )


def assert_same_trace(a, b, skip=DIAGNOSTICS):
    assert a.columns == b.columns
    assert len(a) == len(b)
    for name in a.columns:
        if name in skip:
            continue
        assert np.array_equal(a[name], b[name], equal_nan=True), name


def sample_time(message):
    m = re.search(r"t = ([0-9.eE+-]+) s", message)
    assert m, message
    return float(m.group(1))


def test_a_python_pd_is_the_built_in_pd_bit_for_bit():
    builtin = helictl.simulate("paper-sim", controller="pd", set=QUICK)
    ctl = PyPD()
    mine = helictl.simulate("paper-sim", controller=ctl, set=QUICK, name="py-pd")
    assert_same_trace(mine, builtin)
    for name in DIAGNOSTICS:
        assert np.isnan(mine[name]).all(), name
    assert mine.metrics["metrics"] == builtin.metrics["metrics"]
    assert mine.metrics["controller"] == "py-pd"
    assert mine.metrics["kind"] == "custom"
    assert mine.success
    # reset once before the run, one call per sample, fresh arrays of the documented layout
    assert ctl.resets == 1
    assert ctl.calls == len(mine)
    ts = np.array([s[0] for s in ctl.seen])
    assert np.array_equal(ts, mine.time)
    ys = np.array([s[1] for s in ctl.seen])
    refs = np.array([s[2] for s in ctl.seen])
    assert ys.shape == (len(mine), 4) and refs.shape == (len(mine), 6)
    assert ctl.seen[0][1] is not ctl.seen[1][1]
    assert all(s[1].dtype == np.float64 and s[2].dtype == np.float64 for s in ctl.seen[:3])
    assert np.array_equal(ys, mine.states.T)  # the ideal sensor: y is the state
    assert np.array_equal(refs[:, 0], mine["theta_d"]) and np.array_equal(refs[:, 1], mine["psi_d"])
    # a plain function returning an ndarray, labelled by its __name__
    fn = helictl.simulate("paper-sim", controller=pd_function, set=QUICK)
    assert_same_trace(fn, builtin)
    assert fn.metrics["controller"] == "pd_function"


def test_the_sensor_and_actuator_chain_are_the_scenarios():
    # an encoder sensor and the quantizer: still the built-in's trace
    s = dict(QUICK, **{"sensor.kind": "encoder", "quantizer.kind": "logarithmic"})
    builtin = helictl.simulate("paper-sim", controller="pd", set=s)
    mine = helictl.simulate("paper-sim", controller=PyPD(), set=s)
    assert_same_trace(mine, builtin)
    assert not np.array_equal(mine["u1"], mine["qu1"])


SUPERTWIST = """
name = "supertwist"
[sim]
duration = 2.0

[[controller]]
kind = "plugin"
name = "super-twisting"
library = "{library}"
params = {{ lambda = [2.0, 2.0], ks = [40.0, 40.0], k1 = [4.0, 4.0], k2 = [20.0, 20.0] }}
"""


class PySuperTwist:
    """examples/plugin/supertwist.c operation for operation."""

    name = "super-twisting"

    def __init__(self, ts):
        self.lam, self.ks, self.k1, self.k2 = (2.0, 2.0), (40.0, 40.0), (4.0, 4.0), (20.0, 20.0)
        self.ts = ts
        self.v = [0.0, 0.0]

    def reset(self):
        self.v = [0.0, 0.0]

    def step(self, t, y, ref):
        u = [0.0, 0.0]
        for i in range(2):
            z1 = float(y[i]) - float(ref[i])
            z1_dot = float(y[2 + i]) - float(ref[2 + i])
            s = z1_dot + self.lam[i] * z1
            sg = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
            u[i] = -self.ks[i] * s - self.k1[i] * math.sqrt(abs(s)) * sg + self.v[i]
            self.v[i] = self.v[i] - self.k2[i] * self.ts * sg
        return u


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")
def test_the_same_law_in_python_and_as_a_c_plugin_gives_the_same_trace(repo_root, tmp_path):
    lib = tmp_path / "libsupertwist.so"
    subprocess.run(
        [
            "cc", "-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off",
            f"-I{repo_root / 'include'}", "-o", str(lib),
            str(repo_root / "examples" / "plugin" / "supertwist.c"), "-lm",
        ],
        check=True,
    )
    scenario = tmp_path / "supertwist.toml"
    scenario.write_text(SUPERTWIST.format(library=lib))
    c = helictl.simulate(scenario, controller="super-twisting")
    py = helictl.simulate(scenario, controller=PySuperTwist(c.sample_period))
    assert_same_trace(py, c, skip=set())
    assert py.metrics["metrics"] == c.metrics["metrics"]
    assert py.metrics["controller"] == c.metrics["controller"] == "super-twisting"
    # the same from TOML text
    text = helictl.simulate(SUPERTWIST.format(library=lib), controller="super-twisting")
    assert_same_trace(text, c, skip=set())


class Boom(Exception):
    pass


def test_an_exception_reaches_the_caller_with_the_sample_time():
    def failing(t, y, ref):
        if t >= 0.25:
            raise Boom("no lift")
        return (0.0, 0.0)

    with pytest.raises(helictl.RunError) as info:
        helictl.simulate("paper-sim", controller=failing, set=QUICK)
    e = info.value
    msg = str(e)
    assert "`failing`" in msg and "Boom" in msg and "no lift" in msg, msg
    assert abs(sample_time(msg) - 0.25) < 1e-9, msg
    assert isinstance(e.__cause__, Boom)
    assert e.__cause__.__traceback__ is not None
    assert e.result is not None and 200 < len(e.result) < 300
    # even with allow_incomplete: an exception is never swallowed
    with pytest.raises(helictl.RunError):
        helictl.simulate("paper-sim", controller=failing, set=QUICK, allow_incomplete=True)


def test_reset_that_raises_is_reported_at_the_start():
    class BadReset(PyPD):
        def reset(self):
            raise ValueError("bad state")

    with pytest.raises(helictl.RunError) as info:
        helictl.simulate("paper-sim", controller=BadReset(), set=QUICK)
    assert isinstance(info.value.__cause__, ValueError)
    assert sample_time(str(info.value)) == 0.0


@pytest.mark.parametrize(
    "command, words",
    [
        ((1.0, 2.0, 3.0), "3 values"),
        ([1.0], "1 values"),
        (np.zeros((2, 1)), "shape (2, 1)"),
        (("a", 1.0), "not a number"),
        (None, "NoneType"),
        ((math.nan, 0.0), "non-finite"),
        (np.array([0.0, math.inf]), "non-finite"),
    ],
)
def test_a_bad_command_is_an_error_naming_the_controller_and_t(command, words):
    def bad(t, y, ref):
        return (0.0, 0.0) if t < 0.1 else command

    with pytest.raises(helictl.RunError) as info:
        helictl.simulate("paper-sim", controller=bad, set=QUICK, name="badctl")
    msg = str(info.value)
    assert "`badctl`" in msg and words in msg, msg
    assert abs(sample_time(msg) - 0.1) < 1e-9, msg
    r = helictl.simulate("paper-sim", controller=bad, set=QUICK, name="badctl", allow_incomplete=True)
    assert not r.success and "badctl" in r.message


def test_other_commands_are_accepted():
    for make in (tuple, list, np.array, lambda u: np.array(u, dtype=np.float32), lambda u: np.array(u)[::1]):
        r = helictl.simulate("paper-sim", controller=lambda t, y, ref: make([0.5, -0.5]), set=QUICK)
        assert r.success and (r["u1"] == 0.5).all() and (r["u2"] == -0.5).all()


def test_not_a_controller_is_a_type_error():
    with pytest.raises(TypeError, match="step"):
        helictl.simulate("paper-sim", controller=42, set=QUICK)


def test_compare_mixes_names_and_objects():
    df = helictl.compare("paper-sim", controllers=["pd", PyPD(), ("fn", pd_function), "proposed"], set=QUICK)
    assert list(df.index) == ["pd", "PyPD", "fn", "proposed"]
    assert list(df["kind"]) == ["pd", "custom", "custom", "proposed"]
    metrics = [c for c in df.columns if c not in ("kind", "success")]
    for name in ("PyPD", "fn"):
        assert df.loc[name, metrics].equals(df.loc["pd", metrics]), name
    assert_same_trace(df.attrs["results"]["PyPD"], df.attrs["results"]["pd"])
    with pytest.raises(helictl.ScenarioError, match="named `pd`"):
        helictl.compare("paper-sim", controllers=["pd", ("pd", PyPD())], set=QUICK)

    def failing(t, y, ref):
        raise Boom("x")

    with pytest.raises(helictl.RunError) as info:
        helictl.compare("paper-sim", controllers=["pd", failing], set=QUICK)
    assert isinstance(info.value.__cause__, Boom)


SWEEP = {
    "scenario": "paper-sim",
    "set": ["sim.duration=0.4"],
    "controllers": ["pd"],
    "grid": [{"key": "reference.omega", "values": [[1.0, 1.0], [2.0, 1.5]]}],
}


def test_a_sweep_makes_a_fresh_controller_per_run():
    made = []

    def factory():
        c = PyPD()
        made.append(c)
        return c

    df = helictl.sweep(SWEEP, controller=factory, name="py-pd", progress=False)
    assert list(df["controller"]) == ["pd", "py-pd", "pd", "py-pd"]
    assert len(made) == 2 and made[0] is not made[1]
    assert all(c.resets == 1 and c.calls == 400 for c in made)
    metrics = [c for c in df.columns if "." in c and c.split(".")[0] in ("theta", "psi")]
    ours = df[df["controller"] == "py-pd"].reset_index(drop=True)
    pd_rows = df[df["controller"] == "pd"].reset_index(drop=True)
    assert ours[metrics].equals(pd_rows[metrics])
    # each row is the run run alone
    for k, omega in enumerate([[1.0, 1.0], [2.0, 1.5]]):
        alone = helictl.simulate("paper-sim", controller=PyPD(), set={"sim.duration": 0.4, "reference.omega": omega})
        assert ours.loc[k, "theta.rms"] == alone.metrics["metrics"]["theta"]["rms"]
        assert ours.loc[k, "psi.iae"] == alone.metrics["metrics"]["psi"]["iae"]
    seen = []
    helictl.sweep(SWEEP, controller=PyPD, progress=lambda d, n: seen.append((d, n)))
    assert seen == [(1, 4), (2, 4), (3, 4), (4, 4)]


def test_a_sweep_stops_at_an_exception():
    class Failing(PyPD):
        def step(self, t, y, ref):
            if t > 0.1:
                raise Boom("mid-sweep")
            return super().step(t, y, ref)

    with pytest.raises(helictl.RunError) as info:
        helictl.sweep(SWEEP, controller=Failing, progress=False)
    msg = str(info.value)
    assert "sweep run 1" in msg and "`Failing`" in msg and "mid-sweep" in msg, msg
    assert isinstance(info.value.__cause__, Boom)
    with pytest.raises(helictl.ScenarioError, match="named `pd`"):
        helictl.sweep(SWEEP, controller=PyPD, name="pd", progress=False)
    with pytest.raises(TypeError, match="factory"):
        helictl.sweep(SWEEP, controller=PyPD(), progress=False)


def test_a_bad_command_in_a_sweep_or_comparison_is_an_incomplete_row():
    def nan_later(t, y, ref):
        return (0.0, 0.0) if t < 0.2 else (math.nan, 0.0)

    df = helictl.sweep(SWEEP, controller=lambda: nan_later, name="nan", progress=False)
    rows = df[df["controller"] == "nan"]
    assert list(rows["status"]) == ["incomplete", "incomplete"]
    assert all("`nan`" in m and "non-finite" in m for m in rows["message"]), list(rows["message"])
    assert list(df[df["controller"] == "pd"]["status"]) == ["ok", "ok"]
    table = helictl.compare("paper-sim", controllers=["pd", ("nan", nan_later)], set=QUICK)
    assert list(table["success"]) == [True, False]
