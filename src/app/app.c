/*
 * The application layer: the only code that calls the HAL. It loads the
 * stored parameters, starts the node and runs the tick loop:
 *   wait tick -> drain CAN (bounded) -> read sensors -> node step
 *   -> motor outputs -> send frames -> storage / bus recovery -> watchdog.
 * Identical on the board and in the host simulation.
 */
#include "agv/app.h"

#include <errno.h>
#include <math.h>
#include <string.h>

#include "agv/control.h"
#include "agv/node.h"
#include "agv/param_store.h"
#include "agv_hal.h"

#define NV_IMAGE_CAPACITY AGV_PARAM_STORE_CAPACITY

/* One node per board; static so the stack stays small and the RAM budget
 * is visible in the map file. */
static agv_node_t app_node;
static uint8_t nv_image[NV_IMAGE_CAPACITY];
static uint32_t nv_sequence;
static unsigned nv_newest_slot;
/* A save erases flash with the CPU stalled (outputs off: only while not
 * ENABLED); the ticks it takes are not the loop's overload. */
static bool storage_stalled;
static bool nv_valid; /* nv_newest_slot holds a valid image */

/* Appends "0x" and four hex digits. */
static char *put_hex16(char *p, uint16_t v)
{
    static const char digits[] = "0123456789abcdef";
    *p++ = '0';
    *p++ = 'x';
    for (unsigned k = 0u; k < 4u; k++) {
        *p++ = digits[(v >> (12u - 4u * k)) & 0xFu];
    }
    return p;
}

static char *put_str(char *p, const char *s)
{
    while (*s != '\0') {
        *p++ = *s++;
    }
    return p;
}

static void log_state(const agv_node_t *n)
{
#define STATE_NAME(value, NAME, text) [value] = #NAME,
    static const char *const names[AGV_STATE_COUNT] = {AGV_STATE_TABLE(STATE_NAME)};
#undef STATE_NAME
    char line[64];
    char *p = put_str(line, "agv: state ");
    p = put_str(p, (unsigned)n->state < AGV_STATE_COUNT ? names[n->state] : "?");
    p = put_str(p, " faults=");
    p = put_hex16(p, n->faults);
    *p = '\0';
    hal_log(line);
}

/* Picks the valid stored image with the highest sequence number. */
static bool load_params(agv_params_t *params)
{
    bool found = false;
    nv_sequence = 0u; /* as after a reset, also when a simulated board reboots */
    nv_newest_slot = 0u;
    nv_valid = false;
    /* Read the whole image buffer, not this firmware's image size: an image
     * written by a firmware with more (or fewer) parameters carries its own
     * count, and the decoder takes what it knows by id. */
    const size_t size = hal_nv_slot_size() < NV_IMAGE_CAPACITY ? hal_nv_slot_size()
                                                                : NV_IMAGE_CAPACITY;
    if (agv_param_store_size() > size) {
        return false;
    }
    for (unsigned slot = 0; slot < AGV_HAL_NV_SLOTS; slot++) {
        agv_params_t candidate;
        uint32_t sequence = 0;
        agv_params_load_preset(&candidate, AGV_PRESET_DEFAULT);
        if (hal_nv_read(slot, nv_image, size) != 0 ||
            agv_param_store_decode(nv_image, size, &candidate, &sequence, NULL) != 0) {
            continue;
        }
        if (!found || (int32_t)(sequence - nv_sequence) > 0) {
            *params = candidate;
            nv_sequence = sequence;
            nv_newest_slot = slot;
            nv_valid = true;
            found = true;
        }
    }
    return found;
}

/* Writes both copies, the older slot first: a power loss at any moment
 * leaves at least one valid image (the old or the new one). The image
 * holds the parameter table and the CANopen objects that differ from
 * their defaults. */
static int save_params(const agv_node_t *node)
{
    const int len = agv_node_store_encode(node, nv_sequence + 1u, nv_image, sizeof nv_image);
    if (len < 0) {
        return len;
    }
    const unsigned first = nv_newest_slot ^ 1u;
    int rc = hal_nv_write(first, nv_image, (size_t)len);
    if (rc != 0) {
        return rc; /* the other slot still holds the previous image */
    }
    /* The new image is complete in `first`: it is the newest from now on, so
     * even if the second write fails, the next save erases the broken slot
     * first and never the only good one. */
    nv_sequence++;
    nv_newest_slot = first;
    nv_valid = true;
    rc = hal_nv_write(first ^ 1u, nv_image, (size_t)len);
    if (rc == 0) {
        nv_newest_slot = first ^ 1u;
    }
    return rc;
}

/* Kept out of agv_app_main so its large temporary leaves the loop's frame. */
__attribute__((noinline)) static bool params_form_a_configuration(const agv_params_t *p)
{
    agv_control_config_t check;
    return agv_control_config_from_params(&check, p) == 0;
}

static uint16_t boot_warnings(uint32_t boot)
{
    uint16_t w = 0;
    if ((boot & AGV_HAL_BOOT_CLOCK_FALLBACK) != 0u) {
        w |= AGV_WARN_CLOCK_FALLBACK;
    }
    if ((boot & (AGV_HAL_BOOT_WATCHDOG_RESET | AGV_HAL_BOOT_HARDFAULT_SEEN |
                 AGV_HAL_BOOT_BROWNOUT_RESET)) != 0u) {
        w |= AGV_WARN_RESET_CAUSE;
    }
    return w;
}

static agv_led_pattern_t led_for(agv_can_ctrl_state_t state)
{
    switch (state) {
    case AGV_CAN_STATE_IDLE:
        return AGV_LED_IDLE;
    case AGV_CAN_STATE_ENABLED:
        return AGV_LED_ENABLED;
    case AGV_CAN_STATE_FAULT:
        return AGV_LED_FAULT;
    case AGV_CAN_STATE_BOOT:
    default:
        return AGV_LED_OFF;
    }
}

static uint32_t bitrate_bps(float kbps) { return (uint32_t)kbps * 1000u; }

static const float zero_duty[AGV_WHEEL_COUNT] = {0.0f, 0.0f, 0.0f, 0.0f};

/* Protocol v1's filter and, when on, CANopen's. */
static int install_filters(const agv_params_t *p)
{
    uint16_t match[AGV_NODE_FILTERS_MAX];
    uint16_t mask[AGV_NODE_FILTERS_MAX];
    const size_t n = agv_node_can_filters(p, match, mask, AGV_NODE_FILTERS_MAX);
    agv_can_filter_t filters[AGV_NODE_FILTERS_MAX];
    for (size_t k = 0; k < n; k++) {
        filters[k] = (agv_can_filter_t){.match = match[k], .mask = mask[k]};
    }
    return hal_can_set_filters(filters, n);
}

/* The newest valid stored image, for CANopen's power-on and NMT resets. */
static void load_stored(void)
{
    const size_t size = hal_nv_slot_size() < NV_IMAGE_CAPACITY ? hal_nv_slot_size()
                                                                : NV_IMAGE_CAPACITY;
    const bool ok = nv_valid && hal_nv_read(nv_newest_slot, nv_image, size) == 0;
    agv_node_load_stored(&app_node, ok ? nv_image : NULL, ok ? size : 0u);
}

/* Boot: outputs off, the parameters from storage (or the defaults), CAN
 * started with the settings the node will run, the node initialised. Not
 * inlined, so that the parameter copies leave the loop's frame. */
__attribute__((noinline)) static void app_boot(void)
{
    (void)hal_init();
    hal_motor_output(AGV_BRIDGE_COAST, zero_duty);
    storage_stalled = false; /* also when a simulated board reboots */
    hal_log("agv: MHeLFAGV wheel controller, CAN protocol v1");

    agv_params_t params;
    const bool from_storage = load_params(&params);
    if (!from_storage) {
        agv_params_load_preset(&params, AGV_PRESET_DEFAULT);
        hal_log("agv: no valid stored parameters, using defaults");
    }

    /* The board runs with what the node will run: stored values that do not
     * form a valid configuration are replaced by the factory preset there
     * (FAULT CONFIG), and the tick, bit rate and node id must follow, or the
     * node could not be reached to repair them. */
    agv_params_t board = params;
    if (!params_form_a_configuration(&board)) {
        agv_params_load_preset(&board, AGV_PRESET_DEFAULT);
    }
    int can_rc = hal_tick_configure((uint32_t)board.control_period_us);
    if (can_rc == 0) {
        can_rc = hal_can_start(bitrate_bps(board.can_bitrate_kbps));
    }
    if (can_rc == 0) {
        can_rc = install_filters(&board);
    }
    if (can_rc != 0) {
        hal_log("agv: CAN did not start: outputs stay off (FAULT CAN_INIT)");
    }
    agv_node_init(&app_node, &params, from_storage, AGV_PRESET_DEFAULT,
                  boot_warnings(hal_boot_status()), can_rc);
}

/* The node's input for this tick: received frames (bounded), sensors and
 * the CAN controller's status. */
static void read_inputs(agv_node_input_t *in, agv_can_frame_t rx[AGV_NODE_RX_MAX], int tick_rc)
{
    memset(in, 0, sizeof *in);
    while (in->rx_count < AGV_NODE_RX_MAX && hal_can_receive(&rx[in->rx_count]) == 0) {
        in->rx_count++;
    }
    in->rx = rx;
    in->tick_late = tick_rc == -ETIMEDOUT;
    in->ticks_missed = ((tick_rc > 0) && !storage_stalled) ? (uint32_t)tick_rc : 0u;
    storage_stalled = false;
    hal_encoder_read(in->encoder_counts);
    if (hal_analog_read(in->current_a, &in->supply_v) != 0) {
        in->supply_v = NAN; /* SENSOR fault; never drive blind */
    }
    in->estop_input = hal_estop_active();
    agv_can_status_t bus;
    hal_can_status(&bus);
    in->bus_state = (uint8_t)bus.state;
    in->tec = bus.tec;
    in->rec = bus.rec;
    in->bus_off_count = bus.bus_off_count;
    in->tx_dropped = bus.tx_dropped;
    in->rx_overflow = bus.rx_overflow;
}

/* Motor outputs, frames, bus recovery, storage, log and LED. */
static void apply_outputs(const agv_node_output_t *out)
{
    hal_motor_output(out->drive ? AGV_BRIDGE_DRIVE : AGV_BRIDGE_COAST, out->duty);
    for (uint8_t k = 0; k < out->tx_count; k++) {
        (void)hal_can_send(&out->tx[k]); /* a full queue is counted by the HAL */
    }
    if (out->can_recover) {
        (void)hal_can_recover();
    }
    if (out->save_params) {
        agv_node_storage_done(&app_node, save_params(&app_node));
        storage_stalled = true;
    }
    if (out->load_stored) {
        load_stored();
    }
    if (out->state_changed) {
        log_state(&app_node);
    }
    hal_led_set(led_for(app_node.state));
}

int agv_app_main(void)
{
    app_boot();
    for (;;) {
        const int tick_rc = hal_wait_tick();
        if (tick_rc == -ECANCELED) {
            hal_motor_output(AGV_BRIDGE_COAST, zero_duty);
            return 0;
        }
        agv_can_frame_t rx[AGV_NODE_RX_MAX];
        agv_node_input_t in;
        read_inputs(&in, rx, tick_rc);
        agv_node_output_t out;
        agv_node_step(&app_node, &in, &out);
        apply_outputs(&out);
        hal_watchdog_kick();
    }
}
