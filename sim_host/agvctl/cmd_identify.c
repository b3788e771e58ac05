/*
 * agvctl identify [WHEELS]: motor identification on the jack stand
 * (docs/identification.md). Reads the model parameters, sends MODE identify
 * and repeats it as the keep-alive, follows IDENT_STATUS until the run is
 * done or aborted, collects the IDENT_RESULT frames, sends MODE disable,
 * reads the parameters again and prints the table: per value the old
 * parameter, each wheel's identified value with its quality, the new live
 * common parameter (the mean); then each wheel's own rows (wK_motor_*,
 * wK_pid_kp, wK_pid_ki, wK_ff_horizon_s), what that wheel's loop runs on.
 */
#include <math.h>
#include <string.h>

#include "agv/motor_ident.h"
#include "agvctl/agvctl.h"

#define IDENT_START_WAIT_MS 500 /* IDENTIFY in HEARTBEAT or IDENT_STATUS by then */
#define N_ITEMS AGV_IDV_COUNT
#define N_WHEELS AGV_WHEEL_COUNT

typedef struct {
    uint16_t hb_id, status_id, result_id;
    bool seen_hb, identifying_seen;
    agv_msg_heartbeat_t hb;
    bool have_status;
    agv_msg_ident_status_t status;
    bool have[N_WHEELS][N_ITEMS];
    agv_msg_ident_result_t res[N_WHEELS][N_ITEMS];
    uint8_t last_phase;
} ident_t;

static const char *const k_item_name[N_ITEMS] = {"R", "L", "Ke", "Kt", "J", "b", "Tc"};
static const char *const k_item_unit[N_ITEMS] = {"ohm", "H", "V s/rad", "N m/A", "kg m^2",
                                                 "N m s/rad", "N m"};
static const char *const k_phase_name[] = {"rest", "wiring", "brake", "locked rotor",
                                           "levels", "stop", "done"};
static const char *const k_abort_name[] = {
    "none", "request", "estop", "fault", "watchdog", "overcurrent", "overspeed", "motion",
    "not_at_rest", "supply", "no_motor", "config", "channel"};
static const char *const k_flag_name[8] = {"NO_CURRENT", "CURRENT_SENSE", "ENCODER_DEAD",
                                           "ROTOR_LOCKED", "ENCODER_SCALE", "FIT", "REVERSED",
                                           "?"};

static int on_ident_frame(void *ctx, const agv_can_frame_t *f, uint64_t ts)
{
    ident_t *id = ctx;
    (void)ts;
    if (f->id == id->hb_id && agv_decode_heartbeat(f, &id->hb) == 0) {
        id->seen_hb = true;
        id->identifying_seen |= id->hb.state == AGV_CAN_STATE_IDENTIFY;
    } else if (f->id == id->status_id && agv_decode_ident_status(f, &id->status) == 0) {
        id->have_status = true;
        id->identifying_seen |= id->status.status == AGV_IDENT_RUNNING ||
                                id->status.status == AGV_IDENT_DONE;
    } else if (f->id == id->result_id) {
        agv_msg_ident_result_t r;
        if (agv_decode_ident_result(f, &r) == 0 && r.motor < N_WHEELS && r.item < N_ITEMS) {
            id->res[r.motor][r.item] = r;
            id->have[r.motor][r.item] = true;
        }
    }
    return 0;
}

/* "13" -> wheels 1 and 3; NULL or "" -> all four. */
static int parse_wheels(const char *s, uint8_t *mask)
{
    *mask = 0u;
    if (s == NULL || *s == '\0') {
        *mask = 0x0Fu;
        return EX_OK;
    }
    for (const char *p = s; *p != '\0'; p++) {
        if (*p < '1' || *p > '4') {
            errmsg("identify: WHEELS '%s': digits 1..4 (e.g. 13 for wheels 1 and 3)", s);
            return EX_USAGE;
        }
        *mask |= (uint8_t)(1u << (unsigned)(*p - '1'));
    }
    return EX_OK;
}

static bool all_results(const ident_t *id, uint8_t mask)
{
    for (int k = 0; k < N_WHEELS; k++) {
        for (int v = 0; v < N_ITEMS && ((mask >> k) & 1u) != 0u; v++) {
            if (!id->have[k][v]) {
                return false;
            }
        }
    }
    return true;
}

static void print_flags(unsigned flags)
{
    for (unsigned bit = 0; bit < 8u; bit++) {
        if ((flags & (1u << bit)) != 0u) {
            printf(" %s", k_flag_name[bit]);
        }
    }
}

/* The model rows of the parameter table, as the identification reports
 * them (J: motor plus the wheel's m_w r^2 / 2). */
#define N_WHEEL_ROWS 9 /* R, L, Ke, Kt, J, b, Kp, Ki, horizon */
typedef struct {
    float v[N_ITEMS];
    float kp, ki, obs, horizon, polarity;
    float wheel[N_WHEELS][N_WHEEL_ROWS]; /* each wheel's own rows (0: the common row) */
} model_t;

static const char *const k_wheel_row[N_WHEEL_ROWS] = {
    "motor_r_ohm", "motor_l_h", "motor_ke_v_s_rad", "motor_kt_nm_a", "motor_j_kg_m2",
    "motor_b_nm_s_rad", "pid_kp", "pid_ki", "ff_horizon_s"};

static int read_wheel_rows(bus_t *b, model_t *m)
{
    int e = EX_OK;
    for (int k = 0; k < N_WHEELS && e == EX_OK; k++) {
        for (int q = 0; q < N_WHEEL_ROWS && e == EX_OK; q++) {
            char name[40];
            snprintf(name, sizeof name, "w%d_%s", k + 1, k_wheel_row[q]);
            e = param_read(b, name, &m->wheel[k][q]);
        }
    }
    return e;
}

static int read_model(bus_t *b, model_t *m)
{
    static const char *const names[N_ITEMS] = {"motor_r_ohm", "motor_l_h", "motor_ke_v_s_rad",
                                               "motor_kt_nm_a", "motor_j_kg_m2",
                                               "motor_b_nm_s_rad", NULL};
    int e = EX_OK;
    for (int v = 0; v < N_ITEMS && e == EX_OK; v++) {
        m->v[v] = NAN;
        if (names[v] != NULL) {
            e = param_read(b, names[v], &m->v[v]);
        }
    }
    float mw = NAN, r = NAN;
    if (e == EX_OK && (e = param_read(b, "wheel_mass_kg", &mw)) == EX_OK &&
        (e = param_read(b, "wheel_radius_m", &r)) == EX_OK) {
        m->v[AGV_IDV_J] += 0.5f * mw * r * r;
    }
    if (e == EX_OK && (e = param_read(b, "pid_kp", &m->kp)) == EX_OK &&
        (e = param_read(b, "pid_ki", &m->ki)) == EX_OK &&
        (e = param_read(b, "enc_observer_bw_rad_s", &m->obs)) == EX_OK &&
        (e = param_read(b, "ff_horizon_s", &m->horizon)) == EX_OK) {
        e = param_read(b, "motor_polarity_mask", &m->polarity);
    }
    if (e == EX_OK) {
        e = read_wheel_rows(b, m);
    }
    return e;
}

/* Each wheel's own rows after the run, what that wheel's loop uses
 * ("common": 0, the common row applies). */
static void print_wheel_rows(const model_t *now)
{
    printf("per-wheel rows (live):\n%-20s", "");
    for (int k = 0; k < N_WHEELS; k++) {
        printf(" W%d%-10s", k + 1, "");
    }
    printf("\n");
    for (int q = 0; q < N_WHEEL_ROWS; q++) {
        printf("wK_%-17s", k_wheel_row[q]);
        for (int k = 0; k < N_WHEELS; k++) {
            char buf[32];
            if (now->wheel[k][q] != 0.0f) {
                format_float(now->wheel[k][q], buf, sizeof buf);
            } else {
                snprintf(buf, sizeof buf, "common");
            }
            printf(" %-12s", buf);
        }
        printf("\n");
    }
}

static void print_table(const ident_t *id, uint8_t mask, const model_t *old, const model_t *now)
{
    printf("%-3s %-10s %-12s", "", "unit", "old");
    for (int k = 0; k < N_WHEELS; k++) {
        if (((mask >> k) & 1u) != 0u) {
            printf(" W%d %-9s %-9s", k + 1, "", "(quality)");
        }
    }
    printf(" %-12s\n", "new (live)");
    for (int v = 0; v < N_ITEMS; v++) {
        char buf[32];
        printf("%-3s %-10s ", k_item_name[v], k_item_unit[v]);
        if (isfinite(old->v[v])) {
            format_float(old->v[v], buf, sizeof buf);
            printf("%-12s", buf);
        } else {
            printf("%-12s", "-");
        }
        for (int k = 0; k < N_WHEELS; k++) {
            if (((mask >> k) & 1u) == 0u) {
                continue;
            }
            const agv_msg_ident_result_t *r = &id->res[k][v];
            if (r->valid) {
                printf(" %-12.6g (%6.3f %%)", (double)r->value, (double)r->quality_pct);
            } else {
                printf(" %-12s %-10s", "-", "");
            }
        }
        if (isfinite(now->v[v])) {
            format_float(now->v[v], buf, sizeof buf);
            printf(" %s\n", buf);
        } else {
            printf(" - (no parameter)\n");
        }
    }
}

static void print_findings(const ident_t *id, uint8_t mask, const model_t *old,
                           const model_t *now)
{
    for (int k = 0; k < N_WHEELS; k++) {
        if (((mask >> k) & 1u) != 0u && id->status.flags[k] != 0u) {
            printf("W%d:", k + 1);
            print_flags(id->status.flags[k]);
            if ((id->status.flags[k] & AGV_IDENT_F_REVERSED) != 0u) {
                printf(" (motor leads swapped against the encoder: corrected in "
                       "motor_polarity_mask; check that the wheel turns forward)");
            }
            printf("\n");
        }
    }
    printf("motor_polarity_mask %.0f -> %.0f; pid_kp %g -> %g, pid_ki %g -> %g, "
           "enc_observer_bw_rad_s %g -> %g, ff_horizon_s %g -> %g\n",
           (double)old->polarity, (double)now->polarity, (double)old->kp, (double)now->kp,
           (double)old->ki, (double)now->ki, (double)old->obs, (double)now->obs,
           (double)old->horizon, (double)now->horizon);
    printf("Kt, J, b, Tc assume the previous Kt/Ke (the gear efficiency): the jack stand "
           "cannot measure torque (docs/identification.md)\n");
}

/* Keep-alive loop until the run is done with every result, aborted, or
 * the timeout; 0 when done. */
static int follow_run(bus_t *b, ident_t *id, uint8_t mask, int timeout_ms, double *t_run)
{
    const uint64_t start = mono_ns();
    const uint64_t deadline = start + (uint64_t)timeout_ms * 1000000ull;
    uint64_t next_keepalive = start;
    id->last_phase = 0xFFu;
    while (!g_stop) {
        const uint64_t now = mono_ns();
        if (now >= deadline) {
            errmsg("identify: not done after %d ms", timeout_ms);
            return EX_TIMEOUT;
        }
        if (now >= next_keepalive) {
            agv_can_frame_t f;
            int e = make_identify(b, mask, &f);
            if (e == EX_OK) {
                e = bus_send(b, &f, "MODE_CMD identify");
            }
            if (e != EX_OK) {
                return e;
            }
            next_keepalive += IDENT_KEEPALIVE_MS * 1000000ull;
        }
        const int e = bus_pump(b, 5, on_ident_frame, id);
        if (e != EX_OK) {
            return e;
        }
        if (!id->identifying_seen && now - start > IDENT_START_WAIT_MS * 1000000ull) {
            char st[32];
            errmsg("identify: node %u did not enter IDENTIFY (state %s; it must be IDLE)",
                   b->node, id->seen_hb ? state_name(id->hb.state, st, sizeof st) : "unknown");
            return EX_REFUSED;
        }
        if (id->have_status && id->status.phase != id->last_phase) {
            id->last_phase = id->status.phase;
            printf("  %5.2f s  %-12s %3u %%\n", (double)(now - start) / 1e9,
                   id->status.phase < 7u ? k_phase_name[id->status.phase] : "?",
                   id->status.progress_pct);
        }
        if (id->have_status && id->status.status == AGV_IDENT_ABORTED) {
            errmsg("identify: aborted (%s)", id->status.abort_reason < 13u
                                                 ? k_abort_name[id->status.abort_reason]
                                                 : "?");
            return EX_REFUSED;
        }
        if (id->have_status && id->status.status == AGV_IDENT_DONE && id->status.applied &&
            all_results(id, mask)) {
            *t_run = (double)(now - start) / 1e9;
            return EX_OK;
        }
    }
    return EX_INTR;
}

int cmd_identify(const opts_t *o, const agvctl_cmd_t *c)
{
    (void)c;
    uint8_t mask = 0u;
    int e = parse_wheels(o->npos > 0 ? o->pos[0] : NULL, &mask);
    if (e != EX_OK) {
        return e;
    }
    const int timeout_ms = (o->given & O_TIMEOUT) != 0u ? o->timeout_ms : IDENT_TIMEOUT_MS;
    bus_t b;
    if ((e = bus_open(&b, o)) != EX_OK) {
        return e;
    }
    install_signals();
    model_t old, now;
    memset(&old, 0, sizeof old);
    memset(&now, 0, sizeof now);
    ident_t id;
    memset(&id, 0, sizeof id);
    id.hb_id = agv_can_id(b.node, AGV_MSG_HEARTBEAT);
    id.status_id = agv_can_id(b.node, AGV_MSG_IDENT_STATUS);
    id.result_id = agv_can_id(b.node, AGV_MSG_IDENT_RESULT);
    double t_run = 0.0;
    if ((e = read_model(&b, &old)) == EX_OK && (e = bus_filter_node(&b, false)) == EX_OK) {
        printf("node %u: identifying wheels%s%s%s%s (wheels must be off the ground)\n", b.node,
               (mask & 1u) ? " 1" : "", (mask & 2u) ? " 2" : "", (mask & 4u) ? " 3" : "",
               (mask & 8u) ? " 4" : "");
        e = follow_run(&b, &id, mask, timeout_ms, &t_run);
    }
    /* Leave IDENTIFY whatever happened (an abort has already stopped it). */
    const int d = send_mode(&b, AGV_CAN_MODE_DISABLE, "MODE_CMD disable");
    if (e == EX_OK && d == EX_OK) {
        e = read_model(&b, &now);
    }
    if (e == EX_OK) {
        printf("node %u: done in %.2f s; results in the live parameters (agvctl save stores "
               "them)\n", b.node, t_run);
        print_table(&id, mask, &old, &now);
        print_wheel_rows(&now);
        print_findings(&id, mask, &old, &now);
        for (int k = 0; k < N_WHEELS; k++) {
            if (((mask >> k) & 1u) != 0u && (id.status.flags[k] & AGV_IDENT_F_FAULTS) != 0u) {
                e = EX_REFUSED;
            }
        }
    } else if (id.have_status) {
        for (int k = 0; k < N_WHEELS; k++) {
            if (id.status.flags[k] != 0u) {
                printf("W%d:", k + 1);
                print_flags(id.status.flags[k]);
                printf("\n");
            }
        }
    }
    bus_close(&b);
    if (g_stop && e == EX_INTR) {
        errmsg("identify interrupted (MODE disable sent)");
    }
    return e != EX_OK ? e : d;
}
