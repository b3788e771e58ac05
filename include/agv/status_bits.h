/*
 * The status bits the controller reports, in one place: HEARTBEAT faults,
 * warnings and limited_by, the controller states and the CAN bus states.
 *
 * Each X-macro table is the single source of its facts. The firmware's
 * AGV_FAULT_* / AGV_WARN_* / AGV_LIMIT_* masks are generated from it, the
 * host tools take their names from it (agv_status_name), and the
 * DBC comments and the tables in docs/can-protocol.md are generated from a
 * dump of it and checked in `make test` (tests/dbc/), so that a bit added
 * here reaches the CLI, the DBC and the docs, or a test fails.
 *
 * X(bit, NAME, "what it means")
 */
#ifndef AGV_STATUS_BITS_H
#define AGV_STATUS_BITS_H

#include <stdint.h>

/* Faults: latched, outputs off until clear_faults (HEARTBEAT faults). */
#define AGV_FAULT_TABLE(X)                                                                   \
    X(0, ESTOP_CMD, "MODE_CMD estop received")                                               \
    X(1, ESTOP_INPUT, "e-stop input asserted (open wire counts as asserted)")                \
    X(2, CMD_TIMEOUT, "watchdog expired with `timeout_latches` = 1")                         \
    X(3, UNDERVOLTAGE, "supply below `undervoltage_v` (18 V) in 5 consecutive ticks (one "    \
                       "noisy sample near the threshold never trips)")                       \
    X(4, OVERVOLTAGE, "supply above `overvoltage_v` (30 V)")                                 \
    X(5, OVERCURRENT, "a motor current above `overcurrent_a` (120 A) in 2 consecutive ticks " \
                      "(each tick's value is the mean of the ADC samples of that period)")   \
    X(6, STALL, "a wheel driven with more than half of its drive window and turning slower " \
                "than 0.2 rad/s for 0.5 s (locked rotor or dead encoder)")                   \
    X(7, SENSOR, "an implausible current or supply reading: NaN or infinite, or a current " \
                 "beyond 10 x `overcurrent_a`")                                           \
    X(8, TICK, "the control tick did not come within two periods, or the application "       \
               "misses ticks often (more than one in 16)")                                   \
    X(9, CAN_INIT, "the CAN controller did not start (cannot be cleared)")                   \
    X(10, CONFIG, "the stored parameters do not form a valid configuration; factory values " \
                  "run the estimator, the bridges stay off (cannot be cleared)")             \
    X(11, TRACKING, "a wheel more than `tracking_fault_rad_s` (2 rad/s) off its reference "  \
                    "for 0.5 s (reversed encoder or motor, broken coupling, locked or dead " \
                    "wheel)")

/* Warnings: live conditions, not latched (HEARTBEAT warnings). */
#define AGV_WARNING_TABLE(X)                                                                 \
    X(0, CMD_TIMEOUT, "no fresh command: ramping to / holding standstill")                   \
    X(1, SLIP, "\\|FK residual\\| above `slip_warn_rad_s` (wheel slip or encoder fault)")    \
    X(2, OVERDRIVE, "a wheel demands more torque than traction allows (see BODY_FORCE "      \
                    "`overdrive`)")                                                          \
    X(3, CAN_PASSIVE, "the controller is error-passive or bus-off")                          \
    X(4, BUS_OFF_SEEN, "a bus-off happened since boot (recovered)")                          \
    X(5, NV_DEFAULTS, "no valid stored parameters: defaults in use")                         \
    X(6, CLOCK_FALLBACK, "the crystal or PLL failed: running on the internal oscillator")    \
    X(7, RESET_CAUSE, "the last reset was by the watchdog or the brown-out detector, or "    \
                      "followed a hard fault")                                               \
    X(8, CMD_REJECTED, "a frame for this node was rejected or refused in the last second "   \
                       "(any reason in the table below)")

/* limited_by: why the output is not what was asked (HEARTBEAT limited_by). */
#define AGV_LIMIT_TABLE(X)                                                                   \
    X(0, WHEEL_SPEED, "twist scaled to respect `wheel_limit_rad_s`, direction kept")         \
    X(1, ACCEL, "acceleration ramp active")                                                  \
    X(2, VOLTAGE, "a speed loop at the supply clamp")                                        \
    X(3, CURRENT, "a speed loop at the current-limit clamp")                                 \
    X(4, STOPPING, "watchdog stop ramp")

/* Controller states (HEARTBEAT state): X(value, NAME, "meaning"). */
#define AGV_STATE_TABLE(X)                                                                   \
    X(0, BOOT, "lasts one tick after reset")                                                 \
    X(1, IDLE, "bridges off, ready to enable")                                               \
    X(2, ENABLED, "speed loops drive the wheels")                                            \
    X(3, FAULT, "latched fault, bridges off")                                                \
    X(4, IDENTIFY, "motor identification: its test voltages drive the bridges (jack stand)")

/* CAN controller states (BUS_STATUS bus_state, as the HAL reports them). */
#define AGV_BUS_STATE_TABLE(X)                                                               \
    X(0, ERROR_ACTIVE, "error-active: normal operation")                                     \
    X(1, ERROR_WARNING, "an error counter reached 96")                                       \
    X(2, ERROR_PASSIVE, "an error counter reached 128")                                      \
    X(3, BUS_OFF, "transmit error counter above 255: off the bus until recovery")

#define AGV_STATUS_MASK(bit, NAME, text) | (1u << (bit))
#define AGV_STATUS_COUNT(bit, NAME, text) +1

#define AGV_FAULT_DEFINE(bit, NAME, text) AGV_FAULT_##NAME = 1u << (bit),
enum { AGV_FAULT_TABLE(AGV_FAULT_DEFINE) };
#undef AGV_FAULT_DEFINE
#define AGV_WARN_DEFINE(bit, NAME, text) AGV_WARN_##NAME = 1u << (bit),
enum { AGV_WARNING_TABLE(AGV_WARN_DEFINE) };
#undef AGV_WARN_DEFINE
#define AGV_LIMIT_DEFINE(bit, NAME, text) AGV_LIMIT_##NAME = 1u << (bit),
enum { AGV_LIMIT_TABLE(AGV_LIMIT_DEFINE) };
#undef AGV_LIMIT_DEFINE
/* The CAN controller states as values: AGV_BUS_STATE_ERROR_ACTIVE .. _BUS_OFF
 * (the HAL's agv_can_bus_state_t takes its values from these). */
#define AGV_BUS_STATE_DEFINE(value, NAME, text) AGV_BUS_STATE_##NAME = (value),
typedef enum { AGV_BUS_STATE_TABLE(AGV_BUS_STATE_DEFINE) } agv_bus_state_t;
#undef AGV_BUS_STATE_DEFINE

/* Every defined bit of each field (anything else is reserved). */
#define AGV_FAULT_ALL (0u AGV_FAULT_TABLE(AGV_STATUS_MASK))
#define AGV_WARN_ALL (0u AGV_WARNING_TABLE(AGV_STATUS_MASK))
#define AGV_LIMIT_ALL (0u AGV_LIMIT_TABLE(AGV_STATUS_MASK))
#define AGV_STATE_COUNT (0 AGV_STATE_TABLE(AGV_STATUS_COUNT))
#define AGV_BUS_STATE_COUNT (0 AGV_BUS_STATE_TABLE(AGV_STATUS_COUNT))

/* Which table agv_status_name and agv_status_text read. */
typedef enum {
    AGV_STATUS_FAULT = 0,
    AGV_STATUS_WARNING = 1,
    AGV_STATUS_LIMIT = 2,
    AGV_STATUS_STATE = 3,
    AGV_STATUS_BUS_STATE = 4
} agv_status_field_t;

/* The NAME of bit `index` (bit fields) or of value `index` (states), or
 * NULL when the table has none. For host tools and logs; the firmware
 * image does not keep the strings unless it calls these. */
const char *agv_status_name(agv_status_field_t field, unsigned index);
/* The meaning text of the same entry, or NULL. */
const char *agv_status_text(agv_status_field_t field, unsigned index);

#endif /* AGV_STATUS_BITS_H */
