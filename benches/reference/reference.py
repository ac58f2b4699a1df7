"""NumPy reference implementation of one `paper-sim` run (docs/SPEC.md §1-§6).

    python reference.py [proposed|pd] [substeps] [trace.csv|-]

Plain NumPy: the RBF network and the weight update (Eq. 15, 38) are vectorised over the
nodes, the sampled-data loop runs sample by sample as SPEC §6 requires. Prints the loop's
time (recording included, CSV excluded) and writes the trace with helictl's columns.
The numbers are those of the resolved paper-sim scenario (helictl run paper-sim --out DIR).
"""

import math
import sys
import time

import numpy as np

# plant, Table II (SPEC §1)
JF, JD, L, M, DF, DD = 0.0215, 0.0237, 0.0025, 1.0750, 0.0071, 0.0220
KPP, KPY, KYP, KYY, GRAV = 0.0011, 0.0021, -0.0027, 0.0022, 9.81
ML2 = M * L * L
# sim, reference, constraint, actuator, quantizer
TS, DURATION = 0.001, 20.0
AMP, OMEGA = (0.17453292519943295, 0.2617993877991494), (1.0, 1.0)
C_K, C_RHO, C_H = 0.0, 0.0, 0.02
VMAX, UMIN, EPS = 24.0, 0.02, 0.1
# proposed controller (Sec. IV-A) and PD (Eq. 62)
K11, K12, K21, K22, V1, V2 = 2.0, 2.0, 8.0, 5.0, 0.05, 0.1
RHO_C, TANH_W, GAMMA, PHI_D, SIG_T, SIG_D = 1.0, 0.45, 15.0, 2.0, 0.01, 0.01
NODES, WIDTH_SQ, G_FLOOR = 64, 16.0, 1e-6
KP, KD = 36.0, 40.0
CENTRES = np.repeat((-1.0 + 2.0 * np.arange(NODES) / (NODES - 1))[:, None], 8, axis=1)
COLUMNS = "t,theta,psi,theta_dot,psi_dot,theta_d,psi_d,z11,z12,c,u1,u2,qu1,qu2"


def accel(x, v):
    """q2' = G(q) + H(q) v, Eq. 1-7; also returns G and H for the controller."""
    s, c = math.sin(x[0]), math.cos(x[0])
    jp, jy = JF + ML2, JD + ML2 * c * c
    g0 = (-M * GRAV * L * c - DF * x[2] - ML2 * x[3] * x[3] * s * c) / jp
    g1 = (-DD * x[3] + 2.0 * ML2 * x[3] * x[2] * s * c) / jy
    h = np.array([[KPP / jp, KPY / jp], [KYP / jy, KYY / jy]])
    return np.array([g0, g1]), h


def rhs(x, v):
    g, h = accel(x, v)
    return np.concatenate((x[2:], g + h @ v))


def rk4(x, v, h):
    k1 = rhs(x, v)
    k2 = rhs(x + 0.5 * h * k1, v)
    k3 = rhs(x + 0.5 * h * k2, v)
    k4 = rhs(x + h * k3, v)
    return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class Hysteresis:
    """Eq. 8 as a loop with memory (SPEC §2): level n is 0, u_i (n = 2i-1) or u_i(1+eps) (2i)."""

    def __init__(self):
        zeta = (1.0 - EPS) / (1.0 + EPS)
        self.u = [0.0] + [UMIN * zeta ** (1.0 - i) for i in range(1, 130)]
        self.n, self.sign = 0, 1.0

    def value(self, n):
        return 0.0 if n == 0 else self.u[(n + 1) // 2] if n % 2 else self.u[n // 2] * (1 + EPS)

    def lower(self, n):
        return -math.inf if n == 0 else self.u[(n + 1) // 2] / (1 + EPS) if n % 2 else self.u[n // 2]

    def upper(self, n):
        return UMIN if n == 0 else self.u[(n + 1) // 2] / (1 - EPS) if n % 2 else self.u[n // 2 + 1]

    def __call__(self, u):
        a = abs(u) if self.n == 0 else self.sign * u
        while self.n > 0 and a <= self.lower(self.n):
            self.n -= 1
        if self.n == 0:
            if u != 0.0:
                self.sign = -1.0 if u < 0.0 else 1.0
            a = abs(u)
        while a > self.upper(self.n):
            self.n += 1
        return self.sign * self.value(self.n)


class Proposed:
    """Eq. 24-39 with SPEC §4's corrections; alpha-dot by the chain rule along the trajectory."""

    def __init__(self):
        self.theta = np.zeros((NODES, 2))
        self.delta = 0.0

    def __call__(self, x, qd, qd_dot, qd_ddot, c, c_dot):
        z1, z1d = x[:2] - qd, x[2:] - qd_dot
        s, sd = z1 @ z1, 2.0 * (z1 @ z1d)
        n1, n1d = (s, sd) if s >= V1 else (V1, 0.0)
        c2, c2d = c * c, 2.0 * c * c_dot
        g, gd = c2 - s, c2d - sd
        if g <= G_FLOOR * c2:
            g, gd = G_FLOOR * c2, 0.0
            lv, lvd = 0.5 * math.log(c2 / g), 0.5 * c2d / c2
        else:
            lv, lvd = -0.5 * math.log1p(-s / c2), 0.5 * (c2d / c2 - gd / g)
        ratio, ratiod = g / n1, (gd * n1 - g * n1d) / (n1 * n1)
        sq = math.sqrt(lv)
        pw, pwd = K11 * sq + K12 * lv * lv, K11 * lvd / (2.0 * sq) + 2.0 * K12 * lv * lvd
        shape, shaped, lin = ratio * pw, ratiod * pw + ratio * pwd, 0.5 + RHO_C
        alpha = -z1 * shape + qd_dot - lin * z1  # Eq. 30
        alpha_dot = -(z1d * shape + z1 * shaped) + qd_ddot - lin * z1d
        z2 = x[2:] - alpha
        zin = np.concatenate((x, qd_dot, qd_ddot))
        phi = np.exp(-((zin - CENTRES) ** 2).sum(axis=1) / WIDTH_SQ)  # Eq. 15
        gv, h = accel(x, None)
        s2 = z2 @ z2
        n2 = max(s2, V2)
        th = np.tanh(z2 / TANH_W)
        bracket = (-gv - z2 * (0.5 / g) - self.theta.T @ phi + alpha_dot - th * self.delta
                   - 0.5 * z2 - z2 * (K21 / n2 * math.sqrt(0.5 * s2)) - z2 * (K22 * 0.25 * s2))
        u = np.linalg.solve(h, bracket)  # Eq. 37
        w = self.theta
        self.theta = w + TS * GAMMA * (np.outer(phi, z2) - w @ (w.T @ w) - SIG_T * w)  # Eq. 38
        d = self.delta
        self.delta = d + TS * PHI_D * (z2 @ th - d * d * d - SIG_D * d)  # Eq. 39
        return u


def run(kind, substeps):
    n = int(round(DURATION / TS))
    amp, om = np.array(AMP), np.array(OMEGA)
    x = np.array([0.01, 0.01, 0.01, 0.01])
    ctl = Proposed() if kind == "proposed" else None
    quant = [Hysteresis(), Hysteresis()]
    rows = np.empty((n, 14))
    for k in range(n):
        t = k * TS
        sn, cs = np.sin(om * t), np.cos(om * t)
        qd, qd_dot, qd_ddot = amp * sn, amp * om * cs, -amp * om * om * sn
        e = 1.0 if C_K == 0.0 or C_RHO == 0.0 else math.exp(-C_RHO * t)
        c, c_dot = C_K * e + C_H, -C_RHO * C_K * e
        if ctl is None:
            u = -KP * (x[:2] - qd) - KD * (x[2:] - qd_dot)
        else:
            u = ctl(x, qd, qd_dot, qd_ddot, c, c_dot)
        v = np.array([min(max(q(min(max(ui, -VMAX), VMAX)), -VMAX), VMAX)
                      for q, ui in zip(quant, u)])
        rows[k, 0], rows[k, 1:5], rows[k, 5:7] = t, x, qd
        rows[k, 7:9], rows[k, 9], rows[k, 10:12], rows[k, 12:14] = x[:2] - qd, c, u, v
        for _ in range(substeps):
            x = rk4(x, v, TS / substeps)
    return rows


def write_trace(rows, out):
    """Writes rows as helictl's trace.csv (its header, every value round-tripping) to out,
    or nothing when out is "-"."""
    if out == "-":
        return
    with open(out, "w") as f:
        f.write(COLUMNS + "\n")
        for r in rows:
            f.write(",".join(repr(float(v)) for v in r) + "\n")


def main():
    kind = sys.argv[1] if len(sys.argv) > 1 else "proposed"
    substeps = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    out = sys.argv[3] if len(sys.argv) > 3 else "-"
    t0 = time.perf_counter()
    rows = run(kind, substeps)
    print(f"{kind} substeps={substeps} samples={len(rows)} loop {time.perf_counter() - t0:.3f} s")
    write_trace(rows, out)


if __name__ == "__main__":
    main()
