#include "support/step_metrics.h"

#include <math.h>

static int reached(double v, double level, int rising)
{
    return rising ? (v >= level) : (v <= level);
}

double step_crossing_time(const double *y, size_t n, double dt, double level, int rising)
{
    if (n == 0) {
        return NAN;
    }
    if (reached(y[0], level, rising)) {
        return 0.0;
    }
    for (size_t k = 1; k < n; ++k) {
        if (reached(y[k], level, rising)) {
            /* y[k-1] is strictly on the other side: non-zero denominator. */
            const double frac = (level - y[k - 1]) / (y[k] - y[k - 1]);
            return ((double)(k - 1) + frac) * dt;
        }
    }
    return NAN;
}

double step_crossing_sample_time(const double *y, size_t n, double dt, double level,
                                 int rising)
{
    for (size_t k = 0; k < n; ++k) {
        if (reached(y[k], level, rising)) {
            return (double)k * dt;
        }
    }
    return NAN;
}

/* Index of the last sample outside the band, n if none. */
static size_t last_outside(const double *y, size_t n, double target, double band_abs)
{
    for (size_t k = n; k-- > 0;) {
        if (fabs(y[k] - target) > band_abs) {
            return k;
        }
    }
    return n;
}

double step_settling_time(const double *y, size_t n, double dt, double target,
                          double band_abs)
{
    if (n == 0 || fabs(y[n - 1] - target) > band_abs) {
        return NAN;
    }
    const size_t k = last_outside(y, n, target, band_abs);
    if (k == n) {
        return 0.0;
    }
    /* Re-entry between samples k (outside) and k + 1 (inside), through the
     * band edge on the side where y was. */
    const double edge = (y[k] > target) ? target + band_abs : target - band_abs;
    const double frac = (edge - y[k]) / (y[k + 1] - y[k]);
    return ((double)k + frac) * dt;
}

double step_settling_sample_time(const double *y, size_t n, double dt, double target,
                                 double band_abs)
{
    if (n == 0 || fabs(y[n - 1] - target) > band_abs) {
        return NAN;
    }
    const size_t k = last_outside(y, n, target, band_abs);
    return (k == n) ? 0.0 : (double)(k + 1) * dt;
}

step_metrics_t step_metrics(const double *y, size_t n, double dt, double initial,
                            double final_value, double band_frac)
{
    step_metrics_t m = {.rise_s = NAN, .rise_sample_s = NAN, .overshoot_pct = 0.0,
                        .settling_s = NAN, .settling_sample_s = NAN, .peak = NAN,
                        .peak_time_s = NAN};
    const double span = final_value - initial;
    if (n == 0 || span == 0.0) {
        return m;
    }
    const int rising = span > 0.0;
    const double l10 = initial + 0.1 * span;
    const double l90 = initial + 0.9 * span;
    /* NAN propagates if a level is never reached. */
    m.rise_s = step_crossing_time(y, n, dt, l90, rising) -
               step_crossing_time(y, n, dt, l10, rising);
    m.rise_sample_s = step_crossing_sample_time(y, n, dt, l90, rising) -
                      step_crossing_sample_time(y, n, dt, l10, rising);

    size_t kp = 0;
    for (size_t k = 1; k < n; ++k) {
        if (rising ? (y[k] > y[kp]) : (y[k] < y[kp])) {
            kp = k;
        }
    }
    m.peak = y[kp];
    m.peak_time_s = (double)kp * dt;
    const double over = (m.peak - final_value) / span * 100.0;
    m.overshoot_pct = over > 0.0 ? over : 0.0;
    const double band = fabs(band_frac * span);
    m.settling_s = step_settling_time(y, n, dt, final_value, band);
    m.settling_sample_s = step_settling_sample_time(y, n, dt, final_value, band);
    return m;
}
