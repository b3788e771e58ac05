/*
 * The hardware abstraction layer: everything the application needs from a
 * board, and nothing else. Each build links exactly one implementation:
 * hal/stm32f405/ for the wheel-controller board, sim_host/ for the host
 * simulation (simulated plant, SocketCAN bus).
 *
 * Only primitive and project-defined types cross this interface. Functions
 * that can fail return 0 on success or a negative errno value; every value
 * each function may return is listed with it. Physical quantities are SI
 * (raw ADC counts stay inside the implementation); encoder counters are
 * passed raw because counting is their nature.
 *
 * Wheel index 0..3 is the paper's W1..W4.
 */
#ifndef AGV_HAL_H
#define AGV_HAL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "agv/can_frame.h"
#include "agv/status_bits.h"
#include "agv/wheels.h"

/* ---- boot ------------------------------------------------------------- */

/* Boot findings, as bits (reported once in HEARTBEAT faults/warnings). */
#define AGV_HAL_BOOT_CLOCK_FALLBACK  (1u << 0) /* HSE/PLL failed: running on HSI */
#define AGV_HAL_BOOT_WATCHDOG_RESET  (1u << 1) /* last reset by the IWDG */
#define AGV_HAL_BOOT_HARDFAULT_SEEN  (1u << 2) /* a fault record survived reboot */
#define AGV_HAL_BOOT_CAN_INIT_FAILED (1u << 3) /* CAN controller did not answer */
#define AGV_HAL_BOOT_NV_FAILED       (1u << 4) /* storage unreadable */
#define AGV_HAL_BOOT_BROWNOUT_RESET  (1u << 5) /* last reset by the brown-out detector */

/* Brings up clocks and peripherals with every output off.
 * Returns 0, or -EIO when a peripheral failed (details in hal_boot_status);
 * the application still runs and stays in a safe state. */
int hal_init(void);
uint32_t hal_boot_status(void);

/* ---- time --------------------------------------------------------------- */

/* Monotonic microseconds since boot (wraps after ~71 minutes; use unsigned
 * differences). */
uint32_t hal_time_us(void);

/* Control tick period configured at init [us]. */
int hal_tick_configure(uint32_t period_us);  /* 0 or -EINVAL (out of 250..10000) */

/* Waits for the next control tick. Returns 0; N > 0 when the application
 * came back late and N ticks passed unseen (they are lost: this one is
 * handed out at once); -ETIMEDOUT if no tick came within two periods (tick
 * source dead); -ECANCELED when the host simulation is ending or its board
 * resets (never on target). The node faults on -ETIMEDOUT and on missed
 * ticks beyond its margin (docs/can-protocol.md, TICK). */
int hal_wait_tick(void);

/* ---- motors ------------------------------------------------------------- */

typedef enum {
    AGV_BRIDGE_COAST = 0, /* all switches off: the motor freewheels */
    AGV_BRIDGE_BRAKE = 1, /* both low-side switches on: short-circuit brake */
    AGV_BRIDGE_DRIVE = 2  /* PWM at the given duty */
} agv_bridge_mode_t;

/* Applies all four bridges in the same PWM period. duty in [-1, 1] is the
 * signed fraction of the supply (clamped by the implementation); ignored
 * unless mode is DRIVE. */
void hal_motor_output(agv_bridge_mode_t mode, const float duty[AGV_WHEEL_COUNT]);

/* ---- sensors ------------------------------------------------------------ */

/* Raw free-running counters (16- or 32-bit hardware, zero-extended). */
void hal_encoder_read(uint32_t counts[AGV_WHEEL_COUNT]);

/* Motor currents [A] (signed, positive drives W_i positive) and supply [V],
 * sampled synchronously to the PWM: each the MEAN of the samples since the
 * previous call (one control period). The controller relies on this: its
 * plant following compares the current with its model's mean over the
 * same period (agv/speed_ff.h). Returns 0 or -EIO (conversion did not
 * complete: values are NaN). */
int hal_analog_read(float current_a[AGV_WHEEL_COUNT], float *supply_v);

/* True while the e-stop input is asserted (or its wiring is broken). */
bool hal_estop_active(void);

/* ---- CAN ---------------------------------------------------------------- */

/* The values of the core's agv_bus_state_t (agv/status_bits.h, where each
 * state is described): the node reads this state as reported. */
typedef enum {
    AGV_CAN_ERROR_ACTIVE = AGV_BUS_STATE_ERROR_ACTIVE,
    AGV_CAN_ERROR_WARNING = AGV_BUS_STATE_ERROR_WARNING,
    AGV_CAN_ERROR_PASSIVE = AGV_BUS_STATE_ERROR_PASSIVE,
    AGV_CAN_BUS_OFF = AGV_BUS_STATE_BUS_OFF
} agv_can_bus_state_t;

typedef struct {
    agv_can_bus_state_t state;
    uint8_t tec;            /* transmit error counter (saturated at 255) */
    uint8_t rec;            /* receive error counter */
    uint32_t bus_off_count; /* bus-off events since boot */
    uint32_t rx_overflow;   /* frames lost because the receive queue was full */
    uint32_t tx_dropped;    /* frames dropped because the transmit queue was full */
} agv_can_status_t;

/* An acceptance filter: a frame passes when (id & mask) == (match & mask). */
typedef struct {
    uint16_t match;
    uint16_t mask;
} agv_can_filter_t;

/* Starts the controller. Returns 0, -EINVAL (unsupported bit rate: 125000,
 * 250000, 500000 and 1000000 are supported), -ETIMEDOUT (controller did not
 * enter/leave initialisation mode in time) or -ENODEV. */
int hal_can_start(uint32_t bitrate_bps);

/* Installs up to `count` filters (0 = accept nothing). Returns 0, or
 * -EINVAL when count exceeds what the hardware offers (at least 8). */
int hal_can_set_filters(const agv_can_filter_t *filters, size_t count);

/* Queues a frame. Returns 0, -EAGAIN (queue full: the frame is dropped and
 * counted), -ENETDOWN (bus-off or not started), -EINVAL (bad id or dlc). */
int hal_can_send(const agv_can_frame_t *frame);

/* Takes the oldest received frame. Returns 0, or -EAGAIN when none (also
 * for a NULL frame). */
int hal_can_receive(agv_can_frame_t *frame);

void hal_can_status(agv_can_status_t *status);

/* Requests recovery from bus-off (after the 128 x 11 recessive bits the
 * standard requires). Returns 0 (request issued), -EALREADY if not bus-off,
 * -ENETDOWN if the controller never started, -ETIMEDOUT if it did not
 * leave initialisation mode in time. */
int hal_can_recover(void);

/* ---- non-volatile storage -------------------------------------------------
 * Two independent slots (each its own erase unit), so that a power loss while
 * one is written leaves the other intact. */

#define AGV_HAL_NV_SLOTS 2

size_t hal_nv_slot_size(void);
/* Returns 0, -EINVAL (slot or range), -EIO. */
int hal_nv_read(unsigned slot, void *buf, size_t len);
/* Erases the slot and programs len bytes from offset 0. Returns 0, -EINVAL,
 * -EIO (erase or program failed or timed out; the slot is then invalid). */
int hal_nv_write(unsigned slot, const void *buf, size_t len);

/* ---- supervision -------------------------------------------------------- */

void hal_watchdog_kick(void);

typedef enum {
    AGV_LED_OFF = 0,
    AGV_LED_IDLE = 1,     /* slow blink */
    AGV_LED_ENABLED = 2,  /* on */
    AGV_LED_FAULT = 3     /* fast blink */
} agv_led_pattern_t;

/* The implementation animates the pattern from the tick. */
void hal_led_set(agv_led_pattern_t pattern);

/* A short line of diagnostic text (USART on target, stderr on host). Never
 * blocks longer than the time to queue it; drops text when full. */
void hal_log(const char *line);

#endif /* AGV_HAL_H */
