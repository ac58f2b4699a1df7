"""Fig. 3 of the paper from Python: the proposed and PD controls on paper-sim.

Panels: (a) θ and θ_d, (b) ψ and ψ_d, (c) z11 and (d) z12 with ±c, (e) the commanded
voltages u1, u2, (f) the applied (quantized) voltages Q(u1), Q(u2). Every number comes from
helictl.simulate (the Rust crates); this script only draws.

    pip install ./crates/py matplotlib
    python examples/python/fig3.py --out fig3.png [--duration 20]
"""

from __future__ import annotations

import argparse

import helictl


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="fig3.png", help="image file to write")
    ap.add_argument("--duration", type=float, default=20.0, help="simulated time (s)")
    args = ap.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {
        name: helictl.simulate("paper-sim", controller=name, set={"sim.duration": args.duration})
        for name in ("proposed", "pd")
    }
    fig, ax = plt.subplots(3, 2, figsize=(11, 9), sharex=True)
    ref = runs["proposed"]
    for name, r in runs.items():
        ax[0, 0].plot(r.time, r["theta"], label=name)
        ax[0, 1].plot(r.time, r["psi"], label=name)
        ax[1, 0].plot(r.time, r["z11"], label=name)
        ax[1, 1].plot(r.time, r["z12"], label=name)
        ax[2, 0].plot(r.time, r["u1"], label=f"{name} u1")
        ax[2, 0].plot(r.time, r["u2"], label=f"{name} u2")
        ax[2, 1].plot(r.time, r.inputs[0], label=f"{name} Q(u1)")
        ax[2, 1].plot(r.time, r.inputs[1], label=f"{name} Q(u2)")
    ax[0, 0].plot(ref.time, ref["theta_d"], "k--", label="θ_d")
    ax[0, 1].plot(ref.time, ref["psi_d"], "k--", label="ψ_d")
    for a in (ax[1, 0], ax[1, 1]):
        a.plot(ref.time, ref["c"], "r--", lw=0.8, label="±c")
        a.plot(ref.time, -ref["c"], "r--", lw=0.8)
        a.set_ylim(-0.05, 0.05)
    titles = ["(a) θ (rad)", "(b) ψ (rad)", "(c) z11 (rad)", "(d) z12 (rad)",
              "(e) u (V)", "(f) Q(u) (V)"]
    ax[2, 0].set_ylim(-30, 30)  # u_cmd starts far beyond the ±24 V the motors take
    for a, title in zip(ax.flat, titles):
        a.set_title(title)
        a.legend(fontsize=7)
        a.grid(alpha=0.3)
    for a in ax[2]:
        a.set_xlabel("t (s)")
    fig.suptitle("Fig. 3 — proposed and PD controls (paper-sim)")
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    for name, r in runs.items():
        m = r.metrics["metrics"]
        print(f"{name}: RMS z11 = {m['theta']['rms']:.3e} rad, RMS z12 = {m['psi']['rms']:.3e} rad")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
