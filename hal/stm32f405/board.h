/*
 * The wheel-controller board: pins, analog scaling, interrupt priorities.
 * docs/board.md describes the hardware these numbers come from; keep both
 * in step.
 */
#ifndef AGV_BOARD_H
#define AGV_BOARD_H

#include "stm32f405_regs.h"

/* ---- clocks ------------------------------------------------------------ */
#define BOARD_HSE_HZ        8000000u   /* crystal */
#define BOARD_HSI_HZ        16000000u  /* internal RC, +-1 % at 25 degC */
#define BOARD_PWM_HZ        20000u     /* bridge PWM, centre-aligned */
#define BOARD_LOG_BAUD      115200u    /* USART2 debug log */

/* ---- pins (port base, pin number) -------------------------------------- */
/* Bridges: IN1/IN2 per wheel (sign-magnitude, see docs/board.md). */
#define PIN_M1_IN1 GPIOA_BASE, 8u   /* TIM1_CH1 AF1 */
#define PIN_M1_IN2 GPIOA_BASE, 9u   /* TIM1_CH2 AF1 */
#define PIN_M2_IN1 GPIOA_BASE, 10u  /* TIM1_CH3 AF1 */
#define PIN_M2_IN2 GPIOA_BASE, 11u  /* TIM1_CH4 AF1 */
#define PIN_M3_IN1 GPIOC_BASE, 6u   /* TIM8_CH1 AF3 */
#define PIN_M3_IN2 GPIOC_BASE, 7u   /* TIM8_CH2 AF3 */
#define PIN_M4_IN1 GPIOC_BASE, 8u   /* TIM8_CH3 AF3 */
#define PIN_M4_IN2 GPIOC_BASE, 9u   /* TIM8_CH4 AF3 */
#define AF_TIM1 1u
#define AF_TIM8 3u
#define PIN_DRV_EN  GPIOC_BASE, 11u /* gate-driver enable, high = awake */
#define PIN_DRV_NFAULT GPIOC_BASE, 12u /* open-drain fault of all drivers, low = fault */

/* E-stop chain (closed = low = run allowed; open or broken = high = stop),
 * into both break inputs and read back through IDR. */
#define PIN_ESTOP_BK1 GPIOB_BASE, 12u /* TIM1_BKIN AF1 */
#define PIN_ESTOP_BK8 GPIOA_BASE, 6u  /* TIM8_BKIN AF3 */

/* Encoders: A on CH1, B on CH2. */
#define PIN_ENC1_A GPIOA_BASE, 15u  /* TIM2_CH1 AF1 */
#define PIN_ENC1_B GPIOB_BASE, 3u   /* TIM2_CH2 AF1 */
#define PIN_ENC2_A GPIOB_BASE, 4u   /* TIM3_CH1 AF2 */
#define PIN_ENC2_B GPIOB_BASE, 5u   /* TIM3_CH2 AF2 */
#define PIN_ENC3_A GPIOB_BASE, 6u   /* TIM4_CH1 AF2 */
#define PIN_ENC3_B GPIOB_BASE, 7u   /* TIM4_CH2 AF2 */
#define PIN_ENC4_A GPIOA_BASE, 0u   /* TIM5_CH1 AF2 */
#define PIN_ENC4_B GPIOA_BASE, 1u   /* TIM5_CH2 AF2 */
#define AF_TIM2 1u
#define AF_TIM3_4_5 2u

/* Analog: shunt amplifiers and supply divider. */
#define PIN_ISNS1 GPIOC_BASE, 0u    /* ADC123_IN10 */
#define PIN_ISNS2 GPIOC_BASE, 1u    /* ADC123_IN11 */
#define PIN_ISNS3 GPIOC_BASE, 2u    /* ADC123_IN12 */
#define PIN_ISNS4 GPIOC_BASE, 3u    /* ADC123_IN13 */
#define PIN_VSUP  GPIOC_BASE, 4u    /* ADC12_IN14 */
#define ADC_CH_ISNS1 10u
#define ADC_CH_ISNS2 11u
#define ADC_CH_ISNS3 12u
#define ADC_CH_ISNS4 13u
#define ADC_CH_VSUP  14u

#define PIN_CAN_RX  GPIOB_BASE, 8u  /* CAN1_RX AF9 */
#define PIN_CAN_TX  GPIOB_BASE, 9u  /* CAN1_TX AF9 */
#define PIN_CAN_STB GPIOC_BASE, 10u /* transceiver STB/S, high = not transmitting */
#define AF_CAN1 9u

#define PIN_LOG_TX GPIOA_BASE, 2u   /* USART2_TX AF7 */
#define PIN_LOG_RX GPIOA_BASE, 3u   /* USART2_RX AF7 (unused, pulled up) */
#define AF_USART2 7u

#define PIN_LED GPIOA_BASE, 5u      /* status LED, high = on */

/* ---- analog scaling ----------------------------------------------------- */
/* INA240A2-class amplifier (50 V/V) on a 1 mOhm shunt in series with the
 * motor, reference at VDDA/2: 50 mV/A, +-32 A span around 1.65 V. */
#define BOARD_VDDA_V          3.3f
#define BOARD_ADC_FULL_SCALE  4096.0f
#define BOARD_SHUNT_OHM       0.001f
#define BOARD_ISNS_GAIN       50.0f
#define BOARD_ISNS_OFFSET_RAW 2048.0f  /* nominal zero-current reading */
#define BOARD_ISNS_OFFSET_TOL 150.0f   /* calibrated offset accepted within this */
/* Supply: 91 kOhm over 10 kOhm (x10.1), 33.3 V full scale. */
#define BOARD_VSUP_DIVIDER    10.1f

/* ---- per-wheel polarity --------------------------------------------------
 * +1: positive duty drives OUT1 high, the encoder counts up and the shunt
 * reads positive when W_i turns positive. Set -1 for a wheel whose motor
 * (or encoder) is wired the other way round. */
#define BOARD_MOTOR_POLARITY   { 1, 1, 1, 1 }
#define BOARD_ENCODER_POLARITY { 1, 1, 1, 1 }

/* ---- interrupt priorities (0 = most urgent; 4 bits) ----------------------
 * stack_check.py reads these lines ("isr:" lists the handlers at each level)
 * to add the interrupt nesting to the worst-case stack. */
#define PRIO_FAULTS 0u /* isr: MemManage_Handler BusFault_Handler UsageFault_Handler */
#define PRIO_ADC    1u /* isr: ADC_IRQHandler */
#define PRIO_CAN    2u /* isr: CAN1_TX_IRQHandler CAN1_RX0_IRQHandler CAN1_RX1_IRQHandler CAN1_SCE_IRQHandler */
#define PRIO_TICK   3u /* isr: SysTick_Handler TIM7_IRQHandler */
#define PRIO_LOG    4u /* isr: USART2_IRQHandler */

#endif /* AGV_BOARD_H */
