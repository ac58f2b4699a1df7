"""Long calls release the GIL: two threads finish faster than twice one call, and Python
code runs while a simulation is under way."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import pytest

import helictl

SET = {"sim.duration": 200}  # 200 000 samples: long enough to time


def one():
    helictl.simulate("paper-sim", controller="proposed", set=SET)


def timed(f):
    start = time.perf_counter()
    f()
    return time.perf_counter() - start


def two_threads():
    threads = [threading.Thread(target=one) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()


def processes(n):
    """n interpreters running one call each, concurrently: what the machine gives two
    workers that share nothing."""
    code = f"import helictl; helictl.simulate('paper-sim', set={SET!r})"
    procs = [subprocess.Popen([sys.executable, "-c", code]) for _ in range(n)]
    assert all(p.wait() == 0 for p in procs)


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="needs two cores")
def test_two_threads_run_in_parallel():
    one()  # warm up
    # Best of three, so that another process taking a core for a moment does not decide.
    ratios = []
    for _ in range(3):
        single = timed(one)
        double = timed(two_threads)
        ratios.append(double / single)
        print(f"one call {single:.3f} s, two threads {double:.3f} s ({double / single:.2f}x)")
        if ratios[-1] < 1.6:
            return
    # Threads did not overlap: either the GIL is held, or the machine has no second core
    # free. Two separate processes tell which.
    capacity = timed(lambda: processes(2)) / timed(lambda: processes(1))
    print(f"two processes: {capacity:.2f}x one")
    # A held GIL shows as threads near 2x while processes overlap; threads within 20 % of
    # what two processes get are the machine's share, not the GIL (seen: 1.61x against 1.59x).
    if capacity >= 1.6 or min(ratios) <= 1.2 * capacity:
        pytest.skip(f"the machine is busy: two processes also take {capacity:.2f}x one")
    pytest.fail(f"two threads take {min(ratios):.2f}x one call, two processes {capacity:.2f}x")


def test_python_runs_while_a_simulation_is_under_way():
    ticks = 0
    done = threading.Event()

    def run():
        one()
        done.set()

    t = threading.Thread(target=run)
    t.start()
    while not done.is_set():
        ticks += 1  # only possible while the simulation thread does not hold the GIL
        time.sleep(0.001)
    t.join()
    assert ticks > 10, ticks
