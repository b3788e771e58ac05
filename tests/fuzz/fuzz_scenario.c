/*
 * libFuzzer harness: scenario specs (sim_host/scenario/scenario.c), under
 * ASan and UBSan.
 *
 * Any string goes to sim_scenario_parse_ex. When it is accepted the
 * scenario must satisfy scenario.h's ranges (duration in (0, 3600] s,
 * |speeds| within sim_scenario_speed_limit(), v0 > 0, |psi_f| <= 180 deg,
 * 0 <= t0 < duration for a step), and describe() must give a spec that
 * parses to the same scenario (within the 10 significant digits describe
 * writes) and describes to the same string (parse(describe(x)) = x). The
 * command and the reference state at times in and around the scenario
 * must be finite, and zero outside it. A refused spec must come with a
 * reason.
 */
#include <math.h>

#include "fuzz_util.h"
#include "scenario/scenario.h"

static bool close_to(double a, double b) { return fabs(a - b) <= 1e-9 * fmax(1.0, fabs(b)); }

static void check_ranges(const char *spec, const sim_scenario_t *s)
{
    const double v_max = sim_scenario_speed_limit();
    bool ok = s->duration_s > 0.0 && s->duration_s <= SIM_SCENARIO_T_MAX;
    if (s->kind == SIM_SCENARIO_TURNING) {
        ok = ok && s->v0_m_s > 0.0 && s->v0_m_s <= v_max && fabs(s->psi_f_rad) <= M_PI + 1e-12;
    } else if (s->kind == SIM_SCENARIO_STEP) {
        ok = ok && fabs(s->vx_m_s) <= v_max && fabs(s->vy_m_s) <= v_max &&
             fabs(s->wz_rad_s) <= v_max && s->t0_s >= 0.0 && s->t0_s < s->duration_s;
    } else {
        ok = false;
    }
    if (!ok) {
        fz_fail(0, "'%s' accepted out of range (kind %d, duration %g, v0 %g, psi_f %g, "
                "v %g %g %g, t0 %g)", spec, s->kind, s->duration_s, s->v0_m_s, s->psi_f_rad,
                s->vx_m_s, s->vy_m_s, s->wz_rad_s, s->t0_s);
    }
}

static void check_signals(const char *spec, const sim_scenario_t *s, double frac)
{
    const double d = s->duration_s;
    const double times[] = {-1.0, 0.0, frac * d, 0.5 * d, d, d + 1e-6, 1e300, (double)NAN};
    for (size_t i = 0; i < sizeof times / sizeof times[0]; i++) {
        double vx = 1.0, vy = 1.0, wz = 1.0;
        bool world = true;
        sim_scenario_twist(s, times[i], &vx, &vy, &wz, &world);
        if (!isfinite(vx) || !isfinite(vy) || !isfinite(wz)) {
            fz_fail(0, "'%s': twist at t = %g not finite", spec, times[i]);
        }
        if (!(times[i] >= 0.0 && times[i] <= d) && (vx != 0.0 || vy != 0.0 || wz != 0.0)) {
            fz_fail(0, "'%s': twist at t = %g outside the scenario is not zero", spec, times[i]);
        }
        sim_scenario_sample_t o;
        if (sim_scenario_sample(s, times[i], &o) != 0) {
            fz_fail(0, "'%s': sample at %g failed", spec, times[i]);
        }
        const double v[] = {o.v_m_s, o.psi_rad, o.psi_dot_rad_s, o.theta_rad, o.theta_dot_rad_s,
                            o.curvature_1_m, o.x_m, o.y_m};
        for (size_t k = 0; k < sizeof v / sizeof v[0]; k++) {
            if (!isfinite(v[k])) {
                fz_fail(0, "'%s': sample at t = %g, field %zu not finite", spec, times[i], k);
            }
        }
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char spec[300];
    const size_t n = size < sizeof spec - 1u ? size : sizeof spec - 1u;
    memcpy(spec, data, n);
    spec[n] = '\0';
    sim_scenario_t s;
    memset(&s, 0x5A, sizeof s);
    char err[200];
    if (sim_scenario_parse_ex(spec, &s, err, sizeof err) != 0) {
        if (err[0] == '\0') {
            fz_fail(0, "'%s' refused without a reason", spec);
        }
        return 0;
    }
    check_ranges(spec, &s);
    char d1[300];
    char d2[300];
    sim_scenario_describe(&s, d1, sizeof d1);
    sim_scenario_t t;
    if (sim_scenario_parse_ex(d1, &t, err, sizeof err) != 0) {
        fz_fail(0, "'%s' describes as '%s', which does not parse: %s", spec, d1, err);
    }
    sim_scenario_describe(&t, d2, sizeof d2);
    if (strcmp(d1, d2) != 0 || t.kind != s.kind || !close_to(t.duration_s, s.duration_s) ||
        !close_to(t.v0_m_s, s.v0_m_s) || !close_to(t.psi_f_rad, s.psi_f_rad) ||
        t.follow_heading != s.follow_heading || !close_to(t.vx_m_s, s.vx_m_s) ||
        !close_to(t.vy_m_s, s.vy_m_s) || !close_to(t.wz_rad_s, s.wz_rad_s) ||
        !close_to(t.t0_s, s.t0_s) || t.step_world != s.step_world) {
        fz_fail(0, "'%s' -> '%s' -> '%s': not the same scenario", spec, d1, d2);
    }
    check_signals(spec, &s, size > 0u ? (double)data[0] / 255.0 : 0.3);
    return 0;
}
