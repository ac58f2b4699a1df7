/*
 * helictl_sfun.c: see helictl_sfun.h. Not run here (no MATLAB): see docs/matlab.md.
 */
#include "helictl_sfun.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "helictl.h"

#if defined(MATLAB_MEX_FILE)
#include "mex.h"
#define HELICTL_REPORT(...) mexPrintf(__VA_ARGS__)
#else
#define HELICTL_REPORT(...) fprintf(stderr, __VA_ARGS__)
#endif

static char *to_string(const uint8_t *codes, int32_t n) {
    char *s = (char *)malloc((size_t)(n > 0 ? n : 0) + 1);
    if (!s) return NULL;
    for (int32_t i = 0; i < n; i++) s[i] = (char)codes[i];
    s[n > 0 ? n : 0] = '\0';
    return s;
}

void helictl_sfun_start(void **work, const uint8_t *scenario, int32_t n_scenario,
                        const uint8_t *controller, int32_t n_controller) {
    HelictlController *c = NULL;
    char *scn = to_string(scenario, n_scenario);
    char *ctl = to_string(controller, n_controller);
    if (scn && ctl && helictl_controller_from_file(scn, ctl, NULL, &c) != HELICTL_OK) {
        HELICTL_REPORT("helictl: %s\n", helictl_last_error());
        c = NULL;
    }
    free(scn);
    free(ctl);
    work[0] = c;
}

void helictl_sfun_output(void *work, double t, const double *measurement,
                         const double *reference, double use_reference, double *u_cmd,
                         double *v_app) {
    HelictlController *c = (HelictlController *)work;
    int32_t s = helictl_controller_step(c, t, measurement, use_reference != 0.0 ? reference : NULL,
                                        u_cmd, v_app);
    if (s != HELICTL_OK) {
        /* Safe output on any failure (no handle, non-finite measurement): motors off. */
        u_cmd[0] = u_cmd[1] = 0.0;
        v_app[0] = v_app[1] = 0.0;
    }
}

void helictl_sfun_terminate(void *work) {
    helictl_controller_free((HelictlController *)work);
}
