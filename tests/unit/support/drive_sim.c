/* Test drives for the identification tests (drive_sim.h). */
#include "support/drive_sim.h"

#include <math.h>
#include <string.h>

#define RK_STEPS 20
#define W_S 0.05

void drive_deriv(const drive_t *d, double w, double i, double v, double *dw, double *di)
{
    *dw = (d->kt * i - d->b * w - d->tc * tanh(w / W_S)) / d->j;
    *di = (v - d->r * i - d->ke * w) / d->l;
}

void drive_step(drive_t *d, double v, double dt_s)
{
    const double h = dt_s / RK_STEPS;
    d->q_as = 0.0;
    d->q_dt_s = dt_s;
    for (int s = 0; s < RK_STEPS; s++) {
        double w1, i1, w2, i2, w3, i3, w4, i4;
        drive_deriv(d, d->w, d->i, v, &w1, &i1);
        drive_deriv(d, d->w + 0.5 * h * w1, d->i + 0.5 * h * i1, v, &w2, &i2);
        drive_deriv(d, d->w + 0.5 * h * w2, d->i + 0.5 * h * i2, v, &w3, &i3);
        drive_deriv(d, d->w + h * w3, d->i + h * i3, v, &w4, &i4);
        d->th += h / 6.0 * (d->w + 2.0 * (d->w + 0.5 * h * w1) + 2.0 * (d->w + 0.5 * h * w2) +
                            (d->w + h * w3));
        d->q_as += h / 6.0 * (d->i + 2.0 * (d->i + 0.5 * h * i1) + 2.0 * (d->i + 0.5 * h * i2) +
                              (d->i + h * i3));
        d->w += h / 6.0 * (w1 + 2.0 * w2 + 2.0 * w3 + w4);
        d->i += h / 6.0 * (i1 + 2.0 * i2 + 2.0 * i3 + i4);
    }
}

void drive_rig_init(drive_rig_t *rg, const agv_params_t *p)
{
    memset(rg, 0, sizeof *rg);
    const double iw = 0.5 * (double)p->wheel_mass_kg * (double)p->wheel_radius_m *
                      (double)p->wheel_radius_m;
    static const double f[AGV_WHEEL_COUNT][6] = {
        {1.0, 1.0, 1.0, 1.0, 1.0, 1.0},
        {1.2, 0.8, 0.9, 1.15, 0.85, 1.1},
        {0.85, 1.2, 1.1, 0.9, 1.2, 0.8},
        {1.1, 1.1, 0.8, 1.2, 0.9, 1.2},
    };
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        drive_t *d = &rg->d[k];
        d->r = (double)p->motor_r_ohm * f[k][0];
        d->l = (double)p->motor_l_h * f[k][1];
        d->ke = (double)p->motor_ke_v_s_rad * f[k][2];
        d->kt = (double)p->motor_kt_nm_a * f[k][2];
        d->j = (double)p->motor_j_kg_m2 * f[k][3] + iw;
        d->b = (double)p->motor_b_nm_s_rad * f[k][4];
        d->tc = 0.4 * f[k][5];
    }
    rg->d[1].swapped = true;
    rg->rad_per_count = 2.0 * M_PI / ((double)p->enc_counts_per_rev * (double)p->gear_ratio);
    rg->supply_v = 24.0;
    rg->counter_mask = p->enc_counter_bits == 16.0f ? 0xFFFFu : 0xFFFFFFFFu;
}

void drive_rig_read(const drive_rig_t *rg, uint32_t counts[AGV_WHEEL_COUNT],
                    float current_a[AGV_WHEEL_COUNT])
{
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const drive_t *d = &rg->d[k];
        counts[k] = (uint32_t)(int64_t)floor(d->th / rg->rad_per_count) & rg->counter_mask;
        const double i = rg->mean_adc && d->q_dt_s > 0.0 ? d->q_as / d->q_dt_s : d->i;
        current_a[k] = (float)(d->swapped ? -i : i);
    }
}

void drive_rig_apply(drive_rig_t *rg, int k, bool drive, float duty, double dt_s)
{
    drive_t *d = &rg->d[k];
    if (drive) {
        const double v = (double)duty * rg->supply_v;
        drive_step(d, d->swapped ? -v : v, dt_s);
    } else {
        d->i = 0.0;
        drive_step(d, d->ke * d->w, dt_s); /* i stays 0: the rotor spins down */
        d->i = 0.0;
        d->q_as = 0.0;
    }
}
