/*
 * Wheel encoder: modular deltas, direction, observer convergence, standstill,
 * low speed, angle bookkeeping and long runs across every counter wrap.
 *
 * Truth comes from analytic counter sequences (counts = floor(w t / rad per
 * count) computed in double here), hand-computed deltas, and the analytic
 * noise bound of the continuous critically damped tracking loop.
 */
#include "support/test_support.h"

#include <errno.h>
#include <stdio.h>

#include "agv/wheel_encoder.h"

#define PI_D 3.14159265358979323846
#define CPR_D 98304.0 /* 4096 counts/motor rev x 24 */
#define RPC_D (2.0 * PI_D / CPR_D)
#define DT_S 0.001f /* 1 kHz control tick */

static agv_encoder_config_t cfg(uint8_t bits, int8_t dir, float bw)
{
    agv_encoder_config_t c = {
        .counts_per_motor_rev = 4096u,
        .gear_ratio = 24.0f,
        .counter_bits = bits,
        .direction = dir,
        .observer_bandwidth_rad_s = bw,
    };
    return c;
}

/* Angle in (-pi, pi] of n whole counts, exact in double. */
static double angle_of_counts(int64_t n)
{
    int64_t m = n % 98304;
    if (2 * m > 98304) {
        m -= 98304;
    } else if (2 * m <= -98304) {
        m += 98304;
    }
    return (double)m * RPC_D;
}

static void test_config_check(void **st)
{
    (void)st;
    agv_encoder_config_t c = cfg(16, 1, 50.0f);
    assert_int_equal(agv_encoder_config_check(&c), 0);
    c = cfg(32, -1, 0.0f);
    assert_int_equal(agv_encoder_config_check(&c), 0);
    assert_int_equal(agv_encoder_config_check(NULL), -EINVAL);

    c = cfg(8, 1, 50.0f);
    assert_int_equal(agv_encoder_config_check(&c), -EINVAL);
    c = cfg(24, 1, 50.0f);
    assert_int_equal(agv_encoder_config_check(&c), -EINVAL);
    c = cfg(16, 0, 50.0f);
    assert_int_equal(agv_encoder_config_check(&c), -EINVAL);
    c = cfg(16, 2, 50.0f);
    assert_int_equal(agv_encoder_config_check(&c), -EINVAL);
    c = cfg(16, 1, -1.0f);
    assert_int_equal(agv_encoder_config_check(&c), -EINVAL);
    c = cfg(16, 1, NAN);
    assert_int_equal(agv_encoder_config_check(&c), -EINVAL);
    c = cfg(16, 1, INFINITY);
    assert_int_equal(agv_encoder_config_check(&c), -EINVAL);
    c = cfg(16, 1, 50.0f);
    c.counts_per_motor_rev = 0u;
    assert_int_equal(agv_encoder_config_check(&c), -EINVAL);
    c = cfg(16, 1, 50.0f);
    c.gear_ratio = 0.0f;
    assert_int_equal(agv_encoder_config_check(&c), -EINVAL);
    c.gear_ratio = -24.0f;
    assert_int_equal(agv_encoder_config_check(&c), -EINVAL);
    c.gear_ratio = NAN;
    assert_int_equal(agv_encoder_config_check(&c), -EINVAL);
    c.gear_ratio = 1e-4f; /* 0.4 counts per wheel rev */
    assert_int_equal(agv_encoder_config_check(&c), -EINVAL);
}

static void test_rad_per_count(void **st)
{
    (void)st;
    agv_encoder_config_t c = cfg(16, 1, 0.0f);
    /* 2 pi / 98304 = 6.391586e-5 rad; float rounding only (1e-7 relative). */
    assert_near(agv_encoder_rad_per_count(&c), 6.3915863e-5, 1e-11);
    c.counts_per_motor_rev = 2000u;
    c.gear_ratio = 3.7f;
    assert_near(agv_encoder_rad_per_count(&c), 2.0 * PI_D / 7400.0, 1e-10);
}

static void test_first_sample_primes(void **st)
{
    (void)st;
    agv_encoder_config_t c = cfg(16, 1, 0.0f);
    agv_encoder_state_t s;
    agv_encoder_reset(&s);
    /* Any first value (here far from 0) is only the reference. */
    assert_true(agv_encoder_update(&s, &c, 0xABCDu, DT_S) == 0.0f);
    assert_true(s.primed);
    assert_int_equal(s.count_acc, 0);
    /* The next delta is measured from it: +5 counts in 1 ms. */
    assert_near(agv_encoder_update(&s, &c, 0xABCDu + 5u, DT_S), 5.0 * RPC_D / 0.001, 1e-6);
    assert_int_equal(s.count_acc, 5);
}

/* Plain difference (bandwidth 0): speed = delta * rad_per_count / dt. */
static double plain_speed(uint8_t bits, int8_t dir, uint32_t a, uint32_t b)
{
    agv_encoder_config_t c = cfg(bits, dir, 0.0f);
    agv_encoder_state_t s;
    agv_encoder_reset(&s);
    (void)agv_encoder_update(&s, &c, a, DT_S);
    return (double)agv_encoder_update(&s, &c, b, DT_S);
}

static void test_wrap_16bit(void **st)
{
    (void)st;
    const double w32 = 32.0 * RPC_D / 0.001; /* 32 counts in 1 ms = 2.045 rad/s */
    /* Tolerance: float rounding of rpc and /dt, 1e-6 relative. */
    assert_near(plain_speed(16, 1, 0xFFF0u, 0x0010u), w32, 1e-6 * w32);  /* forward over 0 */
    assert_near(plain_speed(16, 1, 0x0010u, 0xFFF0u), -w32, 1e-6 * w32); /* backward over 0 */
    assert_near(plain_speed(16, -1, 0xFFF0u, 0x0010u), -w32, 1e-6 * w32);
    assert_near(plain_speed(16, -1, 0x0010u, 0xFFF0u), w32, 1e-6 * w32);
    /* Upper bits of a 16-bit timer register are ignored. */
    assert_near(plain_speed(16, 1, 0xDEADFFF0u, 0x12340010u), w32, 1e-6 * w32);
    /* Largest unambiguous step: +32767 counts; half a range reads negative. */
    const double wmax = 32767.0 * RPC_D / 0.001;
    assert_near(plain_speed(16, 1, 0x0000u, 0x7FFFu), wmax, 1e-6 * wmax);
    assert_near(plain_speed(16, 1, 0x0000u, 0x8000u), -32768.0 * RPC_D / 0.001, 1e-6 * wmax);
    assert_near(plain_speed(16, 1, 0x8000u, 0x0000u), -32768.0 * RPC_D / 0.001, 1e-6 * wmax);
}

static void test_wrap_32bit(void **st)
{
    (void)st;
    const double w32 = 32.0 * RPC_D / 0.001;
    assert_near(plain_speed(32, 1, 0xFFFFFFF0u, 0x00000010u), w32, 1e-6 * w32);
    assert_near(plain_speed(32, 1, 0x00000010u, 0xFFFFFFF0u), -w32, 1e-6 * w32);
    assert_near(plain_speed(32, -1, 0xFFFFFFF0u, 0x00000010u), -w32, 1e-6 * w32);
    assert_near(plain_speed(32, 1, 0xFFFFFFFFu, 0x00000000u), 1.0 * RPC_D / 0.001, 1e-6);
    /* A 16-bit-sized step is no wrap for a 32-bit counter. */
    assert_near(plain_speed(32, 1, 0x0000FFF0u, 0x00010010u), w32, 1e-6 * w32);
    /* Extremes: +-(2^31 - 1) either direction; exactly half a range reads
     * -2^31, and negating it by direction -1 is -2^31 again modulo 2^32
     * (no signed overflow: UBSan runs this too). */
    const double big = 2147483647.0 * RPC_D / 0.001;
    const double half = 2147483648.0 * RPC_D / 0.001;
    assert_near(plain_speed(32, 1, 0u, 0x7FFFFFFFu), big, 1e-6 * big);
    assert_near(plain_speed(32, -1, 0u, 0x80000001u), big, 1e-6 * big);
    assert_near(plain_speed(32, 1, 0u, 0x80000000u), -half, 1e-6 * big);
    assert_near(plain_speed(32, -1, 0u, 0x80000000u), -half, 1e-6 * big);
}

static void test_bad_dt_keeps_sample(void **st)
{
    (void)st;
    agv_encoder_config_t c = cfg(16, 1, 0.0f);
    agv_encoder_state_t s;
    agv_encoder_reset(&s);
    (void)agv_encoder_update(&s, &c, 100u, DT_S);
    const float v = agv_encoder_update(&s, &c, 110u, DT_S); /* 10 counts / ms */
    assert_near(v, 10.0 * RPC_D / 0.001, 1e-6);
    /* Unusable dt: no update, last speed returned, sample not consumed. */
    const float bad_dt[] = {0.0f, -0.001f, NAN, INFINITY, -INFINITY};
    for (unsigned k = 0; k < sizeof bad_dt / sizeof bad_dt[0]; ++k) {
        assert_true(agv_encoder_update(&s, &c, 120u, bad_dt[k]) == v);
        assert_int_equal(s.count_acc, 10);
        assert_int_equal(s.last_raw, 110u);
    }
    /* Next good tick sees all 20 counts over its 2 ms: same speed. */
    assert_near(agv_encoder_update(&s, &c, 130u, 0.002f), 10.0 * RPC_D / 0.001, 1e-6);
    assert_int_equal(s.count_acc, 30);
}

/* Drives the encoder with analytic counts floor(w t / rpc) (w >= 0) or
 * ceil for w < 0, returns speeds in out[0..n-1] (rad/s). */
static void run_constant_speed(agv_encoder_config_t *c, double w_rad_s, unsigned n,
                               uint32_t raw0, float *out)
{
    agv_encoder_state_t s;
    agv_encoder_reset(&s);
    (void)agv_encoder_update(&s, c, raw0, DT_S);
    for (unsigned k = 1; k <= n; ++k) {
        const double t = (double)k * 0.001;
        const double exact = w_rad_s * t / RPC_D;
        /* 1e-9 count guards exact-integer cases against double rounding
         * (37 k (1 - 1e-16) must not floor to 37 k - 1). */
        const int64_t counts =
            (int64_t)(w_rad_s >= 0.0 ? floor(exact + 1e-9) : ceil(exact - 1e-9));
        const uint32_t raw = raw0 + (uint32_t)(c->direction * counts);
        out[k - 1] = agv_encoder_update(&s, c, raw, DT_S);
    }
}

static float g_buf[20000];

static void test_observer_converges_exact(void **st)
{
    (void)st;
    /* 37 counts per tick exactly: the counter is an exact ramp, so a type-2
     * loop must converge to exactly 37000 counts/s (2.3649 rad/s). */
    agv_encoder_config_t c = cfg(16, 1, 50.0f);
    const double w = 37000.0 * RPC_D;
    run_constant_speed(&c, w, 2000, 0xFF00u, g_buf);
    /* Settling time to 1 % from rest (critically damped, bw = 50 rad/s:
     * analytic continuous response 1 - (1 + bw t) e^{-bw t} reaches 0.99 at
     * bw t = 6.64, i.e. 0.133 s). Allow +-2 ticks for discretisation. */
    unsigned settle = 0;
    for (unsigned k = 0; k < 2000; ++k) {
        if (fabs((double)g_buf[k] - w) > 0.01 * w) {
            settle = k + 1;
        }
    }
    print_message("observer bw 50: 1%% settling after %u ticks (analytic 133 ms)\n", settle);
    assert_in_range(settle, 131, 136);
    /* After 2 s (100 time constants): float rounding only (1e-6 relative). */
    assert_near(g_buf[1999], w, 1e-6 * w);

    /* Same backwards, direction -1, across 16-bit wraps. */
    c = cfg(16, -1, 50.0f);
    run_constant_speed(&c, -w, 2000, 0x0100u, g_buf);
    assert_near(g_buf[1999], -w, 1e-6 * w);
}

static void test_observer_fractional_speed(void **st)
{
    (void)st;
    /* 5 rad/s = 78233.4 counts/s: 78.23 counts per tick, so the counter
     * carries a quantisation sawtooth of 0..1 count. */
    agv_encoder_config_t c = cfg(32, 1, 50.0f);
    const double w = 5.0;
    run_constant_speed(&c, w, 20000, 0xFFFFF000u, g_buf);
    double sum = 0.0;
    double dev = 0.0;
    for (unsigned k = 1000; k < 20000; ++k) { /* after 1 s (50 time constants) */
        sum += (double)g_buf[k];
        dev = fmax(dev, fabs((double)g_buf[k] - w));
    }
    const double mean = sum / 19000.0;
    /* Mean: no lag at constant speed; residual is the 0.5-count window edge
     * effect over 19 s (< 1e-4 relative). Ripple: bounded by bw/e counts/s
     * (see test_low_speed), 18.4 counts/s = 1.18e-3 rad/s. */
    print_message("5 rad/s: mean err %.3g rad/s, max dev %.3g rad/s\n", mean - w, dev);
    assert_near(mean, w, 1e-4 * w);
    assert_true(dev <= 50.0 / exp(1.0) * RPC_D);
}

static void test_zero_speed_exact(void **st)
{
    (void)st;
    agv_encoder_config_t c = cfg(16, 1, 50.0f);
    agv_encoder_state_t s;
    agv_encoder_reset(&s);
    (void)agv_encoder_update(&s, &c, 1234u, DT_S);
    for (unsigned k = 0; k < 1000; ++k) {
        assert_true(agv_encoder_update(&s, &c, 1234u, DT_S) == 0.0f);
    }
    /* Move at 2 rad/s for 0.5 s, then stop: the estimate must come back to
     * exactly 0.0f (not just decay towards it) and stay there. */
    uint32_t raw = 1234u;
    for (unsigned k = 0; k < 500; ++k) {
        raw += 31u;
        (void)agv_encoder_update(&s, &c, raw, DT_S);
    }
    unsigned zero_at = 0;
    float v = 1.0f;
    for (unsigned k = 0; k < 2000; ++k) {
        v = agv_encoder_update(&s, &c, raw, DT_S);
        if (v != 0.0f) {
            zero_at = k + 1;
        }
    }
    print_message("stop from 1.98 rad/s: exactly 0 after %u ticks\n", zero_at);
    assert_true(v == 0.0f);
    /* The 1e-3-count snap is reached within ~0.5 s at bw = 50 rad/s. */
    assert_true(zero_at < 600);
    assert_int_equal(s.pos_est_count, s.count_acc);
    assert_true(s.pos_est_frac == 0.0f);

    /* Plain difference is exactly 0 as soon as the counter stops. */
    c = cfg(16, 1, 0.0f);
    agv_encoder_reset(&s);
    (void)agv_encoder_update(&s, &c, 7u, DT_S);
    (void)agv_encoder_update(&s, &c, 70u, DT_S);
    assert_true(agv_encoder_update(&s, &c, 70u, DT_S) == 0.0f);
}

/*
 * 0.01 rad/s at the wheel = 156.45 counts/s: one count every 6.4 ticks.
 * The measured count is the true position minus a quantisation error in
 * [0, 1). The continuous loop's speed response to the measurement is
 * bw^2 s / (s + bw)^2, whose impulse response has L1 norm 2 bw / e and zero
 * DC gain, so a bounded error of peak-to-peak 1 count moves the speed by at
 * most bw / e counts/s about its mean. A 10 % margin covers the discrete loop.
 */
static void low_speed_case(float bw, double *mean_out, double *dev_out)
{
    agv_encoder_config_t c = cfg(16, 1, bw);
    const double w = 0.01;
    run_constant_speed(&c, w, 20000, 0u, g_buf);
    double sum = 0.0;
    double dev = 0.0;
    for (unsigned k = 2000; k < 20000; ++k) { /* settle 2 s */
        sum += (double)g_buf[k];
        dev = fmax(dev, fabs((double)g_buf[k] - w));
    }
    *mean_out = sum / 18000.0;
    *dev_out = dev;
    print_message("0.01 rad/s, bw %.0f: mean %.6f rad/s (%.3f %%), ripple +-%.3g rad/s "
                  "(%.1f %%), bound %.3g\n",
                  (double)bw, *mean_out, 100.0 * (*mean_out - w) / w, dev, 100.0 * dev / w,
                  1.1 * (double)bw / exp(1.0) * RPC_D);
    assert_near(*mean_out, w, 0.01 * w);
    assert_true(dev <= 1.1 * (double)bw / exp(1.0) * RPC_D);
}

static void test_low_speed(void **st)
{
    (void)st;
    double mean;
    double dev;
    low_speed_case(20.0f, &mean, &dev);
    low_speed_case(50.0f, &mean, &dev);
    low_speed_case(100.0f, &mean, &dev);
    /* The estimate never stops or reverses while counts keep arriving. */
    for (unsigned k = 2000; k < 20000; ++k) {
        assert_true(g_buf[k] > 0.0f);
    }
}

static void test_angle_one_revolution(void **st)
{
    (void)st;
    agv_encoder_config_t c = cfg(16, 1, 0.0f);
    agv_encoder_state_t s;
    agv_encoder_reset(&s);
    uint32_t raw = 0x1234u;
    (void)agv_encoder_update(&s, &c, raw, DT_S);
    /* 96 counts per tick: 1024 ticks = 98304 counts = one wheel revolution. */
    for (unsigned k = 1; k <= 1024u * 10u + 256u; ++k) {
        raw += 96u;
        (void)agv_encoder_update(&s, &c, raw, DT_S);
        if (k == 256u) {
            assert_near(s.angle_rad, PI_D / 2.0, 1e-6); /* quarter turn; float rounding */
        } else if (k == 512u) {
            assert_near(s.angle_rad, PI_D, 1e-6); /* half turn: +pi, not -pi */
        } else if (k == 768u) {
            assert_near(s.angle_rad, -PI_D / 2.0, 1e-6);
        } else if (k % 1024u == 0u) {
            assert_true(s.angle_rad == 0.0f); /* whole turns: exactly 0, no drift */
        }
    }
    assert_near(s.angle_rad, PI_D / 2.0, 1e-6);

    /* Backwards with direction -1 counts the same angle negatively. */
    c = cfg(16, -1, 0.0f);
    agv_encoder_reset(&s);
    raw = 0u;
    (void)agv_encoder_update(&s, &c, raw, DT_S);
    for (unsigned k = 0; k < 256u; ++k) {
        raw += 96u;
        (void)agv_encoder_update(&s, &c, raw, DT_S);
    }
    assert_near(s.angle_rad, -PI_D / 2.0, 1e-6);
}

/* A corrupted state whose angle and stored count agree but lie far beyond a
 * revolution (a count of INT32_MAX or 10^6 with its angle): the angle
 * restarts from the tick's own counts, as for any angle out of range, and
 * no arithmetic overflows on the next count (the UBSan build checks it). */
static void test_angle_corrupted_count(void **st)
{
    (void)st;
    const agv_encoder_config_t c = cfg(32, 1, 0.0f);
    const int32_t bad[] = {INT32_MAX, INT32_MIN + 1, 1000000, -1000000};
    for (size_t j = 0; j < sizeof bad / sizeof bad[0]; j++) {
        agv_encoder_state_t s;
        agv_encoder_reset(&s);
        (void)agv_encoder_update(&s, &c, 1000u, DT_S);
        s.angle_count = bad[j];
        s.angle_rad = (float)((double)bad[j] * RPC_D);
        (void)agv_encoder_update(&s, &c, 1003u, DT_S); /* 3 counts */
        assert_near(s.angle_rad, 3.0 * RPC_D, 1e-9);
        assert_int_equal(s.angle_count, 3);
        (void)agv_encoder_update(&s, &c, 1004u, DT_S);
        assert_near(s.angle_rad, 4.0 * RPC_D, 1e-9);
    }
}

static void test_angle_non_integer_ratio(void **st)
{
    (void)st;
    /* 2000 x 3.7 = 7400 counts per rev (the float ratio 3.7f makes it
     * 7400.0002): 20 revolutions in 3700 ticks of 40 counts. Rounding of a
     * float count within the revolution accumulates; 1e-4 rad after 3700
     * updates is the allowance (measured well below that). */
    agv_encoder_config_t c = cfg(32, 1, 0.0f);
    c.counts_per_motor_rev = 2000u;
    c.gear_ratio = 3.7f;
    agv_encoder_state_t s;
    agv_encoder_reset(&s);
    uint32_t raw = 0u;
    (void)agv_encoder_update(&s, &c, raw, DT_S);
    for (unsigned k = 1; k <= 3700u + 46u; ++k) {
        raw += 40u;
        (void)agv_encoder_update(&s, &c, raw, DT_S);
        if (k == 3700u) {
            assert_near(s.angle_rad, 0.0, 1e-4);
        }
    }
    /* 46 x 40 = 1840 counts past whole turns: 1840 / 7400 rev. */
    assert_near(s.angle_rad, 2.0 * PI_D * 1840.0 / 7400.0, 1e-4);
}

static void test_long_run_wraps(void **st)
{
    (void)st;
    /* 30000 counts per tick (30 M counts/s) on a 16-bit counter: every tick
     * wraps the counter, and after 75000 ticks 2.25e9 counts have passed,
     * so count_acc and the observer position wrap past INT32_MAX too. */
    agv_encoder_config_t c = cfg(16, 1, 50.0f);
    agv_encoder_state_t s;
    agv_encoder_reset(&s);
    uint32_t raw = 0u;
    (void)agv_encoder_update(&s, &c, raw, DT_S);
    const double w = 30000.0 * RPC_D / 0.001;
    int64_t total = 0;
    bool wrapped = false;
    float v = 0.0f;
    for (unsigned k = 1; k <= 75000u; ++k) {
        raw += 30000u;
        total += 30000;
        v = agv_encoder_update(&s, &c, raw, DT_S);
        if (s.count_acc < 0) {
            wrapped = true;
        }
        if (k > 2000u) {
            /* Float rounding of speed*dt (dt = 0.001f is not exact): 1e-6. */
            assert_near(v, w, 1e-6 * w);
        }
    }
    assert_true(wrapped);
    assert_true(total > (int64_t)INT32_MAX);
    /* count_acc is the total modulo 2^32. */
    assert_int_equal((uint32_t)s.count_acc, (uint32_t)(total & 0xFFFFFFFF));
    /* Observer position within a count of the counter (it tracks exactly). */
    const int64_t pos_err = (int64_t)(int32_t)((uint32_t)s.count_acc - (uint32_t)s.pos_est_count);
    assert_true(pos_err >= -1 && pos_err <= 1);
    /* Angle exact: total counts modulo one revolution (float rounding 1e-6). */
    assert_near(s.angle_rad, angle_of_counts(total), 1e-6);

    /* Start near INT32_MAX directly, at 0.01 rad/s-like slow counting with
     * the observer mid-flight: crossing the int32 boundary is seamless. */
    agv_encoder_reset(&s);
    (void)agv_encoder_update(&s, &c, 0u, DT_S);
    s.count_acc = INT32_MAX - 2000;
    s.pos_est_count = INT32_MAX - 2000;
    raw = 0u;
    for (unsigned k = 1; k <= 2000u; ++k) {
        raw += 3u; /* 3000 counts/s */
        v = agv_encoder_update(&s, &c, raw, DT_S);
    }
    assert_true(s.count_acc < 0); /* crossed */
    assert_near(v, 3000.0 * RPC_D, 1e-5 * 3000.0 * RPC_D);
}

static void test_dt_jitter_and_late_tick(void **st)
{
    (void)st;
    /* Tick period jittering over 0.2..20 ms (bw dt up to 1) at 10000
     * counts/s: the discrete poles stay at e^{-bw dt} for every dt, so the
     * loop stays critically damped; after 2 s every sample is within the
     * quantisation ripple bound bw/e counts/s of the true speed. */
    agv_encoder_config_t c = cfg(32, 1, 50.0f);
    agv_encoder_state_t s;
    agv_encoder_reset(&s);
    (void)agv_encoder_update(&s, &c, 0u, DT_S);
    uint32_t lcg = 12345u;
    double t = 0.0;
    const double w_counts = 10000.0;
    for (unsigned k = 0; k < 3000u; ++k) {
        lcg = lcg * 1664525u + 1013904223u;
        const float dt = 0.0002f + 0.0198f * (float)(lcg >> 8) / 16777216.0f;
        t += (double)dt;
        const uint32_t raw = (uint32_t)floor(w_counts * t + 1e-9);
        const float v = agv_encoder_update(&s, &c, raw, dt);
        if (t > 2.0) {
            assert_true(fabs((double)v - w_counts * RPC_D) <= 50.0 / exp(1.0) * RPC_D);
        }
    }
    /* A tick 1 s late: bw dt = 50 is beyond the observer's range, so the
     * result is exactly the plain difference over that second. */
    const uint32_t raw = s.last_raw + 12345u;
    assert_near(agv_encoder_update(&s, &c, raw, 1.0f), 12345.0 * RPC_D, 1e-6);
    assert_int_equal(s.pos_est_count, s.count_acc);
}

/* agv_encoder_config_prepare: the observer gains of the nominal tick, from
 * their definition alpha = 1 - p^2, beta = (1 - p)^2 / dt, p = e^{-bw dt},
 * evaluated in double. Tolerance 1e-6 relative: expm1f is within an ulp or
 * two, the square and the quotient add a few float roundings (6e-8 each). */
static void test_prepare_gains(void **st)
{
    (void)st;
    agv_encoder_config_t c = cfg(16, 1, 50.0f);
    assert_int_equal(agv_encoder_config_prepare(&c, DT_S), 0);
    assert_true(c.prepared_dt_s == DT_S);
    assert_true(c.prepared_bw_rad_s == 50.0f);
    const double u = 50.0 * (double)DT_S;
    const double one_minus_p = 1.0 - exp(-u);
    assert_near(c.obs_alpha, 1.0 - exp(-2.0 * u), 1e-6 * (1.0 - exp(-2.0 * u)));
    const double beta = one_minus_p * one_minus_p / (double)DT_S;
    assert_near(c.obs_beta_per_s, beta, 1e-6 * beta);

    /* No observer, a deadbeat one (bw dt >= 20) or no usable tick: nothing
     * to precompute, still a valid configuration. */
    c = cfg(16, 1, 0.0f);
    assert_int_equal(agv_encoder_config_prepare(&c, DT_S), 0);
    assert_true(c.prepared_dt_s == 0.0f);
    c = cfg(16, 1, 25000.0f);
    assert_int_equal(agv_encoder_config_prepare(&c, DT_S), 0);
    assert_true(c.prepared_dt_s == 0.0f);
    c = cfg(16, 1, 50.0f);
    assert_int_equal(agv_encoder_config_prepare(&c, 0.0f), 0);
    assert_true(c.prepared_dt_s == 0.0f);
    assert_int_equal(agv_encoder_config_prepare(&c, NAN), 0);
    assert_true(c.prepared_dt_s == 0.0f);

    /* an invalid configuration is refused and its derived fields kept */
    c = cfg(12, 1, 50.0f);
    c.prepared_dt_s = 0.5f;
    assert_int_equal(agv_encoder_config_prepare(&c, DT_S), -EINVAL);
    assert_true(c.prepared_dt_s == 0.5f);
    assert_int_equal(agv_encoder_config_prepare(NULL, DT_S), -EINVAL);
}

/* The precomputed gains are a cache: a prepared configuration and one
 * filled by hand (derived fields 0, gains computed on every update) give
 * bit-identical speeds and states, at the nominal tick, at other ticks
 * (late, early), and after the bandwidth was changed by hand without a new
 * prepare (the stale gains must not be used). */
static void test_prepared_equals_computed(void **st)
{
    (void)st;
    agv_encoder_config_t prepared = cfg(16, -1, 50.0f);
    assert_int_equal(agv_encoder_config_prepare(&prepared, DT_S), 0);
    agv_encoder_config_t by_hand = cfg(16, -1, 50.0f);
    agv_encoder_state_t a;
    agv_encoder_state_t b;
    agv_encoder_reset(&a);
    agv_encoder_reset(&b);
    double pos = 1000.0;
    for (int k = 0; k < 3000; k++) {
        if (k == 2000) {
            prepared.observer_bandwidth_rad_s = 80.0f;
            by_hand.observer_bandwidth_rad_s = 80.0f;
        }
        const float dt = (k % 7 == 3) ? 0.0013f : ((k % 11 == 5) ? 0.0005f : DT_S);
        const double w = (k / 400) % 2 ? 3.0 : -7.5; /* rad/s, steps every 0.4 s */
        pos += w * (double)dt / RPC_D;
        const uint32_t raw = (uint32_t)(int64_t)floor(pos);
        const float wa = agv_encoder_update(&a, &prepared, raw, dt);
        const float wb = agv_encoder_update(&b, &by_hand, raw, dt);
        assert_true(wa == wb);
        assert_true(a.pos_est_count == b.pos_est_count);
        assert_true(a.pos_est_frac == b.pos_est_frac);
        assert_true(a.speed_est_counts_s == b.speed_est_counts_s);
        assert_true(a.angle_rad == b.angle_rad);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_config_check),
        cmocka_unit_test(test_rad_per_count),
        cmocka_unit_test(test_first_sample_primes),
        cmocka_unit_test(test_wrap_16bit),
        cmocka_unit_test(test_wrap_32bit),
        cmocka_unit_test(test_bad_dt_keeps_sample),
        cmocka_unit_test(test_observer_converges_exact),
        cmocka_unit_test(test_observer_fractional_speed),
        cmocka_unit_test(test_zero_speed_exact),
        cmocka_unit_test(test_low_speed),
        cmocka_unit_test(test_angle_one_revolution),
        cmocka_unit_test(test_angle_corrupted_count),
        cmocka_unit_test(test_angle_non_integer_ratio),
        cmocka_unit_test(test_long_run_wraps),
        cmocka_unit_test(test_dt_jitter_and_late_tick),
        cmocka_unit_test(test_prepare_gains),
        cmocka_unit_test(test_prepared_equals_computed),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
