/*
 * closed_loop.c: the helictl controller in a loop written in C.
 *
 * The program integrates the library's plant with its own RK4 (one step per sample
 * period, helictl-sim's default scheme, SPEC §6), steps the library's controller once per sample period, prints
 * the tracking error, and compares its trajectory with helictl_simulate (the `helictl run`
 * of the same scenario). It then checks that misuse returns error codes: a NULL handle, a
 * bad parameter. Exit status 0 when everything holds.
 *
 *   cargo build --release -p helictl-capi
 *   cc -O2 -std=c11 -ffp-contract=off -Iinclude examples/c/closed_loop.c \
 *      target/release/libhelictl.a -lpthread -ldl -lm -o closed_loop
 *   ./closed_loop [controller] [duration_s]      # default: proposed 20
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "helictl.h"

#define CHECK(call)                                                                      \
    do {                                                                                 \
        int32_t status_ = (call);                                                        \
        if (status_ != HELICTL_OK) {                                                     \
            fprintf(stderr, "%s failed (%d): %s\n", #call, (int)status_,                  \
                    helictl_last_error());                                               \
            exit(1);                                                                     \
        }                                                                                \
    } while (0)

/* dx = f(t, x, v) through the library. */
static void f(const HelictlPlant *p, double t, const double x[4], const double v[2], double dx[4]) {
    CHECK(helictl_plant_derivative(p, t, x, v, dx));
}

/* Classic RK4 from t0 to t1 in n equal steps, operation for operation as helictl-sim. */
static void rk4(const HelictlPlant *p, double x[4], const double v[2], double t0, double t1, int n) {
    double h = (t1 - t0) / n, ta = t0;
    for (int i = 1; i <= n; i++) {
        double tb = i == n ? t1 : t0 + i * h;
        double hh = tb - ta, half = 0.5 * hh, tm = ta + half;
        double k1[4], k2[4], k3[4], k4[4], y[4];
        f(p, ta, x, v, k1);
        for (int j = 0; j < 4; j++) y[j] = x[j] + half * k1[j];
        f(p, tm, y, v, k2);
        for (int j = 0; j < 4; j++) y[j] = x[j] + half * k2[j];
        f(p, tm, y, v, k3);
        for (int j = 0; j < 4; j++) y[j] = x[j] + hh * k3[j];
        f(p, tb, y, v, k4);
        for (int j = 0; j < 4; j++) {
            double s = -0.0;
            s += (1.0 / 6.0) * k1[j];
            s += (2.0 / 6.0) * k2[j];
            s += (2.0 / 6.0) * k3[j];
            s += (1.0 / 6.0) * k4[j];
            x[j] += hh * s;
        }
        ta = tb;
    }
}

int main(int argc, char **argv) {
    const char *name = argc > 1 ? argv[1] : "proposed";
    double duration = argc > 2 ? atof(argv[2]) : 20.0;
    char overrides[64];
    snprintf(overrides, sizeof overrides, "sim.duration=%.17g", duration);
    printf("helictl %s, paper-sim, controller %s, %g s\n", helictl_version(), name, duration);

    HelictlController *c = NULL;
    HelictlPlant *plant = NULL;
    CHECK(helictl_controller_from_file("paper-sim", name, overrides, &c));
    CHECK(helictl_plant_new("paper-sim", overrides, &plant));
    double ts;
    CHECK(helictl_controller_sample_period(c, &ts));

    /* The library's own run of the same scenario, for comparison. */
    size_t n = 0;
    CHECK(helictl_simulate_samples("paper-sim", name, overrides, &n));
    double *trace = malloc(n * HELICTL_COLUMNS * sizeof *trace);
    if (!trace) return 1;
    size_t written = 0;
    CHECK(helictl_simulate("paper-sim", name, overrides, trace, n * HELICTL_COLUMNS, &written));

    /* The loop: x_0 of paper-sim, measurement = the true state (ideal sensor). */
    double x[4] = {0.01, 0.01, 0.01, 0.01};
    double sq[2] = {0, 0}, worst_state = 0, worst_input = 0;
    for (size_t k = 0; k < n; k++) {
        double t = (double)k * ts, r[8], u[2], v[2];
        const double *row = trace + k * HELICTL_COLUMNS;
        for (int j = 0; j < 4; j++) worst_state = fmax(worst_state, fabs(x[j] - row[1 + j]));
        CHECK(helictl_controller_reference(c, t, r));
        CHECK(helictl_controller_step(c, t, x, NULL, u, v));
        worst_input = fmax(worst_input, fmax(fabs(v[0] - row[12]), fabs(v[1] - row[13])));
        sq[0] += (x[0] - r[0]) * (x[0] - r[0]);
        sq[1] += (x[1] - r[1]) * (x[1] - r[1]);
        rk4(plant, x, v, t, (double)(k + 1) * ts, 1);
    }
    printf("tracking error: RMS z11 = %.4e rad, RMS z12 = %.4e rad\n", sqrt(sq[0] / n),
           sqrt(sq[1] / n));
    printf("C loop vs helictl_simulate (%zu samples): max |dx| = %.3e, max |dv| = %.3e\n", n,
           worst_state, worst_input);
    int ok = worst_state <= 1e-12 && worst_input <= 1e-12;

    /* Misuse returns error codes, never a crash. */
    double u[2], v[2], y[4] = {0, 0, 0, 0};
    int32_t s_null = helictl_controller_step(NULL, 0.0, y, NULL, u, v);
    printf("step on a NULL handle: %d (%s)\n", (int)s_null, helictl_last_error());
    ok &= s_null == HELICTL_ERR_NULL;
    ok &= helictl_controller_step(c, 0.0, NULL, NULL, u, v) == HELICTL_ERR_NULL;

    HelictlParams p;
    CHECK(helictl_params_default(HELICTL_KIND_PROPOSED, &p));
    p.proposed.k11 = -1.0;
    HelictlController *bad = NULL;
    int32_t s_bad = helictl_controller_from_params(&p, &bad);
    printf("k11 = -1: %d, field %s (%s)\n", (int)s_bad, helictl_last_error_field(),
           helictl_last_error());
    ok &= s_bad == HELICTL_ERR_INPUT && bad == NULL &&
          strcmp(helictl_last_error_field(), "controller.proposed.k11") == 0;
    int32_t s_kind = helictl_params_default(99, &p);
    ok &= s_kind == HELICTL_ERR_INPUT;

    /* A controller from the parameter struct, stepped with a reference supplied by the caller. */
    CHECK(helictl_params_default(HELICTL_KIND_PD, &p));
    HelictlController *pd = NULL;
    CHECK(helictl_controller_from_params(&p, &pd));
    double ref[8] = {0.1, 0.0, 0, 0, 0, 0, 0, 0};
    CHECK(helictl_controller_step(pd, 0.0, y, ref, u, v));
    printf("PD from parameters, q_d = (0.1, 0): u_cmd = (%.3f, %.3f) V, applied (%.3f, %.3f) V\n",
           u[0], u[1], v[0], v[1]);
    /* u = -kp (y - q_d) with kp = 36: 3.6 V; the quantizer keeps it within its epsilon. */
    ok &= fabs(u[0] - 3.6) < 1e-12 && fabs(v[0] - u[0]) <= p.quantizer_epsilon * fabs(u[0]);
    helictl_controller_free(pd);
    helictl_controller_free(NULL);
    helictl_plant_free(NULL);

    helictl_controller_free(c);
    helictl_plant_free(plant);
    free(trace);
    printf(ok ? "closed loop matches the Rust run; errors reported: OK\n" : "FAILED\n");
    return ok ? 0 : 1;
}
