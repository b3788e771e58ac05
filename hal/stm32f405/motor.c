/*
 * Bridges and encoders.
 *
 * Each brushed motor has an H-bridge driver with an IN1/IN2 interface
 * (truth table: 00 all off = coast, 11 both low sides on = brake, 10 / 01
 * drive). TIM1 (wheels 1, 2) and TIM8 (wheels 3, 4) make 20 kHz
 * centre-aligned PWM on all four channels; TIM8 is started by TIM1's enable
 * so both run in phase. Sign-magnitude with slow decay: for duty d >= 0, IN1
 * stays high and IN2 is high for (1 - d) of the period (drive/brake); d < 0
 * mirrors it. The average bridge voltage is d * Vsupply.
 *
 * Compare registers are preloaded and take effect at the update event, which
 * the repetition counter (RCR = 1, loaded before the start) places at the
 * counter peak only. The peak is also TIM1 TRGO, which triggers the current
 * sampling (analog.c) in the middle of the drive phase.
 *
 * The e-stop chain drives both break inputs (active high): a break clears
 * MOE in hardware, the pins fall to their idle level (low: coast), and stay
 * there until hal_motor_output() asks for drive or brake with the e-stop
 * released.
 *
 * Encoders: TIM2 (32 bit), TIM3, TIM4 (16 bit), TIM5 (32 bit) in encoder
 * mode 3 (x4), input filter 8 samples.
 */
#include <math.h>

#include "hal_internal.h"

static const uint32_t k_pwm_tim[2] = {TIM1_BASE, TIM8_BASE};
static const uint32_t k_enc_tim[AGV_WHEEL_COUNT] = {TIM2_BASE, TIM3_BASE, TIM4_BASE, TIM5_BASE};
static const int8_t k_motor_pol[AGV_WHEEL_COUNT] = BOARD_MOTOR_POLARITY;
static const int8_t k_enc_pol[AGV_WHEEL_COUNT] = BOARD_ENCODER_POLARITY;

static uint32_t s_arr;        /* PWM half period in timer counts */
static bool s_motor_ready;
static agv_bridge_mode_t s_last_mode = AGV_BRIDGE_COAST;

/* Compare values for one wheel: IN1 on the odd channel, IN2 on the even. */
typedef struct {
    uint32_t in1;
    uint32_t in2;
} ccr_pair_t;

static void pwm_timer_setup(uint32_t t)
{
    TIM_CR1(t) = TIM_CR1_CMS_CENTER1 | TIM_CR1_ARPE;
    TIM_PSC(t) = 0u;
    TIM_ARR(t) = s_arr;
    TIM_RCR(t) = 1u; /* one update per period, at the peak (RM0090: RCR written before start) */
    TIM_CCMR1(t) = TIM_CCMR_OC1M_PWM1 | TIM_CCMR_OC1PE | TIM_CCMR_OC2M_PWM1 | TIM_CCMR_OC2PE;
    TIM_CCMR2(t) = TIM_CCMR_OC1M_PWM1 | TIM_CCMR_OC1PE | TIM_CCMR_OC2M_PWM1 | TIM_CCMR_OC2PE;
    for (uint32_t ch = 1u; ch <= 4u; ch++) {
        TIM_CCR(t, ch) = 0u; /* inactive: all IN low */
    }
    TIM_CCER(t) = TIM_CCER_CC1E | TIM_CCER_CC2E | TIM_CCER_CC3E | TIM_CCER_CC4E;
    /* Idle level low (OISx = 0 in CR2), break active high, locked. */
    TIM_BDTR(t) = TIM_BDTR_OSSI | TIM_BDTR_OSSR | TIM_BDTR_BKE | TIM_BDTR_BKP |
                  TIM_BDTR_MOE | TIM_BDTR_LOCK_1;
    TIM_EGR(t) = TIM_EGR_UG; /* load ARR, RCR and the zero compares */
}

void motor_init(void)
{
    /* Drivers asleep while the timers are set up; the board pull-downs hold
     * every IN low until the pins switch to the timers. */
    gpio_write(PIN_DRV_EN, false);
    gpio_config(PIN_DRV_EN, GPIO_MODE_OUT, GPIO_PULL_NONE, 0u);
    gpio_config(PIN_DRV_NFAULT, GPIO_MODE_IN, GPIO_PULL_UP, 0u);

    RCC_APB2ENR |= RCC_APB2ENR_TIM1EN | RCC_APB2ENR_TIM8EN;
    (void)RCC_APB2ENR;
    DBGMCU_APB2_FZ |= DBGMCU_APB2_FZ_TIM1 | DBGMCU_APB2_FZ_TIM8; /* halted: outputs off */

    s_arr = g_clk.tim_apb2_hz / (2u * BOARD_PWM_HZ);
    pwm_timer_setup(TIM1_BASE);
    pwm_timer_setup(TIM8_BASE);
    TIM_CR2(TIM1_BASE) = TIM_CR2_MMS_ENABLE;
    TIM_SMCR(TIM8_BASE) = TIM_SMCR_TS_ITR0 | TIM_SMCR_SMS_TRIGGER;

    gpio_config(PIN_M1_IN1, GPIO_MODE_AF, GPIO_PULL_DOWN, AF_TIM1);
    gpio_config(PIN_M1_IN2, GPIO_MODE_AF, GPIO_PULL_DOWN, AF_TIM1);
    gpio_config(PIN_M2_IN1, GPIO_MODE_AF, GPIO_PULL_DOWN, AF_TIM1);
    gpio_config(PIN_M2_IN2, GPIO_MODE_AF, GPIO_PULL_DOWN, AF_TIM1);
    gpio_config(PIN_M3_IN1, GPIO_MODE_AF, GPIO_PULL_DOWN, AF_TIM8);
    gpio_config(PIN_M3_IN2, GPIO_MODE_AF, GPIO_PULL_DOWN, AF_TIM8);
    gpio_config(PIN_M4_IN1, GPIO_MODE_AF, GPIO_PULL_DOWN, AF_TIM8);
    gpio_config(PIN_M4_IN2, GPIO_MODE_AF, GPIO_PULL_DOWN, AF_TIM8);
    gpio_config(PIN_ESTOP_BK1, GPIO_MODE_AF, GPIO_PULL_UP, AF_TIM1);
    gpio_config(PIN_ESTOP_BK8, GPIO_MODE_AF, GPIO_PULL_UP, AF_TIM8);

    /* TIM1's enable starts TIM8 (same count within a few timer clocks); then
     * TRGO becomes the update event for the ADC. */
    TIM_CR1(TIM1_BASE) |= TIM_CR1_CEN;
    TIM_CR2(TIM1_BASE) = TIM_CR2_MMS_UPDATE;

    gpio_write(PIN_DRV_EN, true);
    s_motor_ready = true;
}

static ccr_pair_t wheel_ccr(agv_bridge_mode_t mode, float duty)
{
    const uint32_t full = s_arr + 1u; /* CCR > ARR: output held active */
    ccr_pair_t c = {0u, 0u};
    if (mode == AGV_BRIDGE_BRAKE) {
        c.in1 = full;
        c.in2 = full;
    } else if (mode == AGV_BRIDGE_DRIVE) {
        float d = duty;
        if (isnan(d) != 0) {
            d = 0.0f; /* NaN: zero volts (both low sides on) */
        }
        d = fminf(fmaxf(d, -1.0f), 1.0f);
        /* The other input is high for (1 - |d|) of the period. */
        uint32_t low_side = (uint32_t)((1.0f - fabsf(d)) * (float)s_arr + 0.5f);
        if (low_side >= s_arr) {
            low_side = full; /* d = 0: a true brake, not a one-count drive pulse at the peak */
        }
        if (d >= 0.0f) {
            c.in1 = full;
            c.in2 = low_side;
        } else {
            c.in1 = low_side;
            c.in2 = full;
        }
    } else {
        /* AGV_BRIDGE_COAST: both inputs low */
    }
    return c;
}

void hal_motor_output(agv_bridge_mode_t requested, const float duty[AGV_WHEEL_COUNT])
{
    if (!s_motor_ready) {
        return;
    }
    const agv_bridge_mode_t mode = (requested == AGV_BRIDGE_BRAKE || requested == AGV_BRIDGE_DRIVE)
                                       ? requested
                                       : AGV_BRIDGE_COAST; /* unknown modes coast */
    s_last_mode = mode;
    ccr_pair_t c[AGV_WHEEL_COUNT];
    for (unsigned i = 0u; i < AGV_WHEEL_COUNT; i++) {
        float d = (duty != NULL) ? duty[i] * (float)k_motor_pol[i] : 0.0f;
        c[i] = wheel_ccr(mode, d);
    }

    /* All eight compares must land before the same update event (the
     * counter peak). Writing them takes well under 1 us; if the counter is
     * within the guard band below the peak, wait until it has passed
     * (bounded: the band is 2 us). */
    const uint32_t guard = g_clk.tim_apb2_hz / 500000u; /* 2 us in counts */
    for (uint32_t i = 0u; i < 4096u; i++) {
        bool up = (TIM_CR1(TIM1_BASE) & TIM_CR1_DIR) == 0u;
        if (!(up && TIM_CNT(TIM1_BASE) + guard >= s_arr)) {
            break;
        }
    }
    uint32_t pm = irq_save();
    TIM_CCR(TIM1_BASE, 1u) = c[0].in1;
    TIM_CCR(TIM1_BASE, 2u) = c[0].in2;
    TIM_CCR(TIM1_BASE, 3u) = c[1].in1;
    TIM_CCR(TIM1_BASE, 4u) = c[1].in2;
    TIM_CCR(TIM8_BASE, 1u) = c[2].in1;
    TIM_CCR(TIM8_BASE, 2u) = c[2].in2;
    TIM_CCR(TIM8_BASE, 3u) = c[3].in1;
    TIM_CCR(TIM8_BASE, 4u) = c[3].in2;
    if (mode != AGV_BRIDGE_COAST) {
        /* Re-arm after an e-stop; has no effect while a break is active. */
        for (unsigned k = 0u; k < 2u; k++) {
            TIM_BDTR(k_pwm_tim[k]) |= TIM_BDTR_MOE;
        }
    }
    irq_restore(pm);
}

agv_bridge_mode_t motor_last_mode(void)
{
    return s_last_mode;
}

void motor_safe_off(void)
{
    s_last_mode = AGV_BRIDGE_COAST;
    for (unsigned k = 0u; k < 2u; k++) {
        for (uint32_t ch = 1u; ch <= 4u; ch++) {
            TIM_CCR(k_pwm_tim[k], ch) = 0u;
        }
        /* Outputs to idle (low) at once, not at the next update. */
        TIM_BDTR(k_pwm_tim[k]) &= ~TIM_BDTR_MOE;
    }
}

/* ---- encoders ------------------------------------------------------------------ */

void encoder_init(void)
{
    RCC_APB1ENR |= RCC_APB1ENR_TIM2EN | RCC_APB1ENR_TIM3EN | RCC_APB1ENR_TIM4EN |
                   RCC_APB1ENR_TIM5EN;
    (void)RCC_APB1ENR;
    gpio_config(PIN_ENC1_A, GPIO_MODE_AF, GPIO_PULL_UP, AF_TIM2);
    gpio_config(PIN_ENC1_B, GPIO_MODE_AF, GPIO_PULL_UP, AF_TIM2);
    gpio_config(PIN_ENC2_A, GPIO_MODE_AF, GPIO_PULL_UP, AF_TIM3_4_5);
    gpio_config(PIN_ENC2_B, GPIO_MODE_AF, GPIO_PULL_UP, AF_TIM3_4_5);
    gpio_config(PIN_ENC3_A, GPIO_MODE_AF, GPIO_PULL_UP, AF_TIM3_4_5);
    gpio_config(PIN_ENC3_B, GPIO_MODE_AF, GPIO_PULL_UP, AF_TIM3_4_5);
    gpio_config(PIN_ENC4_A, GPIO_MODE_AF, GPIO_PULL_UP, AF_TIM3_4_5);
    gpio_config(PIN_ENC4_B, GPIO_MODE_AF, GPIO_PULL_UP, AF_TIM3_4_5);

    for (unsigned i = 0u; i < AGV_WHEEL_COUNT; i++) {
        uint32_t t = k_enc_tim[i];
        bool wide = (t == TIM2_BASE || t == TIM5_BASE);
        TIM_CR1(t) = 0u;
        TIM_SMCR(t) = TIM_SMCR_SMS_ENC3;
        /* Filter 0b0011: f_CK_INT, N = 8 (about 95 ns at 84 MHz). */
        TIM_CCMR1(t) = TIM_CCMR_CC1S_TI1 | TIM_CCMR_CC2S_TI2 | (3u << TIM_CCMR_IC1F_Pos) |
                       (3u << TIM_CCMR_IC2F_Pos);
        /* Inverting TI1 reverses the count direction. */
        TIM_CCER(t) = (k_enc_pol[i] < 0) ? TIM_CCER_CC1P : 0u;
        TIM_ARR(t) = wide ? 0xFFFFFFFFu : 0xFFFFu;
        TIM_CNT(t) = 0u;
        TIM_CR1(t) = TIM_CR1_CEN;
    }
}

void hal_encoder_read(uint32_t counts[AGV_WHEEL_COUNT])
{
    for (unsigned i = 0u; i < AGV_WHEEL_COUNT; i++) {
        uint32_t t = k_enc_tim[i];
        bool wide = (t == TIM2_BASE || t == TIM5_BASE);
        counts[i] = wide ? TIM_CNT(t) : (TIM_CNT(t) & 0xFFFFu);
    }
}
