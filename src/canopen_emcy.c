/* CANopen EMCY: the error sources of a node, the error register (0x1001),
 * the pre-defined error field (0x1003) and the emergency messages (one
 * per newly active source, "error reset" 0x0000 once none is left),
 * spaced by the inhibit time 0x1015. The codes: docs/canopen.md. */
#include "agv/status_bits.h"
#include "canopen_internal.h"

/* Error register bits (0x1001). */
#define REG_GENERIC 0x01u
#define REG_CURRENT 0x02u
#define REG_VOLTAGE 0x04u
#define REG_COMM 0x10u
#define REG_PROFILE 0x20u
#define REG_MANUFACTURER 0x80u

typedef struct {
    uint16_t code;
    uint8_t reg;
} source_t;

/* By source (CO_ERR_*): the node's fault bits 0..11, then the
 * communication errors. */
static const source_t k_sources[CO_ERR_CAN_PASSIVE + 1] = {
    [0] = {0xFF01u, REG_MANUFACTURER},  /* ESTOP_CMD: e-stop commanded (protocol v1) */
    [1] = {0x9000u, REG_MANUFACTURER},  /* ESTOP_INPUT: external error */
    [2] = {0xFF02u, REG_COMM},          /* CMD_TIMEOUT: latched command watchdog */
    [3] = {0x3220u, REG_VOLTAGE},       /* UNDERVOLTAGE: DC link under-voltage */
    [4] = {0x3210u, REG_VOLTAGE},       /* OVERVOLTAGE: DC link over-voltage */
    [5] = {0x2310u, REG_CURRENT},       /* OVERCURRENT: continuous over-current */
    [6] = {0x7121u, REG_PROFILE},       /* STALL: motor blocked */
    [7] = {0x5210u, REG_MANUFACTURER},  /* SENSOR: measurement circuit */
    [8] = {0x6100u, REG_MANUFACTURER},  /* TICK: internal software */
    [9] = {0x8100u, REG_COMM},          /* CAN_INIT: communication */
    [10] = {0x6320u, REG_MANUFACTURER}, /* CONFIG: parameter error */
    [11] = {0x8400u, REG_PROFILE},      /* TRACKING: velocity speed controller */
    [CO_ERR_HEARTBEAT] = {0x8130u, REG_COMM},
    [CO_ERR_RPDO_TIMEOUT] = {0x8250u, REG_COMM},
    [CO_ERR_RPDO_SHORT] = {0x8210u, REG_COMM},
    [CO_ERR_RPDO_LONG] = {0x8220u, REG_COMM},
    [CO_ERR_SYNC_LENGTH] = {0x8240u, REG_COMM},
    [CO_ERR_CAN_PASSIVE] = {0x8120u, REG_COMM},
};
#define N_SOURCES (sizeof k_sources / sizeof k_sources[0])
_Static_assert(AGV_FAULT_ALL < (1u << CO_ERR_HEARTBEAT),
               "the node's fault bits must fit below the communication error sources");

uint16_t co_error_code(uint8_t source)
{
    return source < N_SOURCES ? k_sources[source].code : 0x1000u;
}

void co_error_set(agv_co_t *co, uint8_t k, uint8_t source, bool active)
{
    const uint32_t bit = 1u << source;
    agv_co_node_t *n = &co->node[k];
    n->errors = active ? n->errors | bit : n->errors & ~bit;
}

uint8_t co_error_register(const agv_co_node_t *n)
{
    uint8_t reg = 0;
    for (uint8_t s = 0; s < N_SOURCES; s++) {
        if ((n->errors & (1u << s)) != 0u) {
            reg = (uint8_t)(reg | k_sources[s].reg | REG_GENERIC);
        }
    }
    return reg;
}

void co_emcy_device(agv_co_t *co, uint16_t faults, uint8_t bus_state)
{
    for (uint8_t k = 0; k < AGV_CO_NODES; k++) {
        agv_co_node_t *n = &co->node[k];
        n->errors = (n->errors & ~(uint32_t)AGV_FAULT_ALL) | (faults & AGV_FAULT_ALL);
        co_error_set(co, k, CO_ERR_CAN_PASSIVE, bus_state >= AGV_BUS_STATE_ERROR_PASSIVE);
    }
}

static void history_push(agv_co_node_t *n, uint16_t code)
{
    for (int i = AGV_CO_ERR_HISTORY - 1; i > 0; i--) {
        n->err_field[i] = n->err_field[i - 1];
    }
    n->err_field[0] = code;
    if (n->err_n < AGV_CO_ERR_HISTORY) {
        n->err_n++;
    }
}

bool co_emcy_build(agv_co_t *co, uint8_t k, const agv_co_view_t *v, agv_can_frame_t *f)
{
    agv_co_node_t *n = &co->node[k];
    if (n->nmt == AGV_CO_NMT_INITIALISING || n->nmt == AGV_CO_NMT_STOPPED ||
        !co_elapsed(co->now_us, n->emcy_last_us, (uint32_t)n->emcy_inhibit * 100u)) {
        return false;
    }
    const uint32_t fresh = n->errors & ~n->reported;
    uint16_t code = 0;
    if (fresh != 0u) {
        uint8_t s = 0;
        while ((fresh & (1u << s)) == 0u) {
            s++;
        }
        n->reported |= 1u << s;
        code = co_error_code(s);
        history_push(n, code);
    } else {
        const bool cleared = (n->reported & ~n->errors) != 0u;
        n->reported &= n->errors;
        if (!cleared || n->errors != 0u) {
            return false; /* "error reset" only once no error is left */
        }
    }
    const uint8_t reg = co_error_register(n);
    *f = (agv_can_frame_t){.id = (uint16_t)(0x080u + co_node_id(co, k)),
                           .dlc = 8,
                           .data = {(uint8_t)code, (uint8_t)(code >> 8), reg,
                                    (uint8_t)v->faults, (uint8_t)(v->faults >> 8), 0, 0, 0}};
    n->emcy_last_us = co->now_us;
    return true;
}
