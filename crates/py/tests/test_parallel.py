"""Long calls release the GIL: two threads finish faster than twice one call."""

from __future__ import annotations

import os
import threading
import time

import pytest

import helictl

SET = {"sim.duration": 200}  # 200 000 samples: long enough to time


def one():
    helictl.simulate("paper-sim", controller="proposed", set=SET)


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="needs two cores")
def test_two_threads_run_in_parallel():
    one()  # warm up
    start = time.perf_counter()
    one()
    single = time.perf_counter() - start
    threads = [threading.Thread(target=one) for _ in range(2)]
    start = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    double = time.perf_counter() - start
    print(f"one call {single:.3f} s, two threads {double:.3f} s ({double / single:.2f}x)")
    assert double < 1.6 * single, (single, double)
