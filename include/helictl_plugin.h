/*
 * helictl_plugin.h: the ABI of a helictl controller plugin.
 *
 * A plugin is a shared library that exports one symbol, helictl_plugin_v1, returning a
 * pointer to a static HelictlPluginV1 table. helictl reads `abi` first and calls nothing
 * unless it equals HELICTL_PLUGIN_ABI; the plugin owns its state behind the opaque
 * `void *self` that `create` returns. A scenario names the library:
 *
 *     [[controller]]
 *     kind = "plugin"
 *     name = "my-pd"
 *     library = "plugins/libmypd.so"     # relative to the scenario file, or absolute
 *     params = { kp = [36.0, 36.0], kd = [40.0, 40.0] }
 *
 * and runs it as any built-in controller: `helictl run`, `compare`, `sweep` (every params
 * key is a --set and sweep path, controller.my-pd.params.kp), `tune` and `fly`. Its command
 * goes through the scenario's actuator chain (saturation, quantizer) as a built-in's does.
 *
 * Threads: helictl may call `create` from several threads at once (a sweep makes one
 * instance per run, in parallel), so `create` must not touch unguarded global state. An
 * instance is used by one thread at a time, but may be moved to another thread between
 * calls. Nothing of helictl is called back from a plugin.
 *
 * Units: rad, rad/s, rad/s^2, V, s. Build with -fPIC -shared; see examples/plugin/.
 */
#ifndef HELICTL_PLUGIN_H
#define HELICTL_PLUGIN_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* The ABI version this header describes. */
#define HELICTL_PLUGIN_ABI 1

typedef struct HelictlPluginV1 {
    uint32_t abi;             /* HELICTL_PLUGIN_ABI */
    const char *name;         /* NUL-terminated, static; shown in messages (NULL: the file name) */
    /* config_json: {"params": {...the table above...}, "sample_period": Ts,
       "plant": {...the nominal [plant] parameters...}, "constraint": {"k":..,"rho":..,"h":..}}
       (the plant under the scenario's names: J_f, J_d, l, m, D_f, D_d, K_pp, K_py, K_yp,
       K_yy, g). Returns a new instance, or NULL after writing a NUL-terminated message of
       at most err_len bytes into err (shown to the user: name the bad parameter). May
       allocate and block; must not keep config_json. Required. */
    void *(*create)(const char *config_json, char *err, size_t err_len);
    /* One control step at sample time t: y = [theta, psi, theta_dot, psi_dot] (after the
       scenario's sensor model), ref = [theta_d, psi_d, theta_d_dot, psi_d_dot,
       theta_d_ddot, psi_d_ddot]; writes the command u = [u_1, u_2] (V) and advances the
       instance's state by one sample period. Returns 0, or non-zero to stop the run with an
       error (the run ends as a failure naming the plugin, the code and t). A u left
       unwritten or non-finite also stops the run. Called once per sample, in real time on
       a rig: must not block, should not allocate. Required. */
    int (*step)(void *self, double t, const double y[4], const double ref[6], double u[2]);
    /* Back to the state `create` made. May be NULL (nothing to reset). */
    void (*reset)(void *self);
    /* Frees the instance; called once, after its last call. May be NULL. */
    void (*destroy)(void *self);
} HelictlPluginV1;

/* The one exported symbol. */
const HelictlPluginV1 *helictl_plugin_v1(void);

#ifdef __cplusplus
}
#endif

#endif /* HELICTL_PLUGIN_H */
