"""Agreement of the independent ports with helictl's own trace of paper-sim.

    python check.py HELICTL LOOP [--pcontrol]

HELICTL is the helictl binary, LOOP the compiled loop.c. For each controller (proposed, PD)
runs `helictl run paper-sim --controller K`, the C port and the NumPy port, and prints
max |Δθ|, |Δψ|, |Δu| (u_cmd) and |Δv| (v_app) of each port against helictl's trace.csv, plus
the first sample where θ or ψ differ by more than 1e-9 rad, if any. --pcontrol adds
python-control's ZOH run of the PD (about a minute). Exit status 1 if a port of the same
loop disagrees with helictl by more than 1e-9 rad.
"""

import os
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
TOL = 1e-9


def load(path):
    with open(path) as f:
        head = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(head)}


def compare(name, ours, port, tol):
    n = min(len(ours["t"]), len(port["t"]))
    d = {k: np.abs(ours[k][:n] - port[k][:n]) for k in ("theta", "psi", "u1", "u2", "qu1", "qu2")}
    du, dv = np.maximum(d["u1"], d["u2"]), np.maximum(d["qu1"], d["qu2"])
    rel = du / np.maximum(1.0, np.maximum(np.abs(ours["u1"][:n]), np.abs(ours["u2"][:n])))
    worst = np.maximum(d["theta"], d["psi"])
    line = (f"{name:<28} rows {n:6d}  max|dθ| {d['theta'].max():.2e}  max|dψ| {d['psi'].max():.2e}"
            f"  max|du| {du.max():.2e} (rel {rel.max():.1e})  max|dv| {dv.max():.2e}")
    bad = np.nonzero(worst > tol)[0]
    if len(bad):
        k = bad[0]
        line += f"\n{'':<28} first |dq| > {tol:g} at sample {k} (t = {ours['t'][k]:g} s)"
    print(line)
    return len(bad) == 0 and len(ours["t"]) == len(port["t"])


def main():
    helictl, loop = sys.argv[1], sys.argv[2]
    py = sys.executable
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for kind in ("proposed", "pd"):
            out = os.path.join(tmp, kind)
            subprocess.run([helictl, "run", "paper-sim", "--controller", kind, "--out", out],
                           check=True, stdout=subprocess.DEVNULL)
            ours = load(os.path.join(out, "trace.csv"))
            c_csv, np_csv = os.path.join(tmp, kind + "-c.csv"), os.path.join(tmp, kind + "-np.csv")
            subprocess.run([loop, kind, "1", c_csv], check=True, stdout=subprocess.DEVNULL)
            subprocess.run([py, os.path.join(HERE, "reference.py"), kind, "1", np_csv],
                           check=True, stdout=subprocess.DEVNULL)
            ok &= compare(f"{kind}: C port", ours, load(c_csv), TOL)
            ok &= compare(f"{kind}: NumPy port", ours, load(np_csv), TOL)
        if "--pcontrol" in sys.argv:
            pc_csv = os.path.join(tmp, "pd-pcontrol.csv")
            subprocess.run([py, os.path.join(HERE, "pcontrol.py"), "zoh", pc_csv], check=True,
                           stdout=subprocess.DEVNULL)
            # RK45 at rtol 1e-10 against one RK4 step per 1 ms: equal to round-off on this run,
            # but two integrators, so checked against a looser bound
            compare("pd: python-control (ZOH)", load(os.path.join(tmp, "pd", "trace.csv")),
                    load(pc_csv), 1e-6)
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
