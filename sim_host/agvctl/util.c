/* agvctl: messages, clocks, signals, number formatting, display names. */
#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "agvctl/agvctl.h"

static const char *g_prog = "agvctl";
volatile sig_atomic_t g_stop = 0;

static void on_signal(int sig)
{
    (void)sig;
    g_stop = 1;
}

void install_signals(void)
{
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = 0; /* no SA_RESTART: poll returns EINTR and we look at g_stop */
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
}

void errmsg(const char *fmt, ...)
{
    va_list ap;
    fflush(stdout); /* keep the order of output and messages */
    va_start(ap, fmt);
    fprintf(stderr, "%s: ", g_prog);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
}

static uint64_t clock_ns(clockid_t c)
{
    struct timespec ts;
    clock_gettime(c, &ts);
    return (uint64_t)ts.tv_sec * 1000000000ull + (uint64_t)ts.tv_nsec;
}

uint64_t mono_ns(void)
{
    return clock_ns(CLOCK_MONOTONIC);
}

uint64_t real_ns(void)
{
    return clock_ns(CLOCK_REALTIME);
}

void sleep_until_mono(uint64_t t_ns)
{
    struct timespec ts = { .tv_sec = (time_t)(t_ns / 1000000000ull),
                           .tv_nsec = (long)(t_ns % 1000000000ull) };
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR && !g_stop) {
    }
}

void format_float(float v, char *buf, size_t n)
{
    for (int prec = 6; prec <= 9; prec++) {
        snprintf(buf, n, "%.*g", prec, (double)v);
        if (strtof(buf, NULL) == v || isnan(v)) {
            return;
        }
    }
}

/* ---- display names ---------------------------------------------------------- */

static const char *lower_copy(const char *name, char *buf, size_t n)
{
    if (name == NULL || n == 0u) {
        return "?";
    }
    size_t k = 0;
    for (; name[k] != '\0' && k + 1u < n; k++) {
        buf[k] = (char)tolower((unsigned char)name[k]);
    }
    buf[k] = '\0';
    return buf;
}

const char *status_bit_name(agv_status_field_t field, unsigned bit, char *buf, size_t n)
{
    return lower_copy(agv_status_name(field, bit), buf, n);
}

const char *state_name(unsigned state, char *buf, size_t n)
{
    return lower_copy(agv_status_name(AGV_STATUS_STATE, state), buf, n);
}

/* ERROR_PASSIVE -> "passive", BUS_OFF -> "bus-off": the short form agvctl
 * has always printed for BUS_STATUS bus_state. */
const char *bus_state_name(unsigned bus_state, char *buf, size_t n)
{
    const char *name = agv_status_name(AGV_STATUS_BUS_STATE, bus_state);
    if (name != NULL && strncmp(name, "ERROR_", 6) == 0) {
        name += 6;
    }
    lower_copy(name, buf, n);
    if (name == NULL) {
        return "?";
    }
    for (char *p = buf; *p != '\0'; p++) {
        *p = *p == '_' ? '-' : *p;
    }
    return buf;
}

/* Entries of a designated-initializer table may be NULL (a gap). */
#define NAME_OF(tab, i) \
    ((size_t)(i) < sizeof(tab) / sizeof((tab)[0]) && (tab)[(i)] != NULL ? (tab)[(i)] : "?")

const char *mode_name(unsigned mode)
{
    static const char *const k_names[] = {
        [AGV_CAN_MODE_DISABLE] = "disable",
        [AGV_CAN_MODE_ENABLE] = "enable",
        [AGV_CAN_MODE_ESTOP] = "estop",
        [AGV_CAN_MODE_CLEAR_FAULTS] = "clear_faults",
        [AGV_CAN_MODE_IDENTIFY] = "identify",
    };
    return NAME_OF(k_names, mode);
}

const char *param_op_name(unsigned op)
{
    static const char *const k_names[] = {
        [AGV_CAN_OP_READ] = "read",
        [AGV_CAN_OP_WRITE] = "write",
        [AGV_CAN_OP_SAVE] = "save",
        [AGV_CAN_OP_RESTORE_DEFAULTS] = "restore_defaults",
    };
    return NAME_OF(k_names, op);
}

const char *param_status_name(unsigned status)
{
    static const char *const k_names[] = {
        [AGV_CAN_PST_OK] = "ok",
        [AGV_CAN_PST_UNKNOWN_PARAM] = "unknown param",
        [AGV_CAN_PST_OUT_OF_RANGE] = "out of range",
        [AGV_CAN_PST_READ_ONLY_WHILE_ENABLED] = "read-only while enabled",
        [AGV_CAN_PST_BAD_OP] = "bad op",
        [AGV_CAN_PST_STORAGE_ERROR] = "storage error",
        [AGV_CAN_PST_NOT_A_NUMBER] = "not a number",
    };
    return NAME_OF(k_names, status);
}

const char *twist_frame_name(unsigned frame)
{
    static const char *const k_names[] = { "body", "world" };
    return NAME_OF(k_names, frame);
}
