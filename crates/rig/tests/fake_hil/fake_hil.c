/*
 * A fake Quanser HIL library for the tests of `--rig quanser://…` (docs/quanser.md). It
 * exports the functions of the SDK's hil.h that the backend calls, with their documented
 * prototypes, and stands in for a card wired to a 2-DOF helicopter:
 *
 * - every call is logged, one line with its arguments, appended to the file FAKE_HIL_LOG
 *   names;
 * - the order is enforced: a non-zero write before the watchdog's analog expiration state
 *   is set and the watchdog started is refused and logged as a VIOLATION, and so is a
 *   close while outputs are driven, a task still exists or the watchdog still runs;
 * - the watchdog expires when not reloaded within its timeout on CLOCK_MONOTONIC: the
 *   outputs go to 0 V, writes are refused with FAKE_ERR_WATCHDOG, reloads return 0;
 *   FAKE_HIL_WITHHOLD_RELOAD_AFTER=N makes reloads after the N-th not count;
 * - the encoder reader task paces hil_task_read_encoder on CLOCK_MONOTONIC at its
 *   frequency, and the helicopter of SPEC §1 (Eq. 1-2, Table II parameters of the paper)
 *   is integrated from the voltages written (channel 0 front, 1 back) by RK4 steps of at
 *   most 1 ms; encoder channel 0 counts pitch, 1 yaw (FAKE_HIL_CPR, default 4096,8192;
 *   FAKE_HIL_SIGN, default 1,1, -1 counting against the angle), from the absolute angles
 *   FAKE_HIL_Q0 (default 0,0) at which the fake starts; the motors see the card's outputs
 *   times FAKE_HIL_GAIN (default 1,1, an amplifier's gain);
 * - hil_open accepts identifier "0" of any card type and fails otherwise
 *   (FAKE_ERR_NO_CARD, text from msg_get_error_messageA).
 *
 * Build: cc -shared -fPIC -O2 -o libhil.so fake_hil.c -lm
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define TWO_PI 6.283185307179586

typedef int t_error;
typedef int t_int32;
typedef unsigned int t_uint32;
typedef unsigned int t_uint;
typedef double t_double;
typedef struct tag_card *t_card;
typedef struct tag_task *t_task;

#define FAKE_ERR_WATCHDOG (-1100)
#define FAKE_ERR_ORDER (-1101)
#define FAKE_ERR_NO_CARD (-1102)
#define FAKE_ERR_ARG (-1103)

struct tag_card {
    int open;
    double q[2], w[2];    /* the helicopter: angles and rates (rad, rad/s) */
    double t;             /* plant time (s since the card opened) */
    double v[2];          /* voltages held: front, back */
    double zero[2];       /* angle at zero counts */
    int cpr[2];
    int sign[2];          /* FAKE_HIL_SIGN: +1 counts with the angle, -1 against it */
    double gain[2];       /* FAKE_HIL_GAIN: motor volts per card volt */
    int expiry_set, wd_started, wd_expired;
    double wd_timeout;
    long long last_reload_ns, t0_ns;
    long reloads, withhold_after;
    int task_exists;
};

struct tag_task {
    int started;
    double period;
    long long start_ns;
    unsigned long long k;
    t_uint32 ch[2];
};

static struct tag_card card_;
static struct tag_task task_;
static FILE *log_;

static long long now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static void logf_(const char *fmt, ...) {
    if (!log_) {
        const char *p = getenv("FAKE_HIL_LOG");
        log_ = fopen(p && *p ? p : "/dev/null", "a");
        if (!log_) return;
    }
    va_list ap;
    va_start(ap, fmt);
    vfprintf(log_, fmt, ap);
    va_end(ap);
    fputc('\n', log_);
}

static void violation(const char *what) {
    logf_("VIOLATION %s", what);
    if (log_) fflush(log_);
}

/* SPEC §1, Eq. 1-2 with the paper's Table II. */
static void accel(const double q[2], const double w[2], const double v[2], double a[2]) {
    const double jf = 0.0215, jd = 0.0237, l = 0.0025, m = 1.0750, df = 0.0071, dd = 0.0220;
    const double kpp = 0.0011, kpy = 0.0021, kyp = -0.0027, kyy = 0.0022, g = 9.81;
    double s = sin(q[0]), c = cos(q[0]), ml2 = m * l * l;
    a[0] = (-m * g * l * c - df * w[0] - ml2 * w[1] * w[1] * s * c + kpp * v[0] + kpy * v[1]) /
           (jf + ml2);
    a[1] = (-dd * w[1] + 2.0 * ml2 * w[1] * w[0] * s * c + kyp * v[0] + kyy * v[1]) /
           (jd + ml2 * c * c);
}

static void rk4(double h) {
    struct tag_card *c = &card_;
    double q[2], w[2], k1[4], k2[4], k3[4], k4[4], a[2];
    accel(c->q, c->w, c->v, a);
    k1[0] = c->w[0]; k1[1] = c->w[1]; k1[2] = a[0]; k1[3] = a[1];
    for (int i = 0; i < 2; i++) { q[i] = c->q[i] + h / 2 * k1[i]; w[i] = c->w[i] + h / 2 * k1[2 + i]; }
    accel(q, w, c->v, a);
    k2[0] = w[0]; k2[1] = w[1]; k2[2] = a[0]; k2[3] = a[1];
    for (int i = 0; i < 2; i++) { q[i] = c->q[i] + h / 2 * k2[i]; w[i] = c->w[i] + h / 2 * k2[2 + i]; }
    accel(q, w, c->v, a);
    k3[0] = w[0]; k3[1] = w[1]; k3[2] = a[0]; k3[3] = a[1];
    for (int i = 0; i < 2; i++) { q[i] = c->q[i] + h * k3[i]; w[i] = c->w[i] + h * k3[2 + i]; }
    accel(q, w, c->v, a);
    k4[0] = w[0]; k4[1] = w[1]; k4[2] = a[0]; k4[3] = a[1];
    for (int i = 0; i < 2; i++) {
        c->q[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
        c->w[i] += h / 6 * (k1[2 + i] + 2 * k2[2 + i] + 2 * k3[2 + i] + k4[2 + i]);
    }
}

static void advance_to(double t) {
    while (card_.t < t - 1e-12) {
        double h = t - card_.t < 0.001 ? t - card_.t : 0.001;
        rk4(h);
        card_.t += h;
    }
}

/* The watchdog, checked at every call: not reloaded in time, it sets 0 V. */
static void check_watchdog(void) {
    struct tag_card *c = &card_;
    if (c->wd_started && !c->wd_expired &&
        now_ns() - c->last_reload_ns > (long long)(c->wd_timeout * 1e9)) {
        advance_to((now_ns() - c->t0_ns) * 1e-9);
        c->wd_expired = 1;
        c->v[0] = c->v[1] = 0.0;
        logf_("EXPIRED");
    }
}

static int counts(int axis) {
    return card_.sign[axis] * (int)floor((card_.q[axis] - card_.zero[axis]) * card_.cpr[axis] / TWO_PI);
}

static void pair_env(const char *name, double out[2]) {
    const char *s = getenv(name);
    if (s && *s) sscanf(s, "%lf,%lf", &out[0], &out[1]);
}

t_error hil_open(const char *card_type, const char *card_identifier, t_card *card) {
    logf_("hil_open %s %s", card_type, card_identifier);
    if (strcmp(card_identifier, "0") != 0) return FAKE_ERR_NO_CARD;
    if (card_.open) return FAKE_ERR_ORDER;
    memset(&card_, 0, sizeof card_);
    memset(&task_, 0, sizeof task_);
    double q0[2] = {0, 0}, cpr[2] = {4096, 8192}, sign[2] = {1, 1}, gain[2] = {1, 1};
    pair_env("FAKE_HIL_Q0", q0);
    pair_env("FAKE_HIL_CPR", cpr);
    pair_env("FAKE_HIL_SIGN", sign);
    pair_env("FAKE_HIL_GAIN", gain);
    const char *w = getenv("FAKE_HIL_WITHHOLD_RELOAD_AFTER");
    card_.withhold_after = w && *w ? atol(w) : -1;
    for (int i = 0; i < 2; i++) {
        card_.q[i] = q0[i];
        card_.cpr[i] = (int)cpr[i];
        card_.sign[i] = sign[i] < 0 ? -1 : 1;
        card_.gain[i] = gain[i];
    }
    card_.open = 1;
    card_.t0_ns = now_ns();
    *card = &card_;
    return 0;
}

t_error hil_close(t_card card) {
    logf_("hil_close");
    if (card != &card_ || !card->open) return FAKE_ERR_ARG;
    if ((card->v[0] != 0.0 || card->v[1] != 0.0) && !card->wd_expired)
        violation("hil_close with the outputs driven (no 0 V written)");
    if (card->task_exists) violation("hil_close with a task not deleted");
    if (card->wd_started) violation("hil_close with the watchdog running");
    card->open = 0;
    if (log_) fflush(log_);
    return 0;
}

t_error hil_set_encoder_counts(t_card card, const t_uint32 ch[], t_uint32 n, const t_int32 buf[]) {
    if (card != &card_ || n != 2) return FAKE_ERR_ARG;
    logf_("hil_set_encoder_counts %u,%u %d,%d", ch[0], ch[1], buf[0], buf[1]);
    check_watchdog();
    for (t_uint32 i = 0; i < n; i++) {
        if (ch[i] > 1) return FAKE_ERR_ARG;
        card->zero[ch[i]] = card->q[ch[i]] - card->sign[ch[i]] * buf[i] * TWO_PI / card->cpr[ch[i]];
    }
    return 0;
}

t_error hil_read_encoder(t_card card, const t_uint32 ch[], t_uint32 n, t_int32 buf[]) {
    if (card != &card_ || n != 2) return FAKE_ERR_ARG;
    check_watchdog();
    advance_to((now_ns() - card->t0_ns) * 1e-9);
    for (t_uint32 i = 0; i < n; i++) {
        if (ch[i] > 1) return FAKE_ERR_ARG;
        buf[i] = counts(ch[i]);
    }
    logf_("hil_read_encoder %u,%u -> %d,%d", ch[0], ch[1], buf[0], buf[1]);
    return 0;
}

t_error hil_write_analog(t_card card, const t_uint32 ch[], t_uint32 n, const t_double buf[]) {
    if (card != &card_ || n != 2) return FAKE_ERR_ARG;
    logf_("hil_write_analog %u,%u %.6f,%.6f", ch[0], ch[1], buf[0], buf[1]);
    check_watchdog();
    if (card->wd_expired) return FAKE_ERR_WATCHDOG;
    int nonzero = buf[0] != 0.0 || buf[1] != 0.0;
    if (nonzero && !(card->expiry_set && card->wd_started)) {
        violation("non-zero hil_write_analog before the watchdog was configured and started");
        return FAKE_ERR_ORDER;
    }
    advance_to((now_ns() - card->t0_ns) * 1e-9);
    for (t_uint32 i = 0; i < n; i++) {
        if (ch[i] > 1) return FAKE_ERR_ARG;
        card->v[ch[i]] = card->gain[ch[i]] * buf[i];
    }
    return 0;
}

t_error hil_watchdog_set_analog_expiration_state(t_card card, const t_uint ch[], t_uint n,
                                                 const t_double v[]) {
    if (card != &card_ || n != 2) return FAKE_ERR_ARG;
    logf_("hil_watchdog_set_analog_expiration_state %u,%u %.6f,%.6f", ch[0], ch[1], v[0], v[1]);
    if (v[0] != 0.0 || v[1] != 0.0) violation("expiration state is not 0 V");
    card->expiry_set = 1;
    return 0;
}

t_error hil_watchdog_start(t_card card, t_double timeout) {
    if (card != &card_) return FAKE_ERR_ARG;
    logf_("hil_watchdog_start %.6f", timeout);
    if (!card->expiry_set) violation("hil_watchdog_start before the expiration state");
    card->wd_started = 1;
    card->wd_timeout = timeout;
    card->last_reload_ns = now_ns();
    return 0;
}

t_error hil_watchdog_reload(t_card card) {
    if (card != &card_) return FAKE_ERR_ARG;
    check_watchdog();
    card->reloads++;
    int withheld = card->withhold_after >= 0 && card->reloads > card->withhold_after;
    if (!card->wd_expired && !withheld) card->last_reload_ns = now_ns();
    logf_("hil_watchdog_reload -> %d%s", !card->wd_expired, withheld ? " (withheld)" : "");
    return !card->wd_expired;
}

t_error hil_watchdog_is_expired(t_card card) {
    if (card != &card_) return FAKE_ERR_ARG;
    check_watchdog();
    logf_("hil_watchdog_is_expired -> %d", card->wd_expired);
    return card->wd_expired;
}

t_error hil_watchdog_stop(t_card card) {
    if (card != &card_) return FAKE_ERR_ARG;
    logf_("hil_watchdog_stop");
    card->wd_started = 0;
    return 0;
}

t_error hil_task_create_encoder_reader(t_card card, t_uint32 samples_in_buffer, const t_uint32 ch[],
                                       t_uint32 n, t_task *task) {
    if (card != &card_ || n != 2 || ch[0] > 1 || ch[1] > 1) return FAKE_ERR_ARG;
    logf_("hil_task_create_encoder_reader %u %u,%u", samples_in_buffer, ch[0], ch[1]);
    if (card->task_exists) return FAKE_ERR_ORDER;
    memset(&task_, 0, sizeof task_);
    task_.ch[0] = ch[0];
    task_.ch[1] = ch[1];
    card->task_exists = 1;
    *task = &task_;
    return 0;
}

t_error hil_task_start(t_task task, int clock, t_double frequency, t_uint32 num_samples) {
    if (task != &task_ || !card_.task_exists || !(frequency > 0)) return FAKE_ERR_ARG;
    logf_("hil_task_start %d %.3f %u", clock, frequency, num_samples);
    task->started = 1;
    task->period = 1.0 / frequency;
    task->start_ns = now_ns();
    task->k = 0;
    return 0;
}

/* One sample per call, each at start + k·Ts on the monotonic clock (a late reader gets its
 * buffered samples at once, as from a card's buffer). */
t_error hil_task_read_encoder(t_task task, t_uint32 num_samples, t_int32 buf[]) {
    if (task != &task_ || !task->started || num_samples != 1) return FAKE_ERR_ARG;
    long long due = task->start_ns + (long long)(task->k * task->period * 1e9);
    struct timespec ts = {due / 1000000000LL, due % 1000000000LL};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) != 0) {
    }
    check_watchdog();
    advance_to((due - card_.t0_ns) * 1e-9);
    buf[0] = counts(task->ch[0]);
    buf[1] = counts(task->ch[1]);
    logf_("hil_task_read_encoder %llu -> %d,%d", task->k, buf[0], buf[1]);
    task->k++;
    return 1;
}

t_error hil_task_stop(t_task task) {
    if (task != &task_) return FAKE_ERR_ARG;
    logf_("hil_task_stop");
    task->started = 0;
    return 0;
}

t_error hil_task_delete(t_task task) {
    if (task != &task_) return FAKE_ERR_ARG;
    logf_("hil_task_delete");
    if (task->started) violation("hil_task_delete of a running task");
    card_.task_exists = 0;
    return 0;
}

t_error msg_get_error_messageA(const char *locale, t_error code, char *buffer, size_t length) {
    (void)locale;
    const char *m = code == FAKE_ERR_WATCHDOG ? "the watchdog expired"
                  : code == FAKE_ERR_ORDER    ? "call out of order"
                  : code == FAKE_ERR_NO_CARD  ? "the fake card was not found"
                  : code == FAKE_ERR_ARG      ? "invalid argument"
                                              : "unknown error";
    snprintf(buffer, length, "fake HIL: %s", m);
    return 0;
}
