/*
 * supertwist.c: a super-twisting sliding-mode controller (Levant's second-order sliding
 * mode, with a linear term) as a helictl plugin; not one of helictl's built-ins. Per axis,
 * with z1 = q1 - q_d and the sliding variable s = z1' + lambda z1:
 *
 *   u = -ks s - k1 sqrt(|s|) sign(s) + v,    v <- v - k2 Ts sign(s)
 *
 * examples/custom-controller/ implements the same law in Rust operation for operation;
 * the two give identical traces. Build it (from this folder):
 *
 *   cc -O2 -std=c99 -fPIC -shared -ffp-contract=off -I../../include -o libsupertwist.so supertwist.c -lm
 */
#include <math.h>
#include <stdlib.h>

#include "helictl_plugin.h"
#include "config.h"

typedef struct {
    double lambda[2]; /* slope of the sliding surface (1/s) */
    double ks[2];     /* linear gain on s (V s/rad) */
    double k1[2];     /* square-root gain (V / sqrt(rad/s)) */
    double k2[2];     /* gain of the integral of sign(s) (V/s) */
    double ts;        /* sample period (s) */
    double v[2];      /* the integral state (V) */
} SuperTwist;

static void *st_create(const char *config_json, char *err, size_t err_len) {
    SuperTwist st = {0};
    if (cfg_vec2(config_json, "lambda", st.lambda, err, err_len) != 0 ||
        cfg_vec2(config_json, "ks", st.ks, err, err_len) != 0 ||
        cfg_vec2(config_json, "k1", st.k1, err, err_len) != 0 ||
        cfg_vec2(config_json, "k2", st.k2, err, err_len) != 0 ||
        cfg_number(config_json, "sample_period", &st.ts, err, err_len) != 0) {
        return NULL;
    }
    for (int i = 0; i < 2; i++) {
        if (!(st.k1[i] >= 0.0) || !(st.k2[i] >= 0.0) || !isfinite(st.k1[i]) || !isfinite(st.k2[i])) {
            snprintf(err, err_len, "params.k1 and params.k2 must be finite and >= 0");
            return NULL;
        }
    }
    return cfg_instance(&st, sizeof st, err, err_len);
}

static double sign(double s) { return s > 0.0 ? 1.0 : (s < 0.0 ? -1.0 : 0.0); }

static int st_step(void *self, double t, const double y[4], const double ref[6], double u[2]) {
    SuperTwist *st = self;
    (void)t;
    for (int i = 0; i < 2; i++) {
        double z1 = y[i] - ref[i];
        double z1_dot = y[2 + i] - ref[2 + i];
        double s = z1_dot + st->lambda[i] * z1;
        double sg = sign(s);
        u[i] = -st->ks[i] * s - st->k1[i] * sqrt(fabs(s)) * sg + st->v[i];
        st->v[i] = st->v[i] - st->k2[i] * st->ts * sg;
    }
    return 0;
}

static void st_reset(void *self) {
    SuperTwist *st = self;
    st->v[0] = 0.0;
    st->v[1] = 0.0;
}

static void st_destroy(void *self) { free(self); }

static const HelictlPluginV1 SUPERTWIST = {
    .abi = HELICTL_PLUGIN_ABI,
    .name = "supertwist",
    .create = st_create,
    .step = st_step,
    .reset = st_reset,
    .destroy = st_destroy,
};

const HelictlPluginV1 *helictl_plugin_v1(void) { return &SUPERTWIST; }
