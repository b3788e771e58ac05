/*
 * Host-versus-target float cross-check. The same source is built for the
 * host (x86-64, glibc libm) and for Cortex-M4F (newlib libm, run under
 * QEMU); crosscheck.py runs both and compares the printed bit patterns.
 *
 * Part C: an open-loop control run (default preset, four wheels moving,
 * world-frame commands so that the heading rotation is exercised), 22
 * outputs per tick; Part L: the same closed through a simple plant. Part F: the libm functions the core calls, over the
 * argument ranges the core feeds them. With -std=c11 (no FP contraction)
 * and SSE on the host, + - * / and sqrt are IEEE single on both sides, so
 * any difference comes from the math library (or from a compiler
 * difference, which would be a finding too).
 *
 * Output: "C|L <tick> <22 hex words>" and "F <name> <arg hex> <result hex>".
 */
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "agv/control.h"
#include "agv/params.h"

static uint32_t bits_of(float x)
{
    uint32_t u;
    memcpy(&u, &x, sizeof u);
    return u;
}

static uint32_t g_rng = 0x12345678u;

/* xorshift32: the same sequence on both sides. */
static float uniform(float lo, float hi)
{
    g_rng ^= g_rng << 13;
    g_rng ^= g_rng >> 17;
    g_rng ^= g_rng << 5;
    const float u = (float)(g_rng >> 8) * (1.0f / 16777216.0f); /* exact, [0, 1) */
    return lo + (hi - lo) * u;
}

static void control_run(bool closed_loop)
{
    agv_params_t p;
    agv_control_config_t cfg;
    agv_control_state_t st;
    agv_control_input_t in;
    agv_control_output_t out;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    if (agv_control_config_from_params(&cfg, &p) != 0) {
        printf("E config\n");
        return;
    }
    agv_control_reset(&st);
    memset(&in, 0, sizeof in);
    memset(&out, 0, sizeof out);

    /* Open loop: the wheel speeds and currents follow fixed piecewise-linear
     * profiles (only + - * /, so the same on both sides); encoder counts
     * integrate them. Nothing measured depends on the outputs, so a
     * difference in the outputs stays where it arises instead of being
     * amplified by the loop into whole encoder counts.
     * Closed loop: the wheels follow the reference through a 20 ms lag and
     * the currents follow the armature equation, so differences feed back. */
    const float counts_per_rad = p.enc_counts_per_rev * p.gear_ratio / 6.2831853f;
    float frac[AGV_WHEEL_COUNT] = {0};
    int32_t counts[AGV_WHEEL_COUNT] = {0, 1000, 2000, 3000};
    static const float peak_rad_s[AGV_WHEEL_COUNT] = {9.0f, -4.0f, 7.5f, -11.0f};
    float w_plant[AGV_WHEEL_COUNT] = {0};
    for (uint32_t k = 0; k < 3000u; k++) {
        const uint32_t phase = (k / 500u) % 3u;
        in.kind = AGV_CMD_TWIST_WORLD;
        in.twist.vx_m_s = phase == 0u ? 0.4f : (phase == 1u ? -0.2f : 0.1f);
        in.twist.vy_m_s = phase == 0u ? 0.2f : (phase == 1u ? 0.3f : -0.3f);
        in.twist.wz_rad_s = phase == 0u ? 0.6f : (phase == 1u ? -0.9f : 1.2f);
        in.outputs_enabled = k >= 10u;
        in.stopping = k >= 2800u;
        /* Triangle wave with a 1.2 s period, in [-1, 1]. */
        const float tri = 1.0f - fabsf((float)(k % 1200u) / 300.0f - 2.0f);
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            const float w = closed_loop ? w_plant[i] : peak_rad_s[i] * tri;
            const float dc = w * counts_per_rad * cfg.dt_s + frac[i];
            const float whole = floorf(dc);
            frac[i] = dc - whole;
            counts[i] += (int32_t)whole;
            in.encoder_counts[i] = (uint32_t)counts[i] & 0xFFFFu;
            if (closed_loop) {
                const float ia = (out.voltage_v[i] - p.motor_ke_v_s_rad * w) / p.motor_r_ohm;
                in.current_a[i] = fmaxf(-60.0f, fminf(60.0f, ia));
            } else {
                in.current_a[i] = 2.0f + 30.0f * tri * (float)(i + 1) / 4.0f;
            }
        }
        in.supply_v = 24.0f;
        agv_control_step(&st, &cfg, &in, &out);

        const float v[22] = {
            out.voltage_v[0], out.voltage_v[1], out.voltage_v[2], out.voltage_v[3],
            out.wheel_rad_s[0], out.wheel_rad_s[1], out.wheel_rad_s[2], out.wheel_rad_s[3],
            out.pose.x_m, out.pose.y_m, out.pose.theta_rad,
            out.torques.tau_d_nm[0], out.torques.tau_d_nm[1], out.torques.tau_d_nm[2],
            out.torques.tau_d_nm[3],
            out.force.fx_n, out.force.fy_n, out.force.mz_nm,
            out.twist_meas.vx_m_s, out.twist_meas.vy_m_s, out.twist_meas.wz_rad_s,
            out.slip_residual_rad_s,
        };
        printf("%c %lu", closed_loop ? 'L' : 'C', (unsigned long)k);
        for (size_t j = 0; j < sizeof v / sizeof v[0]; j++) {
            printf(" %08lx", (unsigned long)bits_of(v[j]));
        }
        printf("\n");
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            w_plant[i] += (out.wheel_ref_rad_s[i] - w_plant[i]) * (cfg.dt_s / 0.02f);
        }
    }
}

static void print_f(const char *name, float x, float y)
{
    printf("F %s %08lx %08lx\n", name, (unsigned long)bits_of(x), (unsigned long)bits_of(y));
}

static void libm_sweep(void)
{
    enum { N = 1000 };
    for (int i = 0; i < N; i++) {
        const float x = uniform(-4.0f, 4.0f); /* headings, wrapped angles */
        print_f("sinf", x, sinf(x));
        print_f("cosf", x, cosf(x));
    }
    for (int i = 0; i < N; i++) {
        const float x = uniform(-0.02f, 0.02f); /* heading change per tick */
        print_f("sinf_small", x, sinf(x));
    }
    for (int i = 0; i < N; i++) {
        const float x = uniform(-300.0f, 300.0f); /* w / sign_speed */
        print_f("tanhf", x, tanhf(x));
    }
    for (int i = 0; i < N; i++) {
        const float x = uniform(-3.0f, 3.0f);
        print_f("tanhf_core", x, tanhf(x));
    }
    for (int i = 0; i < N; i++) {
        const float x = uniform(-10.0f, 0.0f); /* -dt / tau */
        print_f("expf", x, expf(x));
    }
    for (int i = 0; i < N; i++) {
        const float x = uniform(-2.0f, 0.0f); /* observer -u, -2u */
        print_f("expm1f", x, expm1f(x));
    }
    for (int i = 0; i < N; i++) {
        const float x = uniform(-2.0f, 2.0f);
        const float y = uniform(-2.0f, 2.0f);
        print_f("hypotf", x, hypotf(x, y)); /* y from the same sequence on both sides */
    }
    for (int i = 0; i < N; i++) {
        const float x = uniform(0.0f, 1000.0f);
        print_f("sqrtf", x, sqrtf(x));
        print_f("fmodf", x, fmodf(x, 6.2831855f));
    }
}

int main(void)
{
    static char buf[4096];
    setvbuf(stdout, buf, _IOFBF, sizeof buf); /* few semihosting calls */
    control_run(false);
    control_run(true);
    libm_sweep();
    printf("END\n");
    fflush(stdout);
    return 0;
}
