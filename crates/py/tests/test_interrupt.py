"""A Ctrl-C (SIGINT) stops simulate, compare and sweep quickly with a plain
KeyboardInterrupt, in a fresh process, never a PanicException: with built-in controllers,
and with a Python controller (whose run holds the GIL on the calling thread)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

# Runs that take many seconds undisturbed: 10 000 RK4 substeps per sample.
CHILD = textwrap.dedent(
    """
    import sys, time
    import helictl
    try:
        import pandas  # imported before "go", so that the signal lands inside the run
    except ImportError:
        pass
    slow = {"sim.substeps": 10000, "sim.duration": 20}
    what = sys.argv[1]

    def mypd(t, y, ref):
        return (-36.0 * (y[0] - ref[0]) - 40.0 * (y[2] - ref[2]),
                -36.0 * (y[1] - ref[1]) - 40.0 * (y[3] - ref[3]))

    print("go", flush=True)
    t0 = time.perf_counter()
    try:
        if what == "simulate":
            helictl.simulate("paper-sim", controller="proposed", set=slow)
        elif what == "compare":
            helictl.compare("paper-sim", set=slow)
        elif what == "sweep":
            helictl.sweep({"scenario": "paper-sim",
                           "set": ["sim.substeps=5000", "sim.duration=5"],
                           "controllers": ["proposed", "pd"],
                           "grid": [{"key": "controller.proposed.k21", "values": [6, 7, 8, 9]}]},
                          jobs=2, progress=False)
        elif what == "paper":
            import tempfile
            helictl.paper(tempfile.mkdtemp(), set=["sim.substeps=2000"])
        elif what == "simulate-python":
            helictl.simulate("paper-sim", controller=mypd, set=slow)
        elif what == "compare-python":
            helictl.compare("paper-sim", controllers=[mypd, "pd"], set=slow)
        elif what == "sweep-python":
            helictl.sweep({"scenario": "paper-sim",
                           "set": ["sim.substeps=5000", "sim.duration=5"],
                           "controllers": ["pd"],
                           "grid": [{"key": "reference.omega", "values": [[1, 1], [2, 2]]}]},
                          controller=lambda: mypd, name="py", progress=False)
        print("finished", time.perf_counter() - t0, flush=True)
    except KeyboardInterrupt as e:
        print("interrupted", type(e).__module__, type(e).__name__, flush=True)
    """
)


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child needs POSIX")
@pytest.mark.parametrize(
    "what",
    ["simulate", "compare", "sweep", "paper", "simulate-python", "compare-python", "sweep-python"],
)
def test_sigint_raises_keyboard_interrupt_quickly(what):
    p = subprocess.Popen(
        [sys.executable, "-c", CHILD, what],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert p.stdout is not None
        assert p.stdout.readline().strip() == "go"
        time.sleep(0.4)  # inside the run
        sent = time.perf_counter()
        os.kill(p.pid, signal.SIGINT)
        line = p.stdout.readline().strip()
        elapsed = time.perf_counter() - sent
        p.wait(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.stderr is not None
    err = p.stderr.read()
    assert line == "interrupted builtins KeyboardInterrupt", (line, err)
    assert "panic" not in err.lower(), err
    assert elapsed < 0.5, f"{what}: KeyboardInterrupt {elapsed:.3f} s after SIGINT"
    assert p.returncode == 0, err
