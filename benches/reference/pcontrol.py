"""python-control's input_output_response on the paper-sim plant under the PD of Eq. 62.

    python pcontrol.py [zoh|continuous] [trace.csv|-]

zoh (default, the same semantics as helictl): the plant is a continuous nlsys (Eq. 1-7);
the PD is sampled every 1 ms, its command goes through the actuator chain (saturation,
hysteresis quantizer, saturation, SPEC §2) and is held: each sample interval is one
input_output_response call with that constant input from the state the previous one ended
on (solve_ivp RK45, rtol 1e-10, atol 1e-12).

continuous: one input_output_response call of the closed loop, the PD inside the nlsys's
right-hand side as a continuous law, no quantizer and no hold (saturation kept), output at
every 1 ms; not the same loop as helictl's, shown for the cost of python-control's fastest
form.
"""

import sys
import time

import control as ct
import numpy as np

from reference import AMP, DURATION, KD, KP, OMEGA, TS, VMAX, C_H, Hysteresis, rhs, write_trace

AMP_, OM_ = np.array(AMP), np.array(OMEGA)
IVP = {"method": "RK45", "rtol": 1e-10, "atol": 1e-12}


def reference(t):
    sn, cs = np.sin(OM_ * t), np.cos(OM_ * t)
    return AMP_ * sn, AMP_ * OM_ * cs


def pd(x, t):
    qd, qd_dot = reference(t)
    return -KP * (x[:2] - qd) - KD * (x[2:] - qd_dot)


PLANT = ct.nlsys(lambda t, x, u, p: rhs(x, u), None, states=4, inputs=2, outputs=4, name="plant")
LOOP = ct.nlsys(lambda t, x, u, p: rhs(x, np.clip(pd(x, t), -VMAX, VMAX)), None,
                states=4, inputs=0, outputs=4, name="pd-loop")


def run_zoh(n):
    x = np.array([0.01, 0.01, 0.01, 0.01])
    quant = [Hysteresis(), Hysteresis()]
    rows = np.empty((n, 14))
    for k in range(n):
        t = k * TS
        u = pd(x, t)
        v = np.array([min(max(q(min(max(ui, -VMAX), VMAX)), -VMAX), VMAX)
                      for q, ui in zip(quant, u)])
        qd, _ = reference(t)
        rows[k] = [t, *x, *qd, *(x[:2] - qd), C_H, *u, *v]
        r = ct.input_output_response(PLANT, [t, (k + 1) * TS], np.column_stack((v, v)), x,
                                     solve_ivp_kwargs=IVP)
        x = r.states[:, -1]
    return rows


def run_continuous(n):
    t = np.arange(n) * TS
    r = ct.input_output_response(LOOP, t, 0, [0.01, 0.01, 0.01, 0.01], solve_ivp_kwargs=IVP)
    rows = np.empty((n, 14))
    for k in range(n):
        x = r.states[:, k]
        qd, _ = reference(t[k])
        u = pd(x, t[k])
        rows[k] = [t[k], *x, *qd, *(x[:2] - qd), C_H, *u, *np.clip(u, -VMAX, VMAX)]
    return rows


def main():
    mode = sys.argv[1] if len(sys.argv) > 1 else "zoh"
    out = sys.argv[2] if len(sys.argv) > 2 else "-"
    n = int(round(DURATION / TS))
    t0 = time.perf_counter()
    rows = run_zoh(n) if mode == "zoh" else run_continuous(n)
    print(f"pd {mode} samples={n} python-control {time.perf_counter() - t0:.3f} s")
    write_trace(rows, out)


if __name__ == "__main__":
    main()
