"""What a Python controller costs in helictl's loop on top of the Python function itself.

    python crates/py/benches/callback_overhead.py [seconds_simulated]

Times three things (9 rounds, the median reported) over the same number of samples n:
  A  helictl.simulate with a Python controller whose function is trivial (returns a
     constant tuple);
  B  the same function called n times in a plain Python loop (what the function costs);
  C  helictl.simulate with the built-in PD (the loop's own work: plant, recording,
     metrics).
and reports the overhead per call (A - B - C) / n: building the two fresh float64 arrays,
the call, reading the command back, the signal check. A, B and C are timed one after the
other in each of 9 rounds (so that a shared machine's load hits them alike) and the median
round is reported, with the range.
"""

from __future__ import annotations

import sys
import time

import numpy as np

import helictl

U = (0.0, 0.0)


def trivial(t, y, ref):
    return U


def timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 20.0
    s = {"sim.duration": seconds}
    n = len(helictl.simulate("paper-sim", controller="pd", set=s))
    ts = 0.001
    y, r = np.zeros(4), np.zeros(6)

    def plain():
        f = trivial
        for k in range(n):
            f(k * ts, y, r)

    rounds = []
    for _ in range(9):
        a = timed(lambda: helictl.simulate("paper-sim", controller=trivial, set=s))
        b = timed(plain)
        c = timed(lambda: helictl.simulate("paper-sim", controller="pd", set=s))
        rounds.append((a, b, c, (a - b - c) / n))
    rounds.sort(key=lambda r: r[3])
    a, b, c, per = rounds[len(rounds) // 2]
    print(f"samples n = {n}; the median of {len(rounds)} rounds:")
    print(f"A simulate, Python controller : {a * 1e3:8.2f} ms  ({a / n * 1e9:6.0f} ns/sample)")
    print(f"B plain Python loop of calls  : {b * 1e3:8.2f} ms  ({b / n * 1e9:6.0f} ns/call)")
    print(f"C simulate, built-in pd       : {c * 1e3:8.2f} ms  ({c / n * 1e9:6.0f} ns/sample)")
    print(
        f"overhead per call (A - B - C) / n = {per * 1e9:.0f} ns "
        f"(rounds: {rounds[0][3] * 1e9:.0f} to {rounds[-1][3] * 1e9:.0f} ns)"
    )


if __name__ == "__main__":
    main()
