/* A plain C99 port of one `paper-sim` run (docs/SPEC.md §1-§6), for timing and agreement.
 *
 *   cc -O3 -march=native -ffp-contract=off -Wall -Wextra -Werror -o loop loop.c -lm
 *   ./loop [proposed|pd] [substeps] [trace.csv|-] [repeats]
 *
 * Runs the 20 s loop `repeats` times (default 1), records every sample in memory, prints the
 * best and median loop time (recording included, CSV excluded) and writes the last run's
 * trace as CSV (`-`: no file). The numbers are those of the resolved paper-sim scenario
 * (`helictl run paper-sim --out DIR`, DIR/scenario.toml). */
#define _POSIX_C_SOURCE 199309L /* clock_gettime under -std=c99 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* plant: Table II (SPEC §1) */
static const double JF = 0.0215, JD = 0.0237, L = 0.0025, M = 1.0750, DF = 0.0071,
                    DD = 0.0220, KPP = 0.0011, KPY = 0.0021, KYP = -0.0027, KYY = 0.0022,
                    GRAV = 9.81;
/* sim, reference, constraint, actuator, quantizer */
static const double TS = 0.001, DURATION = 20.0;
static const double AMP[2] = {0.17453292519943295, 0.2617993877991494}, OMEGA[2] = {1.0, 1.0};
static const double C_K = 0.0, C_RHO = 0.0, C_H = 0.02;
static const double VMAX = 24.0, UMIN = 0.02, EPS = 0.1;
/* proposed controller (Sec. IV-A) */
static const double K11 = 2.0, K12 = 2.0, K21 = 8.0, K22 = 5.0, V1 = 0.05, V2 = 0.1,
                    RHO_C = 1.0, TANH_W = 0.45, GAMMA = 15.0, PHI_D = 2.0, SIG_T = 0.01,
                    SIG_D = 0.01, WIDTH_SQ = 16.0, G_FLOOR = 1e-6;
#define NODES 64
/* PD (Eq. 62) */
static const double KP = 36.0, KD = 40.0;

typedef struct { double t, x[4], qd[2], z1[2], c, u[2], v[2]; } Row;

/* ---- plant, Eq. 1-7: xdot = [q2, G(q) + H(q) v] ---- */
static void rhs(const double x[4], const double v[2], double dx[4]) {
  double s = sin(x[0]), c = cos(x[0]), ml2 = M * L * L;
  double jp = JF + ml2, jy = JD + ml2 * c * c;
  double g0 = (-M * GRAV * L * c - DF * x[2] - ml2 * x[3] * x[3] * s * c) / jp;
  double g1 = (-DD * x[3] + 2.0 * ml2 * x[3] * x[2] * s * c) / jy;
  dx[0] = x[2];
  dx[1] = x[3];
  dx[2] = g0 + (KPP / jp) * v[0] + (KPY / jp) * v[1];
  dx[3] = g1 + (KYP / jy) * v[0] + (KYY / jy) * v[1];
}

static void rk4(double x[4], const double v[2], double h) {
  double k1[4], k2[4], k3[4], k4[4], y[4];
  int i;
  rhs(x, v, k1);
  for (i = 0; i < 4; i++) y[i] = x[i] + 0.5 * h * k1[i];
  rhs(y, v, k2);
  for (i = 0; i < 4; i++) y[i] = x[i] + 0.5 * h * k2[i];
  rhs(y, v, k3);
  for (i = 0; i < 4; i++) y[i] = x[i] + h * k3[i];
  rhs(y, v, k4);
  for (i = 0; i < 4; i++) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

/* ---- hysteresis quantizer, Eq. 8 as a loop with memory (SPEC §2) ---- */
#define LEVELS 128
static double lev_u[LEVELS + 2]; /* lev_u[i] = u_i = u_min zeta^(1-i), i >= 1 */
typedef struct { int n; double sign; } Quant;

static void levels_init(void) {
  double zeta = (1.0 - EPS) / (1.0 + EPS);
  for (int i = 1; i <= LEVELS + 1; i++) lev_u[i] = UMIN * pow(zeta, 1.0 - i);
}
/* level n: 0, u_i (n = 2i-1), u_i(1+eps) (n = 2i); its band (lower, upper] */
static double q_value(int n) {
  return n == 0 ? 0.0 : n % 2 ? lev_u[(n + 1) / 2] : lev_u[n / 2] * (1.0 + EPS);
}
static double q_lower(int n) {
  return n == 0 ? -HUGE_VAL : n % 2 ? lev_u[(n + 1) / 2] / (1.0 + EPS) : lev_u[n / 2];
}
static double q_upper(int n) {
  return n == 0 ? UMIN : n % 2 ? lev_u[(n + 1) / 2] / (1.0 - EPS) : lev_u[n / 2 + 1];
}
static double quantize(Quant *q, double u) {
  double a = q->n == 0 ? fabs(u) : q->sign * u;
  while (q->n > 0 && a <= q_lower(q->n)) q->n--;
  if (q->n == 0) {
    if (u != 0.0) q->sign = u < 0.0 ? -1.0 : 1.0;
    a = fabs(u);
  }
  while (a > q_upper(q->n) && q->n < 2 * LEVELS) q->n++;
  return q->sign * q_value(q->n);
}
static double clamp(double u) { return u > VMAX ? VMAX : u < -VMAX ? -VMAX : u; }

/* ---- proposed controller, Eq. 24-39 (SPEC §4) ---- */
typedef struct { double th[NODES][2], dh; } Adapt;

static void proposed(Adapt *w, const double x[4], const double r[6], double c, double cdot,
                     double u[2]) {
  /* r = [qd0, qd1, qd_dot0, qd_dot1, qd_ddot0, qd_ddot1] */
  double z1[2] = {x[0] - r[0], x[1] - r[1]}, z1d[2] = {x[2] - r[2], x[3] - r[3]};
  double s = z1[0] * z1[0] + z1[1] * z1[1], sd = 2.0 * (z1[0] * z1d[0] + z1[1] * z1d[1]);
  double n1 = s >= V1 ? s : V1, n1d = s >= V1 ? sd : 0.0;
  double c2 = c * c, c2d = 2.0 * c * cdot, g = c2 - s, gd = c2d - sd, lv, lvd;
  if (g <= G_FLOOR * c2) { /* ‖z1‖ reached c: floor g, count nothing here */
    g = G_FLOOR * c2;
    gd = 0.0;
    lv = 0.5 * log(c2 / g);
    lvd = 0.5 * c2d / c2;
  } else {
    lv = -0.5 * log1p(-s / c2);          /* V1 = ½ ln(c²/g), Eq. 27 */
    lvd = 0.5 * (c2d / c2 - gd / g);
  }
  double ratio = g / n1, ratiod = (gd * n1 - g * n1d) / (n1 * n1);
  double sq = sqrt(lv), pw = K11 * sq + K12 * lv * lv;
  double pwd = K11 * lvd / (2.0 * sq) + 2.0 * K12 * lv * lvd;
  double shape = ratio * pw, shaped = ratiod * pw + ratio * pwd, lin = 0.5 + RHO_C;
  double alpha[2], alphad[2], z2[2];
  for (int i = 0; i < 2; i++) { /* Eq. 30 and its time derivative */
    alpha[i] = -z1[i] * shape + r[2 + i] - lin * z1[i];
    alphad[i] = -(z1d[i] * shape + z1[i] * shaped) + r[4 + i] - lin * z1d[i];
    z2[i] = x[2 + i] - alpha[i];
  }
  /* RBF network, Eq. 15/32: Z = [q1, q2, qd_dot, qd_ddot], diagonal centres */
  double zin[8] = {x[0], x[1], x[2], x[3], r[2], r[3], r[4], r[5]}, phi[NODES];
  double nn[2] = {0.0, 0.0};
  for (int j = 0; j < NODES; j++) {
    double cj = -1.0 + 2.0 * j / (NODES - 1), d2 = 0.0;
    for (int k = 0; k < 8; k++) d2 += (zin[k] - cj) * (zin[k] - cj);
    phi[j] = exp(-d2 / WIDTH_SQ);
    nn[0] += w->th[j][0] * phi[j];
    nn[1] += w->th[j][1] * phi[j];
  }
  /* nominal G and H^-1 */
  double sn = sin(x[0]), cs = cos(x[0]), ml2 = M * L * L, jp = JF + ml2, jy = JD + ml2 * cs * cs;
  double gv[2] = {(-M * GRAV * L * cs - DF * x[2] - ml2 * x[3] * x[3] * sn * cs) / jp,
                  (-DD * x[3] + 2.0 * ml2 * x[3] * x[2] * sn * cs) / jy};
  double h00 = KPP / jp, h01 = KPY / jp, h10 = KYP / jy, h11 = KYY / jy;
  double det = h00 * h11 - h01 * h10;
  double s2 = z2[0] * z2[0] + z2[1] * z2[1], n2 = s2 > V2 ? s2 : V2;
  double th[2] = {tanh(z2[0] / TANH_W), tanh(z2[1] / TANH_W)}, b[2];
  for (int i = 0; i < 2; i++) /* Eq. 37, last term -k22 ¼ (z2ᵀz2) z2 */
    b[i] = -gv[i] - z2[i] * (0.5 / g) - nn[i] + alphad[i] - th[i] * w->dh - 0.5 * z2[i] -
           z2[i] * (K21 / n2 * sqrt(0.5 * s2)) - z2[i] * (K22 * 0.25 * s2);
  u[0] = (h11 * b[0] - h01 * b[1]) / det;
  u[1] = (-h10 * b[0] + h00 * b[1]) / det;
  /* Eq. 38: Θ̂ += Ts Γ (Φ z2ᵀ − Θ̂ Θ̂ᵀΘ̂ − σ Θ̂); Eq. 39 for δ̂ */
  double gr[2][2] = {{0, 0}, {0, 0}};
  for (int j = 0; j < NODES; j++)
    for (int a = 0; a < 2; a++)
      for (int e = 0; e < 2; e++) gr[a][e] += w->th[j][a] * w->th[j][e];
  for (int j = 0; j < NODES; j++) {
    double t0 = w->th[j][0], t1 = w->th[j][1];
    for (int i = 0; i < 2; i++) {
      double cubic = t0 * gr[0][i] + t1 * gr[1][i];
      w->th[j][i] += TS * GAMMA * (phi[j] * z2[i] - cubic - SIG_T * w->th[j][i]);
    }
  }
  double dh = w->dh;
  w->dh = dh + TS * PHI_D * (z2[0] * th[0] + z2[1] * th[1] - dh * dh * dh - SIG_D * dh);
}

/* ---- one run: SPEC §6 ---- */
static void run(int pd, int substeps, Row *rows, long n) {
  double x[4] = {0.01, 0.01, 0.01, 0.01};
  Quant q[2] = {{0, 1.0}, {0, 1.0}};
  static Adapt w;
  memset(&w, 0, sizeof w);
  for (long k = 0; k < n; k++) {
    double t = (double)k * TS, r[6], u[2], v[2];
    for (int i = 0; i < 2; i++) {
      double sn = sin(OMEGA[i] * t), cs = cos(OMEGA[i] * t);
      r[i] = AMP[i] * sn;
      r[2 + i] = AMP[i] * OMEGA[i] * cs;
      r[4 + i] = -AMP[i] * OMEGA[i] * OMEGA[i] * sn;
    }
    double e = C_K == 0.0 || C_RHO == 0.0 ? 1.0 : exp(-C_RHO * t);
    double c = C_K * e + C_H, cdot = -C_RHO * C_K * e;
    if (pd) {
      u[0] = -KP * (x[0] - r[0]) - KD * (x[2] - r[2]);
      u[1] = -KP * (x[1] - r[1]) - KD * (x[3] - r[3]);
    } else {
      proposed(&w, x, r, c, cdot, u);
    }
    for (int i = 0; i < 2; i++) v[i] = clamp(quantize(&q[i], clamp(u[i])));
    Row *o = &rows[k];
    o->t = t;
    memcpy(o->x, x, sizeof o->x);
    o->qd[0] = r[0], o->qd[1] = r[1], o->z1[0] = x[0] - r[0], o->z1[1] = x[1] - r[1];
    o->c = c, o->u[0] = u[0], o->u[1] = u[1], o->v[0] = v[0], o->v[1] = v[1];
    for (int s = 0; s < substeps; s++) rk4(x, v, TS / substeps);
  }
}

static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}
static int cmp(const void *a, const void *b) {
  double d = *(const double *)a - *(const double *)b;
  return (d > 0) - (d < 0);
}

int main(int argc, char **argv) {
  int pd = argc > 1 && strcmp(argv[1], "pd") == 0;
  int substeps = argc > 2 ? atoi(argv[2]) : 1, reps = argc > 4 ? atoi(argv[4]) : 1;
  const char *out = argc > 3 ? argv[3] : "-";
  long n = (long)(DURATION / TS + 0.5);
  if (substeps < 1 || reps < 1) return 2;
  Row *rows = malloc(sizeof(Row) * n);
  double *times = malloc(sizeof(double) * reps);
  if (!rows || !times) return 1;
  levels_init();
  for (int i = 0; i < reps; i++) {
    double t0 = now();
    run(pd, substeps, rows, n);
    times[i] = now() - t0;
  }
  qsort(times, reps, sizeof(double), cmp);
  printf("%s substeps=%d samples=%ld loop best %.6f s median %.6f s\n", pd ? "pd" : "proposed",
         substeps, n, times[0], times[reps / 2]);
  if (strcmp(out, "-") != 0) {
    FILE *f = fopen(out, "w");
    if (!f) return 1;
    fprintf(f, "t,theta,psi,theta_dot,psi_dot,theta_d,psi_d,z11,z12,c,u1,u2,qu1,qu2\n");
    for (long k = 0; k < n; k++) {
      const Row *o = &rows[k];
      double v[14] = {o->t, o->x[0], o->x[1], o->x[2], o->x[3], o->qd[0], o->qd[1],
                      o->z1[0], o->z1[1], o->c, o->u[0], o->u[1], o->v[0], o->v[1]};
      for (int j = 0; j < 14; j++) fprintf(f, j ? ",%.17g" : "%.17g", v[j]);
      fputc('\n', f);
    }
    fclose(f);
  }
  free(rows);
  free(times);
  return 0;
}
