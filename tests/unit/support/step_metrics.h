/*
 * Step-response metrics for uniformly sampled signals, shared by the unit
 * tests and the simulator benches.
 *
 * Convention: sample y[k] is the signal at t = k * dt (k = 0 is the instant
 * of the step). Two definitions of each time are given because references
 * differ in which they use:
 *  - interpolated: crossings linearly interpolated between the two samples
 *    that bracket the level (resolves well below one sample);
 *  - sample: the time of the first sample that satisfies the condition
 *    (reached the level / stays in the band from then on), a multiple of dt.
 * The two differ by less than one sample period.
 */
#ifndef AGV_STEP_METRICS_H
#define AGV_STEP_METRICS_H

#include <stddef.h>

typedef struct {
    double rise_s;          /* 10 % -> 90 % of (final - initial), interpolated;
                               NAN if not reached */
    double rise_sample_s;   /* same with first-sample crossings */
    double overshoot_pct;   /* (peak - final) / (final - initial) * 100, >= 0 */
    double settling_s;      /* last exit from the band around final; NAN if the last
                               sample is still outside; 0 if never outside */
    double settling_sample_s; /* first sample from which all later samples are
                                 inside the band; NAN if the last is outside */
    double peak;            /* extreme value in the direction of the step */
    double peak_time_s;
} step_metrics_t;

/* Time at which y first reaches `level` going from below (rising != 0) or
 * from above (rising == 0), interpolated; NAN if it never does. */
double step_crossing_time(const double *y, size_t n, double dt, double level, int rising);

/* Index of the first sample that reaches `level` (as above) times dt. */
double step_crossing_sample_time(const double *y, size_t n, double dt, double level,
                                 int rising);

/* First sample from which |y - target| <= band_abs holds to the end, times
 * dt; NAN if the last sample is outside. */
double step_settling_sample_time(const double *y, size_t n, double dt, double target,
                                 double band_abs);

/* End of the last interval in which |y - target| > band_abs (interpolated
 * re-entry into the band); 0 if y is always inside, NAN if the last sample is
 * outside. */
double step_settling_time(const double *y, size_t n, double dt, double target,
                          double band_abs);

/* Rise, overshoot and settling (band_frac of |final - initial|, e.g. 0.02)
 * for a step from `initial` to `final` (final != initial). */
step_metrics_t step_metrics(const double *y, size_t n, double dt, double initial,
                            double final_value, double band_frac);

#endif /* AGV_STEP_METRICS_H */
