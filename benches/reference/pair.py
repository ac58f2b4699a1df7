"""Paired whole-process timing: A and B alternately, medians and the ratio B/A pair by pair.

    python pair.py N 'COMMAND A' 'COMMAND B'

One warm-up run of each, then N pairs A B A B …; each run's wall time from the parent's clock
and its CPU time (user + sys) from the operating system's accounting of the child. Prints
median (min–max) of each and of the pairwise ratios B/A: how many times faster A is.
"""

import os
import shlex
import statistics
import subprocess
import sys
import time


def once(cmd):
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f"{shlex.join(cmd)} failed with status {status}")
    return wall, ru.ru_utime + ru.ru_stime


def fmt(xs, unit=""):
    return f"{statistics.median(xs):.4g}{unit} ({min(xs):.4g}–{max(xs):.4g})"


def main():
    n, a, b = int(sys.argv[1]), shlex.split(sys.argv[2]), shlex.split(sys.argv[3])
    once(a), once(b)
    runs = [(once(a), once(b)) for _ in range(n)]
    for i, name in ((0, "A"), (1, "B")):
        print(f"  {name} wall {fmt([r[i][0] for r in runs], ' s')}  cpu {fmt([r[i][1] for r in runs], ' s')}"
              f"  {shlex.join(a if i == 0 else b)}")
    print(f"  B/A wall {fmt([rb[0] / ra[0] for ra, rb in runs])}"
          f"  cpu {fmt([rb[1] / ra[1] for ra, rb in runs])}  over {n} pairs")


if __name__ == "__main__":
    main()
