/*
 * Motor currents and supply voltage.
 *
 * ADC1 and ADC2 run independently, both triggered by TIM1 TRGO (the update
 * at the PWM counter peak, the middle of the drive phase). Injected
 * sequences: ADC1 = I1 (IN10), I3 (IN12), VSUP (IN14); ADC2 = I2 (IN11),
 * I4 (IN13). ADC clock PCLK2 / 4 = 21 MHz; 15 cycles sampling for the shunt
 * amplifiers (low impedance), 56 for the divider. ADC1 takes 27 + 27 + 68 =
 * 122 ADC cycles = 5.8 us, well inside the 50 us PWM period.
 *
 * The JEOC interrupt (20 kHz) adds every sample to an accumulator;
 * hal_analog_read() takes the mean since the previous read, i.e. over one
 * control period, which also filters the PWM ripple the samples alias.
 *
 * Scaling: I = (mean - offset) * 3.3 V / 4096 / (1 mOhm * 50 V/V)
 * = 16.11 mA per count; offset nominally 2048, calibrated at boot from the
 * first 64 samples with the bridges coasting. V = mean * 3.3 / 4096 * 10.1
 * = 8.14 mV per count.
 */
#include <errno.h>
#include <math.h>

#include "hal_internal.h"

#define CAL_SAMPLES 64u
#define CAL_TIMEOUT_US 20000u
#define ACC_LIMIT 65536u /* halve the accumulator beyond this (no overflow) */

static const int8_t k_motor_pol[AGV_WHEEL_COUNT] = BOARD_MOTOR_POLARITY;
static const float k_amp_per_count =
    BOARD_VDDA_V / BOARD_ADC_FULL_SCALE / (BOARD_SHUNT_OHM * BOARD_ISNS_GAIN);
static const float k_volt_per_count = BOARD_VDDA_V / BOARD_ADC_FULL_SCALE * BOARD_VSUP_DIVIDER;

typedef struct {
    uint32_t sum[AGV_WHEEL_COUNT];
    uint32_t vsum;
    uint32_t n;
} acc_t;

/* Shared with the ADC interrupt: main context touches it only with
 * interrupts masked (copy and clear), so no further ordering is needed. */
static acc_t s_acc;
static uint32_t s_cal_sum[AGV_WHEEL_COUNT];
static uint32_t s_cal_n;
static volatile uint32_t s_cal_done;
static volatile uint32_t s_seq_errors; /* ADC2 had not finished when ADC1 had */
static float s_offset[AGV_WHEEL_COUNT] = {
    BOARD_ISNS_OFFSET_RAW, BOARD_ISNS_OFFSET_RAW, BOARD_ISNS_OFFSET_RAW, BOARD_ISNS_OFFSET_RAW,
};

void ADC_IRQHandler(void);

void ADC_IRQHandler(void)
{
    if ((ADC_SR(ADC1_BASE) & ADC_SR_JEOC) == 0u) {
        /* Nothing of ours: clear everything so a stray flag cannot storm. */
        ADC_SR(ADC1_BASE) = 0u;
        ADC_SR(ADC2_BASE) = 0u;
        return;
    }
    uint32_t raw[AGV_WHEEL_COUNT];
    raw[0] = ADC_JDR(ADC1_BASE, 1u);
    raw[2] = ADC_JDR(ADC1_BASE, 2u);
    uint32_t rv = ADC_JDR(ADC1_BASE, 3u);
    raw[1] = ADC_JDR(ADC2_BASE, 1u);
    raw[3] = ADC_JDR(ADC2_BASE, 2u);
    bool adc2_done = (ADC_SR(ADC2_BASE) & ADC_SR_JEOC) != 0u;
    ADC_SR(ADC1_BASE) = ~ADC_SR_JEOC;
    ADC_SR(ADC2_BASE) = ~ADC_SR_JEOC;
    if (!adc2_done) {
        s_seq_errors++;
        return;
    }

    if (s_acc.n >= ACC_LIMIT) {
        for (unsigned i = 0u; i < AGV_WHEEL_COUNT; i++) {
            s_acc.sum[i] >>= 1;
        }
        s_acc.vsum >>= 1;
        s_acc.n >>= 1;
    }
    for (unsigned i = 0u; i < AGV_WHEEL_COUNT; i++) {
        s_acc.sum[i] += raw[i];
    }
    s_acc.vsum += rv;
    s_acc.n++;

    if (s_cal_done == 0u) {
        for (unsigned i = 0u; i < AGV_WHEEL_COUNT; i++) {
            s_cal_sum[i] += raw[i];
        }
        if (++s_cal_n >= CAL_SAMPLES) {
            s_cal_done = 1u;
        }
    }
}

static void adc_setup(uint32_t adc, uint32_t jsqr, bool irq)
{
    ADC_CR2(adc) = 0u;
    ADC_CR1(adc) = ADC_CR1_SCAN | (irq ? ADC_CR1_JEOCIE : 0u);
    /* SMPR1 holds channels 10..18, 3 bits each from bit 0. */
    ADC_SMPR1(adc) = (ADC_SMP_15 << (3u * (ADC_CH_ISNS1 - 10u))) |
                     (ADC_SMP_15 << (3u * (ADC_CH_ISNS2 - 10u))) |
                     (ADC_SMP_15 << (3u * (ADC_CH_ISNS3 - 10u))) |
                     (ADC_SMP_15 << (3u * (ADC_CH_ISNS4 - 10u))) |
                     (ADC_SMP_56 << (3u * (ADC_CH_VSUP - 10u)));
    ADC_JSQR(adc) = jsqr;
    ADC_SR(adc) = 0u;
    ADC_CR2(adc) = ADC_CR2_ADON | ADC_CR2_JEXTSEL_TIM1_TRGO | ADC_CR2_JEXTEN_RISING;
}

void analog_init(void)
{
    RCC_APB2ENR |= RCC_APB2ENR_ADC1EN | RCC_APB2ENR_ADC2EN;
    (void)RCC_APB2ENR;
    gpio_config(PIN_ISNS1, GPIO_MODE_AN, GPIO_PULL_NONE, 0u);
    gpio_config(PIN_ISNS2, GPIO_MODE_AN, GPIO_PULL_NONE, 0u);
    gpio_config(PIN_ISNS3, GPIO_MODE_AN, GPIO_PULL_NONE, 0u);
    gpio_config(PIN_ISNS4, GPIO_MODE_AN, GPIO_PULL_NONE, 0u);
    gpio_config(PIN_VSUP, GPIO_MODE_AN, GPIO_PULL_NONE, 0u);
    ADC_CCR = ADC_CCR_ADCPRE_DIV4;

    /* With fewer than 4 injected conversions the sequence ends at JSQ4;
     * results land in JDR1.. in conversion order. */
    adc_setup(ADC1_BASE,
              (2u << ADC_JSQR_JL_Pos) | (ADC_CH_ISNS1 << ADC_JSQR_JSQ2_Pos) |
                  (ADC_CH_ISNS3 << ADC_JSQR_JSQ3_Pos) | (ADC_CH_VSUP << ADC_JSQR_JSQ4_Pos),
              true);
    adc_setup(ADC2_BASE,
              (1u << ADC_JSQR_JL_Pos) | (ADC_CH_ISNS2 << ADC_JSQR_JSQ3_Pos) |
                  (ADC_CH_ISNS4 << ADC_JSQR_JSQ4_Pos),
              false);
    hal_delay_us(10u); /* ADC stabilisation after ADON (3 us) */
    nvic_enable(IRQ_ADC, PRIO_ADC);
}

int analog_calibrate(void)
{
    if (!hal_poll_reg(&s_cal_done, 1u, 1u, CAL_TIMEOUT_US)) {
        return -EIO; /* no conversions: trigger or converter dead */
    }
    int rc = 0;
    for (unsigned i = 0u; i < AGV_WHEEL_COUNT; i++) {
        float off = (float)s_cal_sum[i] / (float)s_cal_n;
        if (fabsf(off - BOARD_ISNS_OFFSET_RAW) <= BOARD_ISNS_OFFSET_TOL) {
            s_offset[i] = off;
        } else {
            rc = -ERANGE; /* keep the nominal offset: amplifier suspect */
        }
    }
    return rc;
}

int hal_analog_read(float current_a[AGV_WHEEL_COUNT], float *supply_v)
{
    uint32_t pm = irq_save();
    acc_t a = s_acc;
    s_acc = (acc_t){{0u, 0u, 0u, 0u}, 0u, 0u};
    irq_restore(pm);

    if (a.n == 0u) {
        for (unsigned i = 0u; current_a != NULL && i < AGV_WHEEL_COUNT; i++) {
            current_a[i] = NAN;
        }
        if (supply_v != NULL) {
            *supply_v = NAN;
        }
        return -EIO;
    }
    float n = (float)a.n;
    for (unsigned i = 0u; current_a != NULL && i < AGV_WHEEL_COUNT; i++) {
        float mean = (float)a.sum[i] / n;
        current_a[i] = (float)k_motor_pol[i] * (mean - s_offset[i]) * k_amp_per_count;
    }
    if (supply_v != NULL) {
        *supply_v = (float)a.vsum / n * k_volt_per_count;
    }
    return 0;
}
