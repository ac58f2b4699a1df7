/*
 * mypd.c: the PD of Eq. 62 as a helictl plugin, with the built-in `pd`'s arithmetic
 * operation for operation (crates/core/src/controller/pd.rs), so its trace equals
 * controller = "pd"'s bit for bit. Build it (from this folder):
 *
 *   cc -O2 -std=c99 -fPIC -shared -ffp-contract=off -I../../include -o libmypd.so mypd.c
 *
 * -ffp-contract=off keeps a*b - c*d two roundings apart as Rust computes it (no fused
 * multiply-add).
 */
#include <float.h>
#include <math.h>
#include <stdlib.h>

#include "helictl_plugin.h"
#include "config.h"

typedef struct {
    double kp[2]; /* V/rad */
    double kd[2]; /* V s/rad */
} MyPd;

static void *mypd_create(const char *config_json, char *err, size_t err_len) {
    MyPd pd;
    if (cfg_vec2(config_json, "kp", pd.kp, err, err_len) != 0) return NULL;
    if (cfg_vec2(config_json, "kd", pd.kd, err, err_len) != 0) return NULL;
    for (int i = 0; i < 2; i++) {
        if (!isfinite(pd.kp[i]) || !isfinite(pd.kd[i])) {
            snprintf(err, err_len, "params.kp and params.kd must be finite");
            return NULL;
        }
    }
    return cfg_instance(&pd, sizeof pd, err, err_len);
}

/* The built-in's finite_command: NaN -> 0 V, +-inf -> +-DBL_MAX (saturated downstream). */
static double finite_command(double v) {
    if (isfinite(v)) return v;
    if (isnan(v)) return 0.0;
    return v > 0 ? DBL_MAX : -DBL_MAX;
}

static int mypd_step(void *self, double t, const double y[4], const double ref[6], double u[2]) {
    const MyPd *pd = self;
    (void)t;
    for (int i = 0; i < 2; i++) {
        double z1 = y[i] - ref[i];             /* z1 = q1 - q_d */
        double z1_dot = y[2 + i] - ref[2 + i]; /* z1' = q2 - q_d' */
        u[i] = finite_command(-pd->kp[i] * z1 - pd->kd[i] * z1_dot);
    }
    return 0;
}

static void mypd_destroy(void *self) { free(self); }

static const HelictlPluginV1 MYPD = {
    .abi = HELICTL_PLUGIN_ABI,
    .name = "mypd",
    .create = mypd_create,
    .step = mypd_step,
    .reset = NULL, /* stateless */
    .destroy = mypd_destroy,
};

const HelictlPluginV1 *helictl_plugin_v1(void) { return &MYPD; }
