/*
 * Unit tests for one control tick (src/control.c), closed around an
 * independent plant written here.
 *
 * Plant: four independent brushed DC motors at the wheel shaft (no coupling
 * through the chassis: the base is on blocks), in double precision,
 *   J w' = Kt i - b w,   L i' = V - R i - Ke w,   theta' = w,
 * integrated by classic RK4 at 10 us (100 sub-steps per 1 ms tick; the
 * fastest mode, the electrical one, has L/R = 2.8 ms for the default motor,
 * so RK4 at 10 us is accurate to far below anything checked). The motor
 * constants are the same numbers the controller's parameters hold, so the
 * measured currents are Kt-consistent. With the bridges off (outputs
 * disabled) the motor coasts: i = 0. The controller sees what the hardware
 * gives it: a 16-bit counter floor(theta / rad_per_count) (wrapping), the
 * motor current and the supply; it acts through duty * supply. A wheel
 * "wired reversed" has motor and encoder both reversed with respect to the
 * kinematic wheel speed W = -w.
 *
 * Truth: hand-computed inverse kinematics for the paper layout
 * (r = 0.0762 m, a = 0.30 m, b = 0.25 m, c = -(a + b) = -0.55 m; rows
 * [1 1 c], [1 -1 c], [-1 -1 c], [-1 1 c]), the plant's own speeds, the
 * documented ramp/saturation rules, and physical invariants.
 */
#include "support/test_support.h"

#include <errno.h>
#include <float.h>
#include <string.h>

#include "agv/control.h"
#include "agv/odometry.h"
#include "agv/params.h"

#define R_W 0.0762
#define C_ROT (-0.55)
#define SUBSTEPS 100
#define TICK_S 1e-3
#define PLANT_SUPPLY_V 24.0

/* ---- independent plant ------------------------------------------------------ */

typedef struct {
    double r_ohm, l_h, kt, ke, j, b;
} motor_consts_t;

typedef struct {
    motor_consts_t m;
    double w[AGV_WHEEL_COUNT];     /* motor-shaft speed, motor's own sign [rad/s] */
    double i[AGV_WHEEL_COUNT];     /* armature current, motor's own sign [A] */
    double theta[AGV_WHEEL_COUNT]; /* shaft angle since start [rad] */
    int sign[AGV_WHEEL_COUNT];     /* kinematic W = sign * w (-1: wired reversed) */
    double peak_abs_i;             /* largest |i| seen (sub-step resolution) */
} plant_t;

typedef struct {
    double th, w, i;
} mstate_t;

static mstate_t deriv(const motor_consts_t *m, mstate_t x, double v, bool driven)
{
    mstate_t d;
    d.th = x.w;
    d.w = ((driven ? m->kt * x.i : 0.0) - m->b * x.w) / m->j;
    d.i = driven ? (v - m->r_ohm * x.i - m->ke * x.w) / m->l_h : 0.0;
    return d;
}

static mstate_t axpy(mstate_t x, mstate_t d, double h)
{
    mstate_t y = {x.th + h * d.th, x.w + h * d.w, x.i + h * d.i};
    return y;
}

/* One control tick of the plant with terminal voltages held (ZOH). */
static void plant_advance(plant_t *p, const double v_term[AGV_WHEEL_COUNT], bool driven)
{
    const double h = TICK_S / SUBSTEPS;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        mstate_t x = {p->theta[k], p->w[k], driven ? p->i[k] : 0.0};
        for (int s = 0; s < SUBSTEPS; s++) {
            const mstate_t k1 = deriv(&p->m, x, v_term[k], driven);
            const mstate_t k2 = deriv(&p->m, axpy(x, k1, h / 2), v_term[k], driven);
            const mstate_t k3 = deriv(&p->m, axpy(x, k2, h / 2), v_term[k], driven);
            const mstate_t k4 = deriv(&p->m, axpy(x, k3, h), v_term[k], driven);
            x.th += h / 6 * (k1.th + 2 * k2.th + 2 * k3.th + k4.th);
            x.w += h / 6 * (k1.w + 2 * k2.w + 2 * k3.w + k4.w);
            x.i += h / 6 * (k1.i + 2 * k2.i + 2 * k3.i + k4.i);
            if (fabs(x.i) > p->peak_abs_i) {
                p->peak_abs_i = fabs(x.i);
            }
        }
        p->theta[k] = x.th;
        p->w[k] = x.w;
        p->i[k] = x.i;
    }
}

static double plant_wheel(const plant_t *p, int k) { return p->sign[k] * p->w[k]; }

/* ---- rig: parameters, controller, plant ------------------------------------------ */

typedef struct {
    agv_params_t p;
    agv_control_config_t cfg;
    agv_control_state_t s;
    agv_control_input_t in;
    agv_control_output_t out;
    plant_t plant;
    double rad_per_count;
    bool freeze_encoders; /* counts stay where they are (locked or dead encoder) */
    uint32_t ticks;
} rig_t;

static rig_t g_rig;

/* The static feed-forward PI (mode 2, Ki 40, observer 150 rad/s), the
 * configuration whose first-tick and clamp arithmetic several tests below
 * work out by hand. The default preset uses the dynamic feed-forward
 * (mode 3), whose own equations are tested in test_speed_ff.c. */
static void pin_static_feedforward(agv_params_t *p)
{
    p->pid_feedforward = (float)AGV_FF_MODEL_STATIC;
    p->pid_ki = 40.0f;
    p->enc_observer_bw_rad_s = 150.0f;
}

static void rig_load(rig_t *r, agv_preset_t preset)
{
    memset(r, 0, sizeof *r);
    agv_params_load_preset(&r->p, preset);
    test_pin_plain_ramp(&r->p); /* the generator's own rules: below */
}

/* Applies r->p: config, reset, plant with the same motor numbers. */
static void rig_start(rig_t *r)
{
    assert_int_equal(agv_control_config_from_params(&r->cfg, &r->p), 0);
    agv_control_reset(&r->s);
    memset(&r->plant, 0, sizeof r->plant);
    r->plant.m = (motor_consts_t){(double)r->p.motor_r_ohm, (double)r->p.motor_l_h,
                                  (double)r->p.motor_kt_nm_a, (double)r->p.motor_ke_v_s_rad,
                                  (double)r->p.motor_j_kg_m2, (double)r->p.motor_b_nm_s_rad};
    const uint32_t mask = (uint32_t)r->p.wheel_polarity_mask;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        r->plant.sign[k] = ((mask >> k) & 1u) ? -1 : 1;
    }
    r->rad_per_count =
        2.0 * M_PI / ((double)r->p.enc_counts_per_rev * (double)r->p.gear_ratio);
    memset(&r->in, 0, sizeof r->in);
    r->in.supply_v = (float)PLANT_SUPPLY_V;
    r->in.kind = AGV_CMD_STOP;
    r->ticks = 0;
    r->freeze_encoders = false;
}

static void rig_set_wheel_speeds(rig_t *r, const double w_kin[AGV_WHEEL_COUNT])
{
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        r->plant.w[k] = r->plant.sign[k] * w_kin[k];
    }
}

/* Samples sensors, runs agv_control_step, applies duty * supply for 1 ms. */
static void rig_tick(rig_t *r)
{
    if (!r->freeze_encoders) {
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            const int64_t c = (int64_t)floor(r->plant.theta[k] / r->rad_per_count);
            r->in.encoder_counts[k] = (uint32_t)((uint64_t)c & 0xFFFFu);
        }
    }
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        r->in.current_a[k] = (float)r->plant.i[k];
    }
    r->in.cmd_new = true; /* the command is a fresh sample every tick */
    agv_control_step(&r->s, &r->cfg, &r->in, &r->out);
    double v_term[AGV_WHEEL_COUNT];
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        v_term[k] = (double)r->out.duty[k] * PLANT_SUPPLY_V;
    }
    plant_advance(&r->plant, v_term, r->in.outputs_enabled);
    r->ticks++;
}

static void set_twist(rig_t *r, agv_cmd_kind_t kind, float vx, float vy, float wz)
{
    r->in.kind = kind;
    r->in.twist = (agv_twist_t){vx, vy, wz};
}

/* Hand-written IK of the paper layout, in double. */
static void ik(double vx, double vy, double wz, double w[AGV_WHEEL_COUNT])
{
    w[0] = (vx + vy + C_ROT * wz) / R_W;
    w[1] = (vx - vy + C_ROT * wz) / R_W;
    w[2] = (-vx - vy + C_ROT * wz) / R_W;
    w[3] = (-vx + vy + C_ROT * wz) / R_W;
}

static void assert_output_finite(const agv_control_output_t *o)
{
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_true(isfinite(o->voltage_v[k]));
        assert_true(isfinite(o->duty[k]));
        assert_true(isfinite(o->wheel_ref_rad_s[k]));
        assert_true(isfinite(o->wheel_rad_s[k]));
        assert_true(isfinite(o->torques.tau_c_nm[k]));
        assert_true(isfinite(o->torques.tau_f_nm[k]));
        assert_true(isfinite(o->torques.tau_d_nm[k]));
        assert_true(isfinite(o->torques.traction_margin[k]));
    }
    assert_true(isfinite(o->twist_ref.vx_m_s) && isfinite(o->twist_ref.vy_m_s) &&
                isfinite(o->twist_ref.wz_rad_s));
    assert_true(isfinite(o->twist_meas.vx_m_s) && isfinite(o->twist_meas.vy_m_s) &&
                isfinite(o->twist_meas.wz_rad_s));
    assert_true(isfinite(o->pose.x_m) && isfinite(o->pose.y_m) && isfinite(o->pose.theta_rad));
    assert_true(isfinite(o->force.fx_n) && isfinite(o->force.fy_n) && isfinite(o->force.mz_nm));
    assert_true(isfinite(o->slip_residual_rad_s));
}

/* ---- configuration ------------------------------------------------------------------ */

static void test_config_from_params(void **state)
{
    (void)state;
    agv_params_t p;
    agv_control_config_t cfg;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    assert_int_equal(agv_control_config_from_params(&cfg, &p), 0);
    assert_near(cfg.dt_s, 1e-3, 1e-9);
    assert_near(cfg.kin.rotation_coeff_m, C_ROT, 1e-6);
    assert_near(cfg.wheel_limit_rad_s, 12.5, 0.0);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_true(cfg.motor_polarity[k] == 1.0f);
        assert_int_equal(cfg.encoder[k].direction, 1);
    }
    /* Invalid parameters: -EINVAL and cfg untouched. */
    agv_control_config_t before;
    memset(&before, 0x5A, sizeof before);
    cfg = before;
    p.wheel_radius_m = NAN;
    assert_int_equal(agv_control_config_from_params(&cfg, &p), -EINVAL);
    assert_memory_equal(&cfg, &before, sizeof cfg);
}

/* ---- tracking ---------------------------------------------------------------------- */

/*
 * vx = 0.3 m/s, default preset: W = +-0.3/0.0762 = 3.937 rad/s with the
 * sign pattern [+, +, -, -]. The ramp (1 m/s^2) takes 0.3 s; by 1.5 s the
 * PI loop with model feed-forward has settled. Tolerances: plant wheel speed
 * within 0.5 % (0.02 rad/s; the speed estimate is quantised at 0.064 rad/s
 * per count per tick and filtered at 150 rad/s, and the integral removes
 * the mean error), measured twist within 0.002 m/s, odometry distance over
 * a steady second within 0.5 % of v t.
 */
static void test_twist_tracking_default(void **state)
{
    (void)state;
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    rig_start(r);
    r->in.outputs_enabled = true;
    set_twist(r, AGV_CMD_TWIST_BODY, 0.3f, 0.0f, 0.0f);
    double want[AGV_WHEEL_COUNT];
    ik(0.3, 0.0, 0.0, want);
    assert_near(want[0], 3.937007874, 1e-8);
    assert_near(want[2], -3.937007874, 1e-8);

    for (int t = 0; t < 1500; t++) {
        rig_tick(r);
    }
    const double x0 = (double)r->out.pose.x_m;
    double worst = 0.0;
    double mean[AGV_WHEEL_COUNT] = {0};
    for (int t = 0; t < 1000; t++) {
        rig_tick(r);
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            worst = fmax(worst, fabs(plant_wheel(&r->plant, k) - want[k]));
            mean[k] += plant_wheel(&r->plant, k) / 1000.0;
        }
        assert_near(r->out.twist_meas.vx_m_s, 0.3, 0.002);
        assert_near(r->out.twist_meas.vy_m_s, 0.0, 0.002);
        assert_near(r->out.twist_meas.wz_rad_s, 0.0, 0.004); /* 0.002 m/s over 0.55 m */
        assert_output_finite(&r->out);
    }
    print_message("default vx=0.3: worst |W - IK| over 1 s steady = %.4g rad/s\n", worst);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_near(mean[k], want[k], 0.002 * fabs(want[k]));
        assert_near(r->out.wheel_ref_rad_s[k], want[k], 1e-5);
    }
    assert_true(worst < 0.005 * fabs(want[0]));
    assert_near(r->out.twist_ref.vx_m_s, 0.3, 1e-6);
    assert_int_equal(r->out.limited_by, 0);
    const double dx = (double)r->out.pose.x_m - x0;
    assert_near(dx, 0.3 * 1.0, 0.005 * 0.3);
    assert_near(r->out.pose.y_m, 0.0, 1e-3);
    assert_near(r->out.pose.theta_rad, 0.0, 2e-3);
    /* Total distance since start: 0.3 m/s for 2.5 s minus the ramp's
     * 0.3 * 0.3 / 2 lost (0.045 m), and the loop's lag behind the ramp. */
    assert_near(r->out.pose.x_m, 0.3 * 2.5 - 0.045, 0.01);
    /* Steady current: viscous loss only, b W / Kt = 0.505 A per wheel. */
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_near(fabs(r->plant.i[k]), 0.163763 * 3.937 / 1.275988, 0.02);
    }
}

/*
 * Paper preset: the Table 1 motor (2.4 rad/s at most) with the textbook
 * PID (100/200/10, derivative on error, no feed-forward) and no ramp.
 * vx = 0.1 m/s gives W = 1.3123 rad/s, inside the 2.3 rad/s limit. The
 * reference step settles in about 1 s (docs/model.md, PID on the Table 1
 * plant: 1.034 s for 1 rad/s);
 * after 3 s the mean plant speed is within 1 % and the twist within 1 %.
 */
static void test_twist_tracking_paper(void **state)
{
    (void)state;
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_PAPER);
    rig_start(r);
    r->in.outputs_enabled = true;
    set_twist(r, AGV_CMD_TWIST_BODY, 0.1f, 0.0f, 0.0f);
    double want[AGV_WHEEL_COUNT];
    ik(0.1, 0.0, 0.0, want);
    assert_near(want[0], 1.312335958, 1e-8);
    rig_tick(r);
    /* No ramp in the paper preset: the reference steps at once. */
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_near(r->out.wheel_ref_rad_s[k], want[k], 1e-5);
    }
    for (int t = 1; t < 3000; t++) {
        rig_tick(r);
    }
    double mean[AGV_WHEEL_COUNT] = {0};
    double vx_mean = 0.0;
    for (int t = 0; t < 500; t++) {
        rig_tick(r);
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            mean[k] += plant_wheel(&r->plant, k) / 500.0;
        }
        vx_mean += (double)r->out.twist_meas.vx_m_s / 500.0;
        assert_output_finite(&r->out);
    }
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_near(mean[k], want[k], 0.01 * fabs(want[k]));
    }
    assert_near(vx_mean, 0.1, 0.001);
}

/* ---- disabled, bumpless enable --------------------------------------------------------- */

static void check_disabled_tick(const rig_t *r)
{
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_true(r->out.voltage_v[k] == 0.0f);
        assert_true(r->out.duty[k] == 0.0f);
        assert_true(r->out.wheel_ref_rad_s[k] == r->out.wheel_rad_s[k]);
    }
    assert_true(r->out.twist_ref.vx_m_s == r->out.twist_meas.vx_m_s);
    assert_true(r->out.twist_ref.vy_m_s == r->out.twist_meas.vy_m_s);
    assert_true(r->out.twist_ref.wz_rad_s == r->out.twist_meas.wz_rad_s);
    assert_int_equal(r->out.limited_by, 0);
}

/*
 * The base coasts at 5 rad/s per wheel (vx = 0.381 m/s) with the bridges
 * off while a twist is commanded: outputs exactly 0, references follow the
 * measurement. On enable the first voltage must be close to the back-emf
 * Ke W (9.05 V), which is what a coasting motor's terminals show: a start
 * from 0 V would brake with (0 - Ke W) / R = -51 A.
 */
static void run_bumpless(float feedforward)
{
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    pin_static_feedforward(&r->p);
    r->p.pid_feedforward = feedforward;
    rig_start(r);
    const double w0[AGV_WHEEL_COUNT] = {5.0, 5.0, -5.0, -5.0};
    rig_set_wheel_speeds(r, w0);
    r->in.outputs_enabled = false;
    set_twist(r, AGV_CMD_TWIST_BODY, 0.3f, 0.0f, 0.0f);
    for (int t = 0; t < 100; t++) {
        rig_tick(r);
        check_disabled_tick(r);
        if (t > 60) {
            /* The observer follows the coasting wheels (decay J/b = 0.35 s).
             * A type-2 tracking loop (kp = 2 bw, ki = bw^2) lags a constant
             * deceleration a by -2 a / bw; here a = -(b/J) W, so the estimate
             * reads W (1 + 2 b / (J bw)) = 1.038 W. 0.02 rad/s: quantisation. */
            const double lag = 1.0 + 2.0 * (double)r->p.motor_b_nm_s_rad /
                                         ((double)r->p.motor_j_kg_m2 *
                                          (double)r->p.enc_observer_bw_rad_s);
            for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
                assert_near(r->out.wheel_rad_s[k], plant_wheel(&r->plant, k) * lag, 0.02);
            }
        }
    }
    const double ke = (double)r->p.motor_ke_v_s_rad;
    r->in.outputs_enabled = true;
    rig_tick(r);
    double prev[AGV_WHEEL_COUNT];
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const double bemf = ke * (double)r->out.wheel_rad_s[k];
        print_message("ff=%g wheel %d: first V = %.4f V, back-emf %.4f V\n",
                      (double)feedforward, k + 1, (double)r->out.voltage_v[k], bemf);
        /* Against the back-emf of the measured speed: 0.3 V (3 % of 9 V)
         * covers the viscous share of a model feed-forward (R b / Kt W =
         * 0.11 V) plus one ramp step (0.013 rad/s times Kp + Ke = 0.04 V).
         * The true back-emf differs by Ke times the estimate's lag
         * (0.16 rad/s, see above): 0.6 V, i.e. a 3.4 A kick at most. */
        assert_near(r->out.voltage_v[k], bemf, 0.3);
        assert_near(r->out.voltage_v[k], ke * plant_wheel(&r->plant, k), 0.6);
        prev[k] = (double)r->out.voltage_v[k];
    }
    /* No jump afterwards either: the reference ramps down at 1 m/s^2
     * (0.024 V of back-emf per tick); 0.3 V per tick bounds the step. */
    double worst_step = 0.0;
    for (int t = 0; t < 300; t++) {
        rig_tick(r);
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            worst_step = fmax(worst_step, fabs((double)r->out.voltage_v[k] - prev[k]));
            prev[k] = (double)r->out.voltage_v[k];
        }
    }
    print_message("ff=%g: largest voltage step after enable %.4f V, peak |i| %.2f A\n",
                  (double)feedforward, worst_step, r->plant.peak_abs_i);
    assert_true(worst_step < 0.3);
    /* Physical consequence: no braking current spike (steady current is
     * 0.5 A, decelerating the wheel at 1 m/s^2 needs 0.6 A more). */
    assert_true(r->plant.peak_abs_i < 5.0);
}

static void test_disabled_and_bumpless_enable(void **state)
{
    (void)state;
    run_bumpless((float)AGV_FF_MODEL_STATIC);
}

static void test_bumpless_enable_eq22(void **state)
{
    (void)state;
    run_bumpless((float)AGV_FF_EQ22);
}

static void test_bumpless_enable_no_feedforward(void **state)
{
    (void)state;
    run_bumpless((float)AGV_FF_NONE);
}

/* Disable while driving: outputs drop to exactly 0 in that very tick. */
static void test_disable_while_driving(void **state)
{
    (void)state;
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    rig_start(r);
    r->in.outputs_enabled = true;
    set_twist(r, AGV_CMD_TWIST_BODY, 0.3f, 0.1f, 0.2f);
    for (int t = 0; t < 600; t++) {
        rig_tick(r);
    }
    assert_true(fabsf(r->out.voltage_v[0]) > 1.0f);
    r->in.outputs_enabled = false;
    for (int t = 0; t < 50; t++) {
        rig_tick(r);
        check_disabled_tick(r);
    }
}

/* ---- saturation ----------------------------------------------------------------------- */

/*
 * Command (3, 2, 1): IK = [4.45, 0.45, -5.55, -1.55] / r, largest 72.83
 * rad/s. Saturation scales the whole twist by 12.5 / 72.83 = 0.17163 so
 * the direction is kept; the ramp then reaches it (vx at 1 m/s^2 binds:
 * 0.515 s). Checked after 1 s: twist_ref = factor * command (1e-5
 * relative, float), max |w_ref| = limit (1e-5 relative).
 */
static void test_saturation_keeps_direction(void **state)
{
    (void)state;
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    rig_start(r);
    r->in.outputs_enabled = true;
    set_twist(r, AGV_CMD_TWIST_BODY, 3.0f, 2.0f, 1.0f);
    double w_cmd[AGV_WHEEL_COUNT];
    ik(3.0, 2.0, 1.0, w_cmd);
    assert_near(w_cmd[2], -5.55 / R_W, 1e-9);
    const double factor = 12.5 / (5.55 / R_W);
    for (int t = 0; t < 1000; t++) {
        rig_tick(r);
        assert_true((r->out.limited_by & AGV_LIMIT_WHEEL_SPEED) != 0u);
        /* Direction during the ramp as well: (vx, vy, wz) stays along (3, 2, 1). */
        const double vx = (double)r->out.twist_ref.vx_m_s;
        assert_near(r->out.twist_ref.vy_m_s, vx * 2.0 / 3.0, 1e-5 + 1e-5 * vx);
        assert_near(r->out.twist_ref.wz_rad_s, vx / 3.0, 1e-5 + 1e-5 * vx);
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            assert_true(fabsf(r->out.wheel_ref_rad_s[k]) <= 12.5f * (1.0f + 1e-6f));
        }
    }
    assert_near(r->out.twist_ref.vx_m_s, 3.0 * factor, 1e-5 * 3.0 * factor);
    assert_near(r->out.twist_ref.vy_m_s, 2.0 * factor, 1e-5 * 2.0 * factor);
    assert_near(r->out.twist_ref.wz_rad_s, 1.0 * factor, 1e-5 * factor);
    double wmax = 0.0;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        wmax = fmax(wmax, fabs((double)r->out.wheel_ref_rad_s[k]));
        assert_near(r->out.wheel_ref_rad_s[k], w_cmd[k] * factor, 1e-4);
        /* Same sign as the unsaturated IK. */
        assert_true((r->out.wheel_ref_rad_s[k] > 0.0f) == (w_cmd[k] > 0.0));
    }
    assert_near(wmax, 12.5, 12.5 * 1e-5);
    /* Within the limit again: the flag clears. */
    set_twist(r, AGV_CMD_TWIST_BODY, 0.3f, 0.0f, 0.0f);
    rig_tick(r);
    assert_true((r->out.limited_by & AGV_LIMIT_WHEEL_SPEED) == 0u);
}

/* ---- ramp and stopping ----------------------------------------------------------------------- */

/* Step to (0.5, 0.25, 0.25) (largest wheel 11.65 rad/s, inside the
 * limit): vx binds (0.5 s at 1 m/s^2; vy and wz would take 0.25 and
 * 0.125 s), so the whole change is scaled by vx and every axis arrives at
 * 0.5 s. Per tick |dvx| <= 1 m/s^2 * 1 ms (+1e-6 of float rounding). */
static void test_ramp_accel_limit(void **state)
{
    (void)state;
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    rig_start(r);
    r->in.outputs_enabled = true;
    set_twist(r, AGV_CMD_TWIST_BODY, 0.5f, 0.25f, 0.25f);
    double prev = 0.0;
    int ramp_ticks = 0;
    for (int t = 0; t < 800; t++) {
        rig_tick(r);
        const double vx = (double)r->out.twist_ref.vx_m_s;
        const double dv = vx - prev;
        /* The ramp may complete its last step within 64 ulp of the speed
         * (kinematics.h): 4e-6 at 0.5 m/s. */
        assert_true(dv <= 1.0 * TICK_S + 64.0 * (double)FLT_EPSILON * 0.5);
        assert_true(dv >= -1e-9);
        assert_true(fabs((double)r->out.twist_ref.vy_m_s - vx * 0.5) <= 1e-6);
        assert_true(fabs((double)r->out.twist_ref.wz_rad_s - vx * 0.5) <= 1e-6);
        if ((r->out.limited_by & AGV_LIMIT_ACCEL) != 0u) {
            assert_true(vx < 0.5);
            assert_near(dv, 1.0 * TICK_S, 1e-6); /* full rate while limiting */
            ramp_ticks++;
        } else {
            assert_true(vx == 0.5);
        }
        prev = vx;
    }
    /* 500 steps of 1 mm/s; the last step completes the ramp (flag off). */
    print_message("ramp: ACCEL set on %d ticks\n", ramp_ticks);
    assert_in_range(ramp_ticks, 498, 500);
    assert_true(r->out.twist_ref.vx_m_s == 0.5f);
    assert_true(r->out.twist_ref.vy_m_s == 0.25f);
    assert_true(r->out.twist_ref.wz_rad_s == 0.25f);
}

/* stopping = true: from 0.45 m/s, down at stop_decel = 1.5 m/s^2 (0.3 s),
 * STOPPING set every tick; wz from 0.9 rad/s at 3 rad/s^2 (also 0.3 s).
 * (Largest wheel 12.40 rad/s: inside the limit.) */
static void test_stopping_decel(void **state)
{
    (void)state;
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    rig_start(r);
    r->in.outputs_enabled = true;
    set_twist(r, AGV_CMD_TWIST_BODY, 0.45f, 0.0f, 0.9f);
    for (int t = 0; t < 1500; t++) {
        rig_tick(r);
    }
    assert_true(r->out.twist_ref.vx_m_s == 0.45f);
    assert_int_equal(r->out.limited_by, 0);
    r->in.stopping = true;
    double prev = 0.45;
    int t_zero = -1;
    for (int t = 0; t < 800; t++) {
        rig_tick(r);
        assert_true((r->out.limited_by & AGV_LIMIT_STOPPING) != 0u);
        const double vx = (double)r->out.twist_ref.vx_m_s;
        const double dv = vx - prev;
        assert_true(dv <= 1e-9);
        assert_true(-dv <= 1.5 * TICK_S + 64.0 * (double)FLT_EPSILON * 0.45);
        /* wz keeps the ratio of the change: 2 * vx. */
        assert_near(r->out.twist_ref.wz_rad_s, 2.0 * vx, 1e-5);
        if (vx == 0.0 && t_zero < 0) {
            t_zero = t + 1;
        }
        prev = vx;
    }
    print_message("stopping: zero reached after %d ticks\n", t_zero);
    assert_in_range(t_zero, 299, 301);
    assert_true(r->out.twist_ref.wz_rad_s == 0.0f);
    /* And the plant does stop. */
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_near(plant_wheel(&r->plant, k), 0.0, 0.05);
    }
}

/* ---- world frame -------------------------------------------------------------------------------- */

/* World command (0.3, 0, 0) at heading 30 deg: body (0.3 cos 30,
 * -0.3 sin 30) = (0.25981, -0.15); at 90 deg: (0, -0.3). The encoders are
 * frozen so the heading stays exactly what was set. 1e-6: float sin/cos. */
static void run_world(double theta, double bx, double by)
{
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    rig_start(r);
    r->freeze_encoders = true;
    agv_odom_set(&r->s.odom, (agv_pose_t){1.0f, 2.0f, (float)theta});
    r->in.outputs_enabled = true;
    set_twist(r, AGV_CMD_TWIST_WORLD, 0.3f, 0.0f, 0.25f);
    for (int t = 0; t < 600; t++) {
        rig_tick(r);
    }
    assert_near(r->out.pose.theta_rad, theta, 1e-6);
    assert_near(r->out.twist_ref.vx_m_s, bx, 1e-6);
    assert_near(r->out.twist_ref.vy_m_s, by, 1e-6);
    assert_near(r->out.twist_ref.wz_rad_s, 0.25, 1e-6);
    double w[AGV_WHEEL_COUNT];
    ik(bx, by, 0.25, w);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_near(r->out.wheel_ref_rad_s[k], w[k], 2e-5);
    }
    /* The same command in the body frame is not rotated. */
    set_twist(r, AGV_CMD_TWIST_BODY, 0.3f, 0.0f, 0.25f);
    for (int t = 0; t < 600; t++) {
        rig_tick(r);
    }
    assert_near(r->out.twist_ref.vx_m_s, 0.3, 1e-6);
    assert_near(r->out.twist_ref.vy_m_s, 0.0, 1e-6);
}

static void test_world_frame_rotates(void **state)
{
    (void)state;
    run_world(M_PI / 6.0, 0.3 * cos(M_PI / 6.0), -0.3 * sin(M_PI / 6.0));
    run_world(M_PI / 2.0, 0.0, -0.3);
    run_world(-M_PI / 2.0, 0.0, 0.3);
}

/* World frame while turning on the plant: the body command rotates with
 * the odometry heading so the world velocity stays (0.2, 0); checked by
 * rotating the measured body twist back with the odometry heading. */
static void test_world_frame_while_turning(void **state)
{
    (void)state;
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    rig_start(r);
    r->in.outputs_enabled = true;
    set_twist(r, AGV_CMD_TWIST_WORLD, 0.2f, 0.0f, 0.5f);
    for (int t = 0; t < 1000; t++) {
        rig_tick(r);
    }
    for (int t = 0; t < 2000; t++) {
        rig_tick(r);
        const double th = (double)r->out.pose.theta_rad;
        const double bx = (double)r->out.twist_meas.vx_m_s;
        const double by = (double)r->out.twist_meas.vy_m_s;
        /* 0.01 m/s: the loop lags a reference that turns at 0.5 rad/s. */
        assert_near(cos(th) * bx - sin(th) * by, 0.2, 0.01);
        assert_near(sin(th) * bx + cos(th) * by, 0.0, 0.01);
    }
    /* Heading turned by about 0.5 rad/s * 3 s minus the ramp (2 rad/s^2). */
    assert_true(fabsf(r->out.pose.theta_rad) > 0.1f);
}

/* ---- direct wheel mode ------------------------------------------------------------------------------- */

static void test_wheel_mode_tracks(void **state)
{
    (void)state;
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    rig_start(r);
    r->in.outputs_enabled = true;
    r->in.kind = AGV_CMD_WHEELS;
    const float cmd[AGV_WHEEL_COUNT] = {2.0f, -1.0f, 3.0f, 0.5f};
    memcpy(r->in.wheel_rad_s, cmd, sizeof cmd);
    for (int t = 0; t < 1500; t++) {
        rig_tick(r);
        /* Ramp keeps the ratios (from rest: proportional to the command);
         * rim step 1 m/s^2 / r * 1 ms = 0.013123 rad/s on the largest. */
        const double s = (double)r->out.wheel_ref_rad_s[2] / 3.0;
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            assert_near(r->out.wheel_ref_rad_s[k], s * (double)cmd[k], 1e-5);
        }
        if (t < 200) {
            assert_near(r->out.wheel_ref_rad_s[2], (t + 1) * 1.0 / R_W * TICK_S, 1e-5);
            assert_true((r->out.limited_by & AGV_LIMIT_ACCEL) != 0u);
        }
    }
    assert_int_equal(r->out.limited_by, 0);
    double mean[AGV_WHEEL_COUNT] = {0};
    for (int t = 0; t < 500; t++) {
        rig_tick(r);
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            mean[k] += plant_wheel(&r->plant, k) / 500.0;
        }
    }
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_near(r->out.wheel_ref_rad_s[k], cmd[k], 0.0);
        /* 0.01 rad/s: quantisation 0.064 rad/s per count per tick,
         * averaged over 0.5 s by the observer and the integral. */
        assert_near(mean[k], cmd[k], 0.01);
    }
    /* twist_ref is the FK of the wheel reference (closed form, hand):
     * vx = r(W1 + W2 - W3 - W4)/4, vy = r(W1 - W2 - W3 + W4)/4,
     * wz = r(W1 + W2 + W3 + W4)/(4c). */
    assert_near(r->out.twist_ref.vx_m_s, R_W * (2.0 - 1.0 - 3.0 - 0.5) / 4.0, 1e-6);
    assert_near(r->out.twist_ref.vy_m_s, R_W * (2.0 + 1.0 - 3.0 + 0.5) / 4.0, 1e-6);
    assert_near(r->out.twist_ref.wz_rad_s, R_W * (2.0 - 1.0 + 3.0 + 0.5) / (4.0 * C_ROT), 1e-6);
    /* This wheel set is not rigid: slip residual (W1 - W2 + W3 - W4)/4. */
    assert_near(r->out.slip_residual_rad_s, (2.0 + 1.0 + 3.0 - 0.5) / 4.0, 0.01);
}

/* [20, -10, 5, 0] with the 12.5 rad/s limit: scaled by 0.625 to
 * [12.5, -6.25, 3.125, 0], ratios kept, WHEEL_SPEED set. */
static void test_wheel_mode_saturation(void **state)
{
    (void)state;
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    rig_start(r);
    r->in.outputs_enabled = true;
    r->in.kind = AGV_CMD_WHEELS;
    const float cmd[AGV_WHEEL_COUNT] = {20.0f, -10.0f, 5.0f, 0.0f};
    memcpy(r->in.wheel_rad_s, cmd, sizeof cmd);
    for (int t = 0; t < 1200; t++) {
        rig_tick(r);
        assert_true((r->out.limited_by & AGV_LIMIT_WHEEL_SPEED) != 0u);
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            assert_true(fabsf(r->out.wheel_ref_rad_s[k]) <= 12.5f);
        }
    }
    const double want[AGV_WHEEL_COUNT] = {12.5, -6.25, 3.125, 0.0};
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_near(r->out.wheel_ref_rad_s[k], want[k], 1e-5);
    }
}

/* ---- polarity --------------------------------------------------------------------------------------- */

/* Wheels 1 and 3 wired reversed (mask 0b0101), the plant wired the same
 * way: the base still tracks vx = 0.3 in kinematic terms, and the duty of
 * the reversed wheels has the opposite sign of their demanded voltage. */
static void test_polarity_mask(void **state)
{
    (void)state;
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    assert_int_equal(agv_param_set(&r->p, 0x0108u, 5.0f, false), AGV_PARAM_OK);
    rig_start(r);
    assert_int_equal(r->plant.sign[0], -1);
    assert_int_equal(r->plant.sign[1], 1);
    assert_int_equal(r->plant.sign[2], -1);
    r->in.outputs_enabled = true;
    set_twist(r, AGV_CMD_TWIST_BODY, 0.3f, 0.0f, 0.0f);
    double want[AGV_WHEEL_COUNT];
    ik(0.3, 0.0, 0.0, want);
    for (int t = 0; t < 1500; t++) {
        rig_tick(r);
    }
    double mean[AGV_WHEEL_COUNT] = {0};
    for (int t = 0; t < 500; t++) {
        rig_tick(r);
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            mean[k] += plant_wheel(&r->plant, k) / 500.0;
            const float pol = r->plant.sign[k] < 0 ? -1.0f : 1.0f;
            assert_near(r->out.duty[k], pol * r->out.voltage_v[k] / 24.0f, 1e-6);
        }
    }
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_near(mean[k], want[k], 0.002 * fabs(want[k]));
        /* Demanded voltage in kinematic terms: sign of W. Duty: motor terms. */
        assert_true((r->out.voltage_v[k] > 0.0f) == (want[k] > 0.0));
        assert_true((r->out.duty[k] > 0.0f) == (want[k] * r->plant.sign[k] > 0.0));
        /* Motor shaft of a reversed wheel turns the other way. */
        assert_true((r->plant.w[k] > 0.0) == (want[k] * r->plant.sign[k] > 0.0));
    }
    assert_near(r->out.twist_meas.vx_m_s, 0.3, 0.002);
    /* The estimator sees currents in kinematic terms. Free-running at
     * constant speed the motor current only covers the viscous loss, so the
     * physical tau_c = Kt i equals b W on every wheel, with the sign of W;
     * a reversed wheel whose current sign were not folded would read -b W,
     * 1.29 N m off. 0.1 N m: current ripple of the quantised loop and the
     * current filter's model (its voltage error settles in seconds). */
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_near(r->out.torques.tau_c_nm[k], r->p.motor_b_nm_s_rad * r->out.wheel_rad_s[k],
                    0.1);
    }
}

/* ---- supply and current limit --------------------------------------------------------------------------- */

static void test_supply_invalid_duty_zero(void **state)
{
    (void)state;
    const float bad[] = {NAN, 0.0f, -24.0f, INFINITY, 0.5f};
    for (size_t n = 0; n < sizeof bad / sizeof bad[0]; n++) {
        rig_t *r = &g_rig;
        rig_load(r, AGV_PRESET_DEFAULT);
        rig_start(r);
        r->in.outputs_enabled = true;
        set_twist(r, AGV_CMD_TWIST_BODY, 0.3f, 0.0f, 0.0f);
        for (int t = 0; t < 200; t++) {
            rig_tick(r);
        }
        r->in.supply_v = bad[n];
        for (int t = 0; t < 50; t++) {
            rig_tick(r);
            for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
                assert_true(r->out.duty[k] == 0.0f);
                assert_true(r->out.voltage_v[k] == 0.0f);
            }
            assert_output_finite(&r->out);
        }
        /* Supply back: drives again, no NaN left behind in the loop. */
        r->in.supply_v = 24.0f;
        for (int t = 0; t < 500; t++) {
            rig_tick(r);
            assert_output_finite(&r->out);
        }
        assert_near(plant_wheel(&r->plant, 0), 0.3 / R_W, 0.05);
    }
}

/*
 * Step vx 0 -> 0.9 m/s (11.8 rad/s) with the ramp switched off: the
 * feed-forward alone asks 21.6 V, but with I_max = 60 A the window is
 * |V - Ke W| <= R I_max = 10.54 V (checked every tick against the
 * controller's own W, 1e-4 V of float rounding) and CURRENT is flagged.
 * With the limit off the same step clamps at the supply: VOLTAGE.
 */
static void test_current_limit_window(void **state)
{
    (void)state;
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    pin_static_feedforward(&r->p);
    r->p.accel_x_m_s2 = 0.0f;
    r->p.accel_y_m_s2 = 0.0f;
    r->p.accel_wz_rad_s2 = 0.0f;
    rig_start(r);
    r->in.outputs_enabled = true;
    set_twist(r, AGV_CMD_TWIST_BODY, 0.9f, 0.0f, 0.0f);
    const double headroom = (double)r->p.motor_r_ohm * (double)r->p.current_limit_a;
    const double ke = (double)r->p.motor_ke_v_s_rad;
    assert_near(headroom, 10.5417, 1e-3);
    int current_ticks = 0;
    for (int t = 0; t < 1000; t++) {
        rig_tick(r);
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            const double emf = ke * (double)r->out.wheel_rad_s[k];
            assert_true(fabs((double)r->out.voltage_v[k] - emf) <= headroom + 1e-4);
        }
        if (t == 0) {
            assert_true((r->out.limited_by & AGV_LIMIT_CURRENT) != 0u);
            assert_true((r->out.limited_by & AGV_LIMIT_VOLTAGE) == 0u);
            for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
                assert_near(fabsf(r->out.voltage_v[k]), headroom, 1e-4);
            }
        }
        current_ticks += (r->out.limited_by & AGV_LIMIT_CURRENT) != 0u;
    }
    print_message("current limit: active %d ticks, plant peak |i| = %.2f A\n", current_ticks,
                  r->plant.peak_abs_i);
    /* During the start the speed estimate lags the wheel (a type-2 loop lags
     * by 2 a / bw), so V - Ke W_true < R I_max: the limit errs on the safe
     * side and the true current stays below I_max (5 % margin for the
     * overshoot of the estimate when the acceleration ends). It still lets a
     * large share of I_max flow (half, at least). */
    assert_true(r->plant.peak_abs_i <= 1.05 * 60.0);
    assert_true(r->plant.peak_abs_i >= 0.5 * 60.0);
    /* Settled: limit inactive, wheels at the commanded speed. */
    assert_true((r->out.limited_by & AGV_LIMIT_CURRENT) == 0u);
    assert_near(plant_wheel(&r->plant, 0), 0.9 / R_W, 0.05);

    /* The same step without the current limit hits the supply clamp. */
    rig_load(r, AGV_PRESET_DEFAULT);
    pin_static_feedforward(&r->p);
    r->p.accel_x_m_s2 = 0.0f;
    r->p.accel_y_m_s2 = 0.0f;
    r->p.accel_wz_rad_s2 = 0.0f;
    r->p.current_limit_a = 0.0f;
    rig_start(r);
    r->in.outputs_enabled = true;
    set_twist(r, AGV_CMD_TWIST_BODY, 0.9f, 0.0f, 0.0f);
    rig_tick(r);
    assert_true((r->out.limited_by & AGV_LIMIT_VOLTAGE) != 0u);
    assert_true((r->out.limited_by & AGV_LIMIT_CURRENT) == 0u);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_near(fabsf(r->out.voltage_v[k]), 24.0, 1e-5);
        assert_near(fabsf(r->out.duty[k]), 1.0, 1e-6);
    }
}

/*
 * First output from rest for a reference step (ramp and current limit off,
 * vx = 0.3: W = 3.937 rad/s): activation must keep the whole feed-forward.
 * By hand, default preset (model static inverse, Kp = 1, Ki = 40, Kd = 0):
 * V = (R b / Kt + Ke) W + Kp W + Ki W dt = 1.83346 W + W + 0.04 W = 11.31 V.
 * Tolerance 1e-4 V: float arithmetic.
 */
static void test_first_output_from_rest(void **state)
{
    (void)state;
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    pin_static_feedforward(&r->p);
    r->p.accel_x_m_s2 = 0.0f;
    r->p.current_limit_a = 0.0f;
    rig_start(r);
    r->in.outputs_enabled = true;
    set_twist(r, AGV_CMD_TWIST_BODY, 0.3f, 0.0f, 0.0f);
    rig_tick(r);
    const double w = 0.3 / R_W;
    const double R = (double)r->p.motor_r_ohm;
    const double kt = (double)r->p.motor_kt_nm_a;
    const double ke = (double)r->p.motor_ke_v_s_rad;
    const double b = (double)r->p.motor_b_nm_s_rad;
    const double v = (R * b / kt + ke) * w + 1.0 * w + 40.0 * w * 1e-3;
    assert_near(v, 11.31, 0.01);
    assert_near(r->out.voltage_v[0], v, 1e-4);
    assert_near(r->out.voltage_v[2], -v, 1e-4);

    /* Paper preset (no feed-forward, Kd = 10 on error with e_prev = 0):
     * Kp e + Ki e dt + Kd e / dt = 131 + 0.26 + 13123 V: at the 24 V clamp. */
    rig_load(r, AGV_PRESET_PAPER);
    rig_start(r);
    r->in.outputs_enabled = true;
    set_twist(r, AGV_CMD_TWIST_BODY, 0.1f, 0.0f, 0.0f);
    rig_tick(r);
    assert_near(r->out.voltage_v[0], 24.0, 1e-5);
    assert_near(r->out.voltage_v[3], -24.0, 1e-5);
    assert_true((r->out.limited_by & AGV_LIMIT_VOLTAGE) != 0u);
}

/* max_duty narrows the supply window. */
static void test_max_duty(void **state)
{
    (void)state;
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    pin_static_feedforward(&r->p);
    r->p.accel_x_m_s2 = 0.0f;
    r->p.current_limit_a = 0.0f;
    r->p.max_duty = 0.5f;
    rig_start(r);
    r->in.outputs_enabled = true;
    set_twist(r, AGV_CMD_TWIST_BODY, 0.9f, 0.0f, 0.0f);
    for (int t = 0; t < 300; t++) {
        rig_tick(r);
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            assert_true(fabsf(r->out.duty[k]) <= 0.5f * (1.0f + 1e-6f));
        }
    }
    assert_true((r->out.limited_by & AGV_LIMIT_VOLTAGE) != 0u);
}

/* ---- non-finite commands ------------------------------------------------------------------------------------ */

/* While driving at 0.3 m/s a NaN / inf twist is a stop at the normal ramp
 * (1 m/s^2: 0.3 s), and nothing non-finite reaches any output. */
static void test_non_finite_twist_is_stop(void **state)
{
    (void)state;
    const agv_twist_t bad[] = {{NAN, 0.0f, 0.0f}, {0.3f, INFINITY, 0.0f}, {0.3f, 0.0f, -INFINITY}};
    for (size_t n = 0; n < sizeof bad / sizeof bad[0]; n++) {
        rig_t *r = &g_rig;
        rig_load(r, AGV_PRESET_DEFAULT);
        rig_start(r);
        r->in.outputs_enabled = true;
        set_twist(r, AGV_CMD_TWIST_BODY, 0.3f, 0.0f, 0.0f);
        for (int t = 0; t < 800; t++) {
            rig_tick(r);
        }
        r->in.twist = bad[n];
        double prev = (double)r->out.twist_ref.vx_m_s;
        int t_zero = -1;
        for (int t = 0; t < 600; t++) {
            rig_tick(r);
            assert_output_finite(&r->out);
            const double vx = (double)r->out.twist_ref.vx_m_s;
            assert_true(vx <= prev + 1e-9 && prev - vx <= 1.0 * TICK_S + 64.0 * (double)FLT_EPSILON * 0.3);
            assert_true((r->out.limited_by & AGV_LIMIT_STOPPING) == 0u);
            if (vx == 0.0 && t_zero < 0) {
                t_zero = t + 1;
            }
            prev = vx;
        }
        assert_in_range(t_zero, 299, 301);
        assert_true(r->out.twist_ref.vy_m_s == 0.0f && r->out.twist_ref.wz_rad_s == 0.0f);
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            assert_near(plant_wheel(&r->plant, k), 0.0, 0.05);
        }
    }
    /* World frame, and from rest. */
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    rig_start(r);
    r->in.outputs_enabled = true;
    set_twist(r, AGV_CMD_TWIST_WORLD, NAN, NAN, NAN);
    for (int t = 0; t < 100; t++) {
        rig_tick(r);
        assert_output_finite(&r->out);
        assert_true(r->out.twist_ref.vx_m_s == 0.0f);
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            assert_true(r->out.wheel_ref_rad_s[k] == 0.0f);
        }
    }
}

static void test_non_finite_wheels_is_stop(void **state)
{
    (void)state;
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    rig_start(r);
    r->in.outputs_enabled = true;
    r->in.kind = AGV_CMD_WHEELS;
    const float cmd[AGV_WHEEL_COUNT] = {2.0f, 2.0f, -2.0f, -2.0f};
    memcpy(r->in.wheel_rad_s, cmd, sizeof cmd);
    for (int t = 0; t < 800; t++) {
        rig_tick(r);
    }
    r->in.wheel_rad_s[1] = NAN;
    for (int t = 0; t < 600; t++) {
        rig_tick(r);
        assert_output_finite(&r->out);
    }
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_true(r->out.wheel_ref_rad_s[k] == 0.0f);
        assert_near(plant_wheel(&r->plant, k), 0.0, 0.05);
    }
}

/* NaN currents reach only the estimator, which must not pass NaN on. */
static void test_nan_current_no_nan_output(void **state)
{
    (void)state;
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    rig_start(r);
    r->in.outputs_enabled = true;
    set_twist(r, AGV_CMD_TWIST_BODY, 0.3f, 0.0f, 0.0f);
    for (int t = 0; t < 300; t++) {
        rig_tick(r);
    }
    /* rig_tick overwrites currents from the plant: step by hand. */
    r->in.current_a[2] = NAN;
    agv_control_step(&r->s, &r->cfg, &r->in, &r->out);
    assert_output_finite(&r->out);
}

/* ---- tick-path shortcuts must not change results ------------------------------------ */

/* Every field of agv_control_output_t, compared bit for bit (no padding). */
static void assert_same_output(const agv_control_output_t *a, const agv_control_output_t *b)
{
    assert_memory_equal(a->voltage_v, b->voltage_v, sizeof a->voltage_v);
    assert_memory_equal(a->duty, b->duty, sizeof a->duty);
    assert_memory_equal(a->wheel_ref_rad_s, b->wheel_ref_rad_s, sizeof a->wheel_ref_rad_s);
    assert_memory_equal(a->wheel_rad_s, b->wheel_rad_s, sizeof a->wheel_rad_s);
    assert_memory_equal(&a->twist_ref, &b->twist_ref, sizeof a->twist_ref);
    assert_memory_equal(&a->twist_meas, &b->twist_meas, sizeof a->twist_meas);
    assert_memory_equal(&a->pose, &b->pose, sizeof a->pose);
    assert_memory_equal(a->torques.tau_c_nm, b->torques.tau_c_nm, sizeof a->torques.tau_c_nm);
    assert_memory_equal(a->torques.tau_f_nm, b->torques.tau_f_nm, sizeof a->torques.tau_f_nm);
    assert_memory_equal(a->torques.tau_d_nm, b->torques.tau_d_nm, sizeof a->torques.tau_d_nm);
    assert_memory_equal(a->torques.traction_margin, b->torques.traction_margin,
                        sizeof a->torques.traction_margin);
    assert_int_equal(a->torques.overdrive_mask, b->torques.overdrive_mask);
    assert_memory_equal(&a->force, &b->force, sizeof a->force);
    assert_memory_equal(&a->slip_residual_rad_s, &b->slip_residual_rad_s, sizeof(float));
    assert_int_equal(a->limited_by, b->limited_by);
}

/* Synthetic sensors for tick k: counts of a wheel turning at a speed that
 * changes every 100 ticks, a current, a supply. */
static void synthetic_input(agv_control_input_t *in, uint32_t k)
{
    static const agv_cmd_kind_t kinds[] = {AGV_CMD_TWIST_BODY, AGV_CMD_TWIST_WORLD,
                                           AGV_CMD_WHEELS, AGV_CMD_STOP};
    in->kind = kinds[(k / 150u) % 4u];
    in->twist = (agv_twist_t){(k / 50u) % 2u ? 0.4f : -0.3f, 0.2f, (k / 70u) % 2u ? 0.3f : -1.0f};
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        in->wheel_rad_s[i] = (float)(i + 1) * ((k / 90u) % 2u ? 2.0f : -3.0f);
        in->encoder_counts[i] = (uint32_t)(k * (uint32_t)(37 + 11 * i) + (k / 100u) * k) & 0xFFFFu;
        in->current_a[i] = 0.5f * (float)(i - 1) + 0.001f * (float)(k % 100u);
    }
    in->outputs_enabled = (k % 600u) > 40u;
    in->stopping = (k % 500u) > 450u;
    in->supply_v = 24.0f;
}

/* agv_control_step writes every output field (it no longer clears the
 * struct first): an output struct full of NaN bits before each tick must
 * come out identical to a zeroed one, for every command kind, enabled,
 * disabled and stopping. */
static void test_output_fully_written(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    agv_control_config_t cfg;
    assert_int_equal(agv_control_config_from_params(&cfg, &p), 0);
    agv_control_state_t s0;
    agv_control_state_t s1;
    agv_control_reset(&s0);
    agv_control_reset(&s1);
    agv_control_input_t in;
    memset(&in, 0, sizeof in);
    for (uint32_t k = 0; k < 1500u; k++) {
        synthetic_input(&in, k);
        agv_control_output_t zeroed;
        agv_control_output_t poisoned;
        memset(&zeroed, 0, sizeof zeroed);
        memset(&poisoned, 0xFF, sizeof poisoned);
        agv_control_step(&s0, &cfg, &in, &zeroed);
        agv_control_step(&s1, &cfg, &in, &poisoned);
        assert_same_output(&zeroed, &poisoned);
    }
}

/* The gains derived for the nominal tick are a cache. A configuration
 * built for a 2 ms period, one built for 1 ms and moved to 2 ms with
 * agv_control_config_set_dt, and one whose dt_s was overwritten by hand
 * (derived gains stale, so the tick computes them) run bit-identically. */
static void test_set_dt_matches_params(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    /* "by hand" only changes dt_s: the dynamic feed-forward's reference
     * model is discretised for one dt and is moved by set_dt alone. */
    pin_static_feedforward(&p);
    p.pid_kd = 0.01f; /* exercise the derivative filter too */
    agv_control_config_t by_hand;
    assert_int_equal(agv_control_config_from_params(&by_hand, &p), 0);
    agv_control_config_t moved = by_hand;
    agv_control_config_set_dt(&moved, 0.002f);
    by_hand.dt_s = 0.002f;
    p.control_period_us = 2000.0f;
    agv_control_config_t built;
    assert_int_equal(agv_control_config_from_params(&built, &p), 0);
    assert_true(built.dt_s == 0.002f && moved.dt_s == 0.002f);
    assert_true(moved.encoder[0].obs_alpha == built.encoder[0].obs_alpha);
    assert_true(moved.pid[0].d_alpha == built.pid[0].d_alpha);

    agv_control_state_t sa, sb, sc;
    agv_control_reset(&sa);
    agv_control_reset(&sb);
    agv_control_reset(&sc);
    agv_control_input_t in;
    memset(&in, 0, sizeof in);
    for (uint32_t k = 0; k < 1200u; k++) {
        synthetic_input(&in, k);
        agv_control_output_t oa, ob, oc;
        agv_control_step(&sa, &built, &in, &oa);
        agv_control_step(&sb, &moved, &in, &ob);
        agv_control_step(&sc, &by_hand, &in, &oc);
        assert_same_output(&oa, &ob);
        assert_same_output(&oa, &oc);
    }
}

/* A wheel command's own limits (CANopen 0x6083 / 0x6084 / 0x6085, in
 * agv_control_input_t.wheel_limits): hand-counted ticks of the vector ramp
 * (jerk off, samples taken at once). */
static int ticks_until(agv_control_state_t *s, const agv_control_config_t *cfg,
                       agv_control_input_t *in, float target, int max_ticks)
{
    agv_control_output_t out;
    for (int k = 1; k <= max_ticks; k++) {
        agv_control_step(s, cfg, in, &out);
        in->cmd_new = false;
        bool there = true;
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            there = there && out.wheel_ref_rad_s[i] == target;
        }
        if (there) {
            return k;
        }
    }
    return -1;
}

static void test_wheel_command_limits(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    p.cmd_smoothing = 0.0f;
    p.wheel_jerk_rad_s3 = 0.0f;
    p.jerk_x_m_s3 = p.jerk_y_m_s3 = p.jerk_wz_rad_s3 = 0.0f;
    agv_control_config_t cfg;
    assert_int_equal(agv_control_config_from_params(&cfg, &p), 0);
    agv_control_state_t s;
    agv_control_reset(&s);
    agv_control_input_t in;
    memset(&in, 0, sizeof in);
    in.kind = AGV_CMD_WHEELS;
    in.supply_v = 24.0f;
    in.outputs_enabled = true;
    agv_control_output_t out;
    agv_control_step(&s, &cfg, &in, &out); /* the enabling tick, at rest */
    /* 0 -> 1 rad/s on every wheel; W1 may take 2 rad/s^2, W3 4, the others
     * the table's 13: the whole vector at the slowest, 500 ticks. */
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        in.wheel_rad_s[i] = 1.0f;
    }
    in.wheel_limits.accel_rad_s2[0] = 2.0f;
    in.wheel_limits.accel_rad_s2[2] = 4.0f;
    in.cmd_new = true;
    assert_int_equal(ticks_until(&s, &cfg, &in, 1.0f, 2000), 500);
    /* Back to 0 with the command's deceleration 10 rad/s^2: 100 ticks. */
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        in.wheel_rad_s[i] = 0.0f;
        in.wheel_limits.decel_rad_s2[i] = 10.0f;
    }
    in.cmd_new = true;
    assert_int_equal(ticks_until(&s, &cfg, &in, 0.0f, 2000), 100);
    /* Up again (table's 13 for all but W1 2, W3 4: 500 ticks), then a stop
     * at the command's quick-stop deceleration 4 rad/s^2: 250 ticks. */
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        in.wheel_rad_s[i] = 1.0f;
    }
    in.cmd_new = true;
    assert_int_equal(ticks_until(&s, &cfg, &in, 1.0f, 2000), 500);
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        in.wheel_limits.stop_decel_rad_s2[i] = 4.0f;
    }
    in.stopping = true;
    assert_int_equal(ticks_until(&s, &cfg, &in, 0.0f, 2000), 250);
}

/* ---- per-wheel motor model ----------------------------------------------------- */

/* Wheel 2 (index 1) gets its own R, Ke, b and Kt, wheel 4 (index 3) its own
 * gains and horizon; every other value is the common row's. With pure
 * static feed-forward (Kp = Ki = 0) each wheel's voltage is its own model's
 * steady inverse, worked out by hand: V = (Ke + R b / Kt) W at no load. */
static void test_wheel_model_reaches_its_loop_only(void **state)
{
    (void)state;
    rig_t *r = &g_rig;
    rig_load(r, AGV_PRESET_DEFAULT);
    pin_static_feedforward(&r->p);
    r->p.pid_kp = 0.0f;
    r->p.pid_ki = 0.0f;
    r->p.current_limit_a = 0.0f;
    r->p.wheel_accel_rad_s2 = 0.0f; /* the command at once */
    r->p.wheel_decel_rad_s2 = 0.0f;
    r->p.wheel_jerk_rad_s3 = 0.0f;
    r->p.w2_motor_r_ohm = 0.5f;
    r->p.w2_motor_ke_v_s_rad = 2.0f;
    r->p.w2_motor_b_nm_s_rad = 0.3f;
    r->p.w2_motor_kt_nm_a = 1.5f;
    r->p.w4_pid_kp = 0.75f;
    r->p.w4_pid_ki = 33.0f;
    r->p.w4_ff_horizon_s = 0.004f;
    assert_int_equal(agv_params_validate(&r->p, NULL), 0);
    rig_start(r);
    /* The configuration: wheel 2's model, wheel 4's gains, the rest common. */
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const agv_motor_params_t *m = &r->cfg.wheel_motor[k];
        assert_true(m->resistance_ohm == (k == 1 ? 0.5f : r->p.motor_r_ohm));
        assert_true(m->back_emf_v_s_rad == (k == 1 ? 2.0f : r->p.motor_ke_v_s_rad));
        assert_true(m->viscous_nm_s_rad == (k == 1 ? 0.3f : r->p.motor_b_nm_s_rad));
        assert_true(m->torque_const_nm_a == (k == 1 ? 1.5f : r->p.motor_kt_nm_a));
        assert_true(m->inductance_h == r->p.motor_l_h);
        assert_true(m->inertia_kg_m2 == r->p.motor_j_kg_m2);
        assert_true(r->cfg.pid[k].kp_v_s_rad == (k == 3 ? 0.75f : 0.0f));
        assert_true(r->cfg.pid[k].ki_v_rad == (k == 3 ? 33.0f : 0.0f));
        assert_true(r->cfg.speed_ff[k].horizon_s == (k == 3 ? 0.004f : r->p.ff_horizon_s));
        assert_true(r->cfg.estimator.wheel_kt_nm_a[k] == m->torque_const_nm_a);
        assert_true(r->cfg.estimator.wheel_r_ohm[k] == m->resistance_ohm);
    }
    /* The ticks: wheels 1..3 at 4 rad/s (wheel 4 has a PI: left at rest). */
    r->in.outputs_enabled = true;
    r->in.kind = AGV_CMD_WHEELS;
    const float w_cmd[AGV_WHEEL_COUNT] = {4.0f, 4.0f, 4.0f, 0.0f};
    memcpy(r->in.wheel_rad_s, w_cmd, sizeof w_cmd);
    for (int t = 0; t < 50; t++) {
        rig_tick(r);
    }
    const double common = (double)r->p.motor_ke_v_s_rad +
                          (double)r->p.motor_r_ohm * (double)r->p.motor_b_nm_s_rad /
                              (double)r->p.motor_kt_nm_a;
    const double own = 2.0 + 0.5 * 0.3 / 1.5; /* 2.1 V s/rad */
    for (int k = 0; k < 3; k++) {
        const double w_ref = (double)r->out.wheel_ref_rad_s[k];
        assert_near(w_ref, 4.0, 1e-6);
        const double v_hand = (k == 1 ? own : common) * w_ref;
        assert_near((double)r->out.voltage_v[k], v_hand, 1e-4 * fabs(v_hand));
    }
    /* 0 in every per-wheel row: the common model on all four, bit for bit. */
    agv_params_t q = r->p;
    q.w2_motor_r_ohm = q.w2_motor_ke_v_s_rad = q.w2_motor_b_nm_s_rad = q.w2_motor_kt_nm_a = 0.0f;
    q.w4_pid_kp = q.w4_pid_ki = q.w4_ff_horizon_s = 0.0f;
    agv_control_config_t c;
    assert_int_equal(agv_control_config_from_params(&c, &q), 0);
    agv_motor_params_t m0;
    agv_motor_params_from(&q, &m0);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_memory_equal(&c.wheel_motor[k], &m0, sizeof m0);
        assert_memory_equal(&c.speed_ff[k], &c.speed_ff[0], sizeof c.speed_ff[0]);
        assert_true(c.pid[k].kp_v_s_rad == 0.0f && c.pid[k].ki_v_rad == 0.0f);
        assert_true(agv_motor_steady_voltage(&c.wheel_motor[k], 4.0f, 0.0f) ==
                    agv_motor_steady_voltage(&m0, 4.0f, 0.0f));
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_wheel_command_limits),
        cmocka_unit_test(test_config_from_params),
        cmocka_unit_test(test_twist_tracking_default),
        cmocka_unit_test(test_twist_tracking_paper),
        cmocka_unit_test(test_disabled_and_bumpless_enable),
        cmocka_unit_test(test_bumpless_enable_eq22),
        cmocka_unit_test(test_bumpless_enable_no_feedforward),
        cmocka_unit_test(test_disable_while_driving),
        cmocka_unit_test(test_saturation_keeps_direction),
        cmocka_unit_test(test_ramp_accel_limit),
        cmocka_unit_test(test_stopping_decel),
        cmocka_unit_test(test_world_frame_rotates),
        cmocka_unit_test(test_world_frame_while_turning),
        cmocka_unit_test(test_wheel_mode_tracks),
        cmocka_unit_test(test_wheel_mode_saturation),
        cmocka_unit_test(test_polarity_mask),
        cmocka_unit_test(test_supply_invalid_duty_zero),
        cmocka_unit_test(test_current_limit_window),
        cmocka_unit_test(test_first_output_from_rest),
        cmocka_unit_test(test_max_duty),
        cmocka_unit_test(test_non_finite_twist_is_stop),
        cmocka_unit_test(test_non_finite_wheels_is_stop),
        cmocka_unit_test(test_nan_current_no_nan_output),
        cmocka_unit_test(test_output_fully_written),
        cmocka_unit_test(test_set_dt_matches_params),
        cmocka_unit_test(test_wheel_model_reaches_its_loop_only),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
