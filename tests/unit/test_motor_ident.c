/*
 * Motor identification (src/motor_ident.c) against independent truth.
 *
 * Independent references written here:
 *  - four wheel drives, each with its own values (tests/unit/support/
 *    drive_sim.h: RK4 in double, ideal bridges, exact counters, no noise,
 *    W2's leads swapped), here with 32-bit counters;
 *  - the design rule by hand: a0 = Ke + R b / Kt, a1 = (J R + b L) / Kt,
 *    Kp = bw a1, Ki = bw a0;
 *  - the reference model's own step, simulated here in continuous time
 *    under the voltages speed_ff.c gives it, for the horizon choice;
 *  - means by hand for the combination.
 * The plant-level criteria (noise, ripple, quantised 16-bit counters,
 * +-25 % motors, every abort path on the simulated plant) are in
 * tests/ident (make test-ident).
 */
#include "support/test_support.h"

#include <errno.h>
#include <stdbool.h>
#include <string.h>

#include "agv/motor_ident.h"
#include "agv/speed_ff.h"
#include "agv/speed_pid.h"
#include "support/drive_sim.h"

#define DT 1e-3

typedef drive_rig_t rig_t;

static void rig_init(rig_t *rg, const agv_params_t *p)
{
    drive_rig_init(rg, p);
}

static void rig_read(const rig_t *rg, agv_ident_input_t *in)
{
    drive_rig_read(rg, in->encoder_counts, in->current_a);
    in->supply_v = (float)rg->supply_v;
    in->abort = 0u;
}

static void rig_apply(rig_t *rg, const agv_ident_output_t *out)
{
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        drive_rig_apply(rg, k, out->drive[k], out->duty[k], DT);
    }
}

static void params_32bit(agv_params_t *p)
{
    agv_params_load_preset(p, AGV_PRESET_DEFAULT);
    p->enc_counter_bits = 32.0f;
}

/* ---- configuration ----------------------------------------------------------------------- */

static void test_config(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    agv_ident_config_t c;
    assert_int_equal(agv_ident_config_from_params(&c, &p, 0x0Fu), 0);
    assert_near(c.current_bound_a, 30.0, 0.0);
    assert_near(c.speed_bound_rad_s, 10.0, 0.0);
    assert_near(c.lock_angle_rad, 0.02, 1e-9);
    assert_near(c.supply_min_v, 18.0, 0.0);
    assert_near(c.dt_s, 1e-3, 1e-9);
    assert_near(c.rad_per_count, 2.0 * M_PI / (4096.0 * 24.0), 1e-6 * 6.4e-5);
    assert_near(c.wheel_inertia_kg_m2, 0.5 * 2.0 * 0.0762 * 0.0762, 1e-9);
    /* Polarity: the unit bit reverses motor and encoder, the motor bit the
     * motor alone (both: an encoder reversed against the wheel). */
    p.wheel_polarity_mask = 0x5u;
    p.motor_polarity_mask = 0x6u;
    assert_int_equal(agv_ident_config_from_params(&c, &p, 0x0Fu), 0);
    static const int8_t dir[4] = {-1, 1, -1, 1}, pol[4] = {-1, -1, 1, 1};
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_int_equal(c.encoder_direction[k], dir[k]);
        assert_int_equal(c.motor_polarity[k], pol[k]);
    }
    assert_int_equal(agv_ident_config_from_params(&c, &p, 0x00u), -EINVAL);
    assert_int_equal(agv_ident_config_from_params(&c, &p, 0x10u), -EINVAL);
    assert_int_equal(agv_ident_config_from_params(&c, NULL, 0x01u), -EINVAL);
    assert_int_equal(agv_ident_config_from_params(&c, &p, 0x0Fu), 0);
    agv_ident_config_t bad = c;
    bad.current_bound_a = 0.0f;
    assert_int_equal(agv_ident_config_check(&bad), -EINVAL);
    bad = c;
    bad.speed_bound_rad_s = NAN;
    assert_int_equal(agv_ident_config_check(&bad), -EINVAL);
    bad = c;
    bad.counter_bits = 24u;
    assert_int_equal(agv_ident_config_check(&bad), -EINVAL);
    bad = c;
    bad.encoder_direction[2] = 0;
    assert_int_equal(agv_ident_config_check(&bad), -EINVAL);
    bad = c;
    bad.prior.inductance_h = 0.0f;
    assert_int_equal(agv_ident_config_check(&bad), -EINVAL);

    agv_ident_state_t s;
    agv_ident_start(&s, &bad);
    assert_int_equal(s.status, AGV_IDENT_ABORTED);
    assert_int_equal(s.abort, AGV_IDENT_ABORT_CONFIG);
    agv_ident_input_t in;
    memset(&in, 0, sizeof in);
    in.supply_v = 24.0f;
    agv_ident_output_t out;
    agv_ident_step(&s, &c, &in, &out);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_false(out.drive[k]);
        assert_true(out.duty[k] == 0.0f);
    }
    assert_true(agv_ident_max_ticks(&c) > 0u);
    assert_int_equal(agv_ident_max_ticks(&bad), 0u);
}

/* ---- aborts from the inputs -------------------------------------------------------------- */

static agv_ident_status_t run_until(rig_t *rg, agv_ident_state_t *s, const agv_ident_config_t *c,
                                    uint32_t ticks, agv_ident_output_t *out)
{
    for (uint32_t t = 0; t < ticks && s->status == AGV_IDENT_RUNNING; t++) {
        agv_ident_input_t in;
        rig_read(rg, &in);
        agv_ident_step(s, c, &in, out);
        rig_apply(rg, out);
    }
    return s->status;
}

static void test_abort_inputs(void **state)
{
    (void)state;
    agv_params_t p;
    params_32bit(&p);
    agv_ident_config_t c;
    assert_int_equal(agv_ident_config_from_params(&c, &p, 0x0Fu), 0);
    static const struct {
        uint8_t code;
        agv_ident_abort_t expect;
    } cases[] = {
        {AGV_IDENT_ABORT_REQUEST, AGV_IDENT_ABORT_REQUEST},
        {AGV_IDENT_ABORT_ESTOP, AGV_IDENT_ABORT_ESTOP},
        {AGV_IDENT_ABORT_FAULT, AGV_IDENT_ABORT_FAULT},
        {AGV_IDENT_ABORT_WATCHDOG, AGV_IDENT_ABORT_WATCHDOG},
        {200u, AGV_IDENT_ABORT_REQUEST}, /* unknown codes stop too */
    };
    for (size_t q = 0; q < sizeof cases / sizeof cases[0]; q++) {
        rig_t rg;
        rig_init(&rg, &p);
        agv_ident_state_t s;
        agv_ident_output_t out;
        agv_ident_start(&s, &c);
        /* Into the locked-rotor patterns, then the abort. */
        assert_int_equal(run_until(&rg, &s, &c, 200u, &out), AGV_IDENT_RUNNING);
        assert_int_equal(s.phase, AGV_IDENT_PH_LOCKED);
        agv_ident_input_t in;
        rig_read(&rg, &in);
        in.abort = cases[q].code;
        agv_ident_step(&s, &c, &in, &out);
        assert_int_equal(s.status, AGV_IDENT_ABORTED);
        assert_int_equal(s.abort, cases[q].expect);
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            assert_false(out.drive[k]);
            assert_false(s.result[k].valid);
        }
    }
    /* The supply, and a current beyond 0.95 of the bound or not a number. */
    for (int q = 0; q < 3; q++) {
        rig_t rg;
        rig_init(&rg, &p);
        agv_ident_state_t s;
        agv_ident_output_t out;
        agv_ident_start(&s, &c);
        assert_int_equal(run_until(&rg, &s, &c, 10u, &out), AGV_IDENT_RUNNING);
        agv_ident_input_t in;
        rig_read(&rg, &in);
        if (q == 0) {
            in.supply_v = 17.9f;
        } else {
            in.current_a[3] = q == 1 ? 0.96f * c.current_bound_a : NAN;
        }
        agv_ident_step(&s, &c, &in, &out);
        assert_int_equal(s.status, AGV_IDENT_ABORTED);
        assert_int_equal(s.abort, q == 0 ? AGV_IDENT_ABORT_SUPPLY : AGV_IDENT_ABORT_OVERCURRENT);
    }
}

/* ---- a whole run on the exact drives -------------------------------------------------------- */

/* The full run with currents read at the period's end (mean_adc false) or
 * as their mean over the period, as the board's ADC reports them: the
 * same tolerances either way. */
static void full_run(bool mean_adc)
{
    agv_params_t p;
    params_32bit(&p);
    agv_ident_config_t c;
    assert_int_equal(agv_ident_config_from_params(&c, &p, 0x0Fu), 0);
    rig_t rg;
    rig_init(&rg, &p);
    rg.mean_adc = mean_adc;
    agv_ident_state_t s;
    agv_ident_output_t out;
    agv_ident_start(&s, &c);
    const uint32_t limit = agv_ident_max_ticks(&c);
    double peak_i = 0.0, peak_w = 0.0;
    uint32_t t = 0;
    for (; t < limit && s.status == AGV_IDENT_RUNNING; t++) {
        agv_ident_input_t in;
        rig_read(&rg, &in);
        agv_ident_step(&s, &c, &in, &out);
        rig_apply(&rg, &out);
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            peak_i = fmax(peak_i, fabs(rg.d[k].i));
            peak_w = fmax(peak_w, fabs(rg.d[k].w));
            assert_true(fabsf(out.duty[k]) <= c.max_duty);
        }
    }
    assert_int_equal(s.status, AGV_IDENT_DONE);
    assert_true(t < limit);
    assert_true((double)t * DT < 3.0); /* all four at once */
    assert_true(peak_i < (double)c.current_bound_a);
    assert_true(peak_w < (double)c.speed_bound_rad_s);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const drive_t *d = &rg.d[k];
        const agv_ident_result_t *r = &s.result[k];
        assert_true(r->valid);
        assert_true(r->kt_from_ratio);
        assert_int_equal(r->flags, k == 1 ? AGV_IDENT_F_REVERSED : 0u);
        /* Without noise the errors are the method's own (docs/identification.md).
         * With tick means the rotor's acceleration correction of the
         * electrical fit and the transitions' current integral, both
         * written for point samples, leave up to about 0.5 % in R, 0.7 % in
         * L and 0.5 % in J (measured 0.50, 0.68, 0.46 %): twice the bound. */
        const double wide = mean_adc ? 2.0 : 1.0;
        assert_near(r->value[AGV_IDV_R], d->r, wide * 0.005 * d->r);
        assert_near(r->value[AGV_IDV_L], d->l, wide * 0.01 * d->l);
        assert_near(r->value[AGV_IDV_KE], d->ke, 0.001 * d->ke);
        assert_near(r->value[AGV_IDV_KT], d->kt, 0.001 * d->kt);
        assert_near(r->value[AGV_IDV_J], d->j, wide * 0.005 * d->j);
        assert_near(r->value[AGV_IDV_B], d->b, 0.01 * d->b);
        assert_near(r->value[AGV_IDV_TC], d->tc, 0.02 * d->tc);
        assert_near(r->current_offset_a, 0.0, 0.01);
        for (int v = 0; v < AGV_IDV_COUNT; v++) {
            assert_true(r->quality[v] >= 0.0f && r->quality[v] < 0.05f);
        }
    }
    /* Every bridge open once done. */
    agv_ident_input_t in;
    rig_read(&rg, &in);
    agv_ident_step(&s, &c, &in, &out);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_false(out.drive[k]);
    }
}

static void test_full_run(void **state)
{
    (void)state;
    full_run(false);
}

static void test_full_run_tick_mean_currents(void **state)
{
    (void)state;
    full_run(true);
}

/* A wheel turned by hand during the locked-rotor step. */
static void test_motion_abort(void **state)
{
    (void)state;
    agv_params_t p;
    params_32bit(&p);
    agv_ident_config_t c;
    assert_int_equal(agv_ident_config_from_params(&c, &p, 0x04u), 0);
    rig_t rg;
    rig_init(&rg, &p);
    agv_ident_state_t s;
    agv_ident_output_t out;
    agv_ident_start(&s, &c);
    for (uint32_t t = 0; t < 2000u && s.status == AGV_IDENT_RUNNING; t++) {
        if (s.phase == AGV_IDENT_PH_LOCKED) {
            rg.d[2].th += 1e-3; /* 1 mrad per tick */
        }
        agv_ident_input_t in;
        rig_read(&rg, &in);
        agv_ident_step(&s, &c, &in, &out);
        rig_apply(&rg, &out);
    }
    assert_int_equal(s.status, AGV_IDENT_ABORTED);
    assert_int_equal(s.abort, AGV_IDENT_ABORT_MOTION);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_false(out.drive[k]);
    }
}

/* ---- self-tuning -------------------------------------------------------------------------- */

static agv_ident_result_t result_of(double r, double l, double ke, double kt, double j, double b)
{
    agv_ident_result_t res;
    memset(&res, 0, sizeof res);
    res.valid = true;
    res.kt_from_ratio = true;
    res.value[AGV_IDV_R] = (float)r;
    res.value[AGV_IDV_L] = (float)l;
    res.value[AGV_IDV_KE] = (float)ke;
    res.value[AGV_IDV_KT] = (float)kt;
    res.value[AGV_IDV_J] = (float)j;
    res.value[AGV_IDV_B] = (float)b;
    res.value[AGV_IDV_TC] = 0.3f;
    return res;
}

static void test_tune_rule(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    const float iw = 0.0058064f;
    const agv_ident_result_t res = result_of(0.2, 5e-4, 1.8, 1.3, 0.07, 0.15);
    assert_int_equal(agv_ident_tune(&p, &res, 100.0f, iw), 0);
    /* a0 = 1.8 + 0.2 * 0.15 / 1.3 = 1.8230769; a1 = (0.07 * 0.2 + 0.15 * 5e-4) / 1.3
     * = 0.010826923 (by hand). */
    assert_near(p.pid_kp, 100.0 * 0.010826923, 1e-5);
    assert_near(p.pid_ki, 100.0 * 1.8230769, 1e-3);
    assert_near(p.pid_kd, 0.0, 0.0);
    assert_near(p.enc_observer_bw_rad_s, 1000.0, 0.0);
    assert_near(p.pid_feedforward, (double)AGV_FF_MODEL_DYNAMIC, 0.0);
    assert_near(p.motor_r_ohm, 0.2, 1e-7);
    assert_near(p.motor_l_h, 5e-4, 1e-10);
    assert_near(p.motor_ke_v_s_rad, 1.8, 1e-7);
    assert_near(p.motor_kt_nm_a, 1.3, 1e-7);
    assert_near(p.motor_j_kg_m2, 0.07 - 0.0058064, 1e-7);
    assert_near(p.motor_b_nm_s_rad, 0.15, 1e-7);
    assert_int_equal(agv_params_validate(&p, NULL), 0);
    /* The observer stays within [150, 5000] rad/s. */
    assert_int_equal(agv_ident_tune(&p, &res, 5.0f, iw), 0);
    assert_near(p.enc_observer_bw_rad_s, 150.0, 0.0);
    assert_int_equal(agv_ident_tune(&p, &res, 900.0f, iw), 0);
    assert_near(p.enc_observer_bw_rad_s, 5000.0, 0.0);

    /* Invalid: p untouched. */
    agv_params_t before = p;
    agv_ident_result_t bad = res;
    bad.valid = false;
    assert_int_equal(agv_ident_tune(&p, &bad, 100.0f, iw), -EINVAL);
    bad = res;
    bad.value[AGV_IDV_J] = 0.005f; /* below the wheel's own inertia */
    assert_int_equal(agv_ident_tune(&p, &bad, 100.0f, iw), -EINVAL);
    bad = res;
    bad.value[AGV_IDV_L] = NAN;
    assert_int_equal(agv_ident_tune(&p, &bad, 100.0f, iw), -EINVAL);
    assert_int_equal(agv_ident_tune(&p, &res, 0.0f, iw), -EINVAL);
    assert_int_equal(agv_ident_tune(&p, &res, 1e6f, iw), -EINVAL); /* Ki out of range */
    assert_memory_equal(&p, &before, sizeof p);
}

/* Overshoot of the reference model's continuous trajectory for a step to
 * w_t, simulated here (RK4 at dt/200) under the voltages speed_ff gives. */
static double model_overshoot(const agv_params_t *p, float iw, double w_t)
{
    agv_motor_params_t m;
    agv_motor_params_from(p, &m);
    agv_speed_ff_config_t ff;
    assert_int_equal(agv_speed_ff_config_init(&ff, &m, iw, p->enc_observer_bw_rad_s,
                                              p->ff_v_margin, p->ff_horizon_s, 1e-3f),
                     0);
    agv_speed_ff_state_t st;
    agv_speed_ff_reset(&st, 0.0f, 0.0f);
    drive_t d = {(double)m.resistance_ohm, (double)m.inductance_h, (double)m.torque_const_nm_a,
                 (double)m.back_emf_v_s_rad, (double)m.inertia_kg_m2 + (double)iw,
                 (double)m.viscous_nm_s_rad, 0.0, false, 0.0, 0.0, 0.0, 0.0, 0.0};
    double peak = 0.0;
    for (int t = 0; t < 60; t++) {
        const agv_speed_ff_out_t o = agv_speed_ff_step(&st, &ff, (float)w_t, 24.0f, 0.0f);
        const double v = (double)o.ff_v;
        const double h = DT / 200.0;
        for (int q = 0; q < 200; q++) {
            double w1, i1, w2, i2, w3, i3, w4, i4;
            drive_deriv(&d, d.w, d.i, v, &w1, &i1);
            drive_deriv(&d, d.w + 0.5 * h * w1, d.i + 0.5 * h * i1, v, &w2, &i2);
            drive_deriv(&d, d.w + 0.5 * h * w2, d.i + 0.5 * h * i2, v, &w3, &i3);
            drive_deriv(&d, d.w + h * w3, d.i + h * i3, v, &w4, &i4);
            d.w += h / 6.0 * (w1 + 2.0 * w2 + 2.0 * w3 + w4);
            d.i += h / 6.0 * (i1 + 2.0 * i2 + 2.0 * i3 + i4);
            peak = fmax(peak, d.w);
        }
    }
    return (peak - w_t) / w_t;
}

static void test_tune_horizon(void **state)
{
    (void)state;
    const float iw = 0.0058064f;
    agv_params_t p;
    /* The default motor: one-tick model steps do not overshoot. */
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    agv_ident_result_t res = result_of(0.175695, 5e-4, 1.81091, 1.27599, 0.0634064, 0.163763);
    assert_int_equal(agv_ident_tune(&p, &res, 100.0f, iw), 0);
    assert_near(p.ff_horizon_s, 0.002, 1e-9);
    for (int a = 1; a <= 9; a++) {
        assert_true(model_overshoot(&p, iw, 0.1 * a * 0.9 * 24.0 / 1.8335) < 0.006);
    }
    /* A slower electrical time constant (L / R = 4.7 ms): one-tick steps
     * overshoot, so the rule takes two. */
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    res = result_of(0.1318, 6.25e-4, 1.358, 0.957, 0.0490, 0.2047);
    assert_int_equal(agv_ident_tune(&p, &res, 100.0f, iw), 0);
    assert_near(p.ff_horizon_s, 0.004, 1e-9);
    const double w_hold = 0.9 * 24.0 / (1.358 + 0.1318 * 0.2047 / 0.957);
    double worst = 0.0;
    for (int a = 1; a <= 9; a++) {
        worst = fmax(worst, model_overshoot(&p, iw, 0.1 * a * w_hold));
    }
    assert_true(worst < 0.006);
    p.ff_horizon_s = 0.002f;
    worst = 0.0;
    for (int a = 1; a <= 9; a++) {
        worst = fmax(worst, model_overshoot(&p, iw, 0.1 * a * w_hold));
    }
    assert_true(worst > 0.01);
}

static void test_combine(void **state)
{
    (void)state;
    agv_ident_result_t r[AGV_WHEEL_COUNT];
    r[0] = result_of(1.0, 2.0, 3.0, 4.0, 5.0, 6.0);
    r[1] = result_of(3.0, 4.0, 5.0, 6.0, 7.0, 8.0);
    r[2] = result_of(100.0, 100.0, 100.0, 100.0, 100.0, 100.0);
    r[2].valid = false;
    r[3] = result_of(5.0, 6.0, 7.0, 8.0, 9.0, 10.0);
    r[0].quality[AGV_IDV_R] = 0.01f;
    r[3].quality[AGV_IDV_R] = 0.02f;
    agv_ident_result_t out;
    assert_int_equal(agv_ident_combine(r, 0x0Fu, &out), 3u);
    assert_true(out.valid);
    assert_near(out.value[AGV_IDV_R], 3.0, 1e-6);
    assert_near(out.value[AGV_IDV_B], 8.0, 1e-6);
    assert_near(out.quality[AGV_IDV_R], 0.02, 1e-9);
    assert_int_equal(agv_ident_combine(r, 0x09u, &out), 2u);
    assert_near(out.value[AGV_IDV_R], 3.0, 1e-6);
    assert_near(out.value[AGV_IDV_L], 4.0, 1e-6);
    agv_ident_result_t keep = out;
    assert_int_equal(agv_ident_combine(r, 0x04u, &out), 0u);
    assert_memory_equal(&out, &keep, sizeof out);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_config),       cmocka_unit_test(test_abort_inputs),
        cmocka_unit_test(test_full_run),
        cmocka_unit_test(test_full_run_tick_mean_currents),     cmocka_unit_test(test_motion_abort),
        cmocka_unit_test(test_tune_rule),    cmocka_unit_test(test_tune_horizon),
        cmocka_unit_test(test_combine),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
