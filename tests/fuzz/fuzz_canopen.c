/*
 * libFuzzer harness: the node's CANopen interface (CiA 301 on five nodes,
 * CiA 402 on the four drives) against rules written from CiA 301 and
 * docs/canopen.md, not from src/canopen*.c.
 *
 * The input is a header (the base node-id, the preset) and a script: NMT
 * commands (valid, to one node, to all, malformed), SYNC, SDO requests
 * (expedited and segmented commands of every kind on the objects a master
 * uses and on any index, short frames), RPDOs (controlword sequences,
 * targets, any bytes), heartbeats of a master, frames on any other id, and
 * silent stretches. No protocol v1 frame is sent (fuzz_node covers v1).
 *
 * The rules checked on every tick:
 *  - every frame sent is one of ours (v1 ids, or the COB-IDs of the five
 *    node-ids: EMCY, TPDO1-4, SDO answers, heartbeat), DLC <= 8;
 *  - NMT: the heartbeat's state byte is the state the NMT commands sent so
 *    far put that node in (commands in the tick of its reset are ignored;
 *    boot-up 0x00 only after a reset; 0x04 stopped,
 *    0x05 operational, 0x7F pre-operational), unless the master configured
 *    heartbeat consumption there (0x1016), whose error behaviour may change
 *    the state by itself;
 *  - a stopped node sends only its heartbeat; a pre-operational one no PDO;
 *  - SDO: no more answers than requests on a node (a segmented transfer's
 *    1 s timeout abort excepted); an answer echoes the index and sub-index
 *    of the request it answers; every abort code is one docs/canopen.md
 *    lists;
 *  - motion: the bridges are on only if each of the four drives has been
 *    sent an "enable operation" controlword (bits 0-3 set, bit 7 clear) since
 *    its last reset, by SDO to 0x6040 or in an RPDO; a reset node of a drive
 *    opens the bridges at once; |duty| <= max_duty, never NaN, and 0 with
 *    the bridges off.
 */
#include <math.h>

#include "agv/node.h"
#include "agv/params.h"
#include "fuzz_util.h"

#define P_CANOPEN_ENABLE 0x0A01
#define P_CANOPEN_NODE_ID 0x0A02
#define P_MAX_DUTY 0x0508
#define CO_NODES 5
#define MAX_TICKS 6000u

enum { NMT_BOOT = 0x00, NMT_STOPPED = 0x04, NMT_OPERATIONAL = 0x05, NMT_PREOP = 0x7F };

typedef struct {
    uint8_t nmt;            /* the state the NMT commands sent so far give */
    bool boot_due;          /* a reset: the boot-up message may come */
    bool resetting;         /* reset in this tick: it completes after the tick */
    bool consumer_set;      /* an SDO write to 0x1016 was sent: states may move */
    bool enable_sent;       /* drives: an enable operation since the last reset */
    uint32_t sdo_requests;  /* requests received (8-byte frames and short ones) */
    uint32_t sdo_answers;   /* answers seen, timeout aborts not counted */
    uint16_t last_index;    /* of the newest initiate request */
    uint8_t last_sub;
    bool last_is_initiate;  /* the newest request was an initiate (index echoed) */
} co_model_t;

typedef struct {
    agv_node_t node;
    agv_node_input_t in;
    agv_node_output_t out;
    agv_can_frame_t rx[AGV_NODE_RX_MAX];
    uint8_t rx_n;
    uint8_t base;
    float max_duty;
    co_model_t m[CO_NODES];
    uint32_t ticks;
} harness_t;

static harness_t g_h;
static uint8_t g_image[4096]; /* the stored image (one slot is enough here) */
static int g_image_len;

/* The abort codes of docs/canopen.md ("SDO server"). */
static const uint32_t k_aborts[] = {
    0x05030000u, 0x05040000u, 0x05040001u, 0x06010002u, 0x06020000u, 0x06040041u,
    0x06040042u, 0x06040043u, 0x06070012u, 0x06070013u, 0x06090011u, 0x06090030u,
    0x06090031u, 0x06090032u, 0x08000020u, 0x08000022u,
};

/* Objects a master touches: the generator picks among them most of the time. */
static const uint16_t k_objects[] = {
    0x1000, 0x1001, 0x1003, 0x1008, 0x1010, 0x1011, 0x1014, 0x1015, 0x1016, 0x1017,
    0x1018, 0x1029, 0x1400, 0x1401, 0x1600, 0x1601, 0x1800, 0x1801, 0x1A00, 0x1A01,
    0x2000, 0x2001, 0x2002, 0x6007, 0x603F, 0x6040, 0x6041, 0x605A, 0x6060, 0x6061,
    0x606C, 0x607F, 0x6083, 0x6084, 0x6085, 0x60FF, 0x6502,
};

static uint32_t rd32(const uint8_t *d)
{
    return (uint32_t)d[0] | ((uint32_t)d[1] << 8) | ((uint32_t)d[2] << 16) | ((uint32_t)d[3] << 24);
}

/* Reset communication restores the communication objects (0x1016 too);
 * reset node also the application, so a drive's state machine starts again
 * (docs/canopen.md, "NMT"). */
static void reset_model(co_model_t *m, bool node)
{
    m->nmt = NMT_PREOP;
    m->boot_due = true;
    m->resetting = true;
    m->consumer_set = false;
    m->last_is_initiate = false;
    if (node) {
        m->enable_sent = false;
    }
}

static void queue(harness_t *h, uint16_t id, uint8_t dlc, const uint8_t *data)
{
    if (h->rx_n >= AGV_NODE_RX_MAX) {
        return;
    }
    agv_can_frame_t *f = &h->rx[h->rx_n++];
    memset(f, 0, sizeof *f);
    f->id = id;
    f->dlc = dlc > 8u ? 8u : dlc;
    memcpy(f->data, data, f->dlc);
}

/* The model's reading of a received frame (it is applied by the node in the
 * same tick, before it emits). */
static void model_rx(harness_t *h, const agv_can_frame_t *f)
{
    if (f->id == 0x000u) {
        if (f->dlc != 2u) {
            return; /* malformed: ignored */
        }
        const uint8_t cmd = f->data[0];
        for (int k = 0; k < CO_NODES; k++) {
            if (f->data[1] != 0u && f->data[1] != h->base + k) {
                continue;
            }
            co_model_t *m = &h->m[k];
            if (m->resetting) {
                continue; /* a reset in progress: ignored (docs/canopen.md, "NMT") */
            }
            switch (cmd) {
            case 0x01: m->nmt = NMT_OPERATIONAL; break;
            case 0x02: m->nmt = NMT_STOPPED; break;
            case 0x80: m->nmt = NMT_PREOP; break;
            case 0x81: reset_model(m, true); break;
            case 0x82: reset_model(m, false); break;
            default: break; /* unknown: ignored */
            }
        }
        return;
    }
    const unsigned n = f->id & 0x7Fu;
    if (n < h->base || n >= (unsigned)h->base + CO_NODES) {
        return;
    }
    co_model_t *m = &h->m[n - h->base];
    const unsigned fn = f->id & 0x780u;
    if (fn == 0x600u) {
        if (m->nmt == NMT_STOPPED) {
            return; /* no SDO in stopped */
        }
        m->sdo_requests++;
        const uint8_t cs = f->data[0] >> 5;
        /* initiate download (1) or upload (2): the answer echoes the index */
        m->last_is_initiate = f->dlc == 8u && (cs == 1u || cs == 2u);
        m->last_index = (uint16_t)(f->data[1] | (f->data[2] << 8));
        m->last_sub = f->data[3];
        if (f->dlc == 8u && cs == 1u && m->last_index == 0x1016u) {
            m->consumer_set = true;
        }
        /* an expedited download of an enable operation to 0x6040 */
        if (f->dlc == 8u && cs == 1u && m->last_index == 0x6040u && m->last_sub == 0u &&
            (f->data[0] & 0x02u) != 0u && (f->data[4] & 0x0Fu) == 0x0Fu &&
            (f->data[4] & 0x80u) == 0u) {
            m->enable_sent = true;
        }
        return;
    }
    if (fn >= 0x200u && fn <= 0x500u && (fn & 0x7Fu) == 0u && m->nmt == NMT_OPERATIONAL) {
        /* an RPDO: the controlword may be mapped anywhere in it */
        for (unsigned i = 0; i + 1u < f->dlc; i++) {
            if ((f->data[i] & 0x0Fu) == 0x0Fu && (f->data[i] & 0x80u) == 0u) {
                m->enable_sent = true;
            }
        }
    }
}

static bool ours(const harness_t *h, uint16_t id, int *node, unsigned *fn)
{
    const unsigned n = id & 0x7Fu;
    *fn = id & 0x780u;
    if (n >= 0x70u) {
        *node = -1;
        return true; /* protocol v1 (its own checks are fuzz_node's) */
    }
    if (n < h->base || n >= (unsigned)h->base + CO_NODES) {
        return false;
    }
    *node = (int)(n - h->base);
    return *fn == 0x080u || *fn == 0x180u || *fn == 0x280u || *fn == 0x380u || *fn == 0x480u ||
           *fn == 0x580u || *fn == 0x700u;
}

static void check_sdo_answer(harness_t *h, int k, const agv_can_frame_t *f)
{
    co_model_t *m = &h->m[k];
    if (f->dlc != 8u) {
        fz_fail(0, "tick %u: node 0x%02X SDO answer of %u bytes", h->ticks, h->base + k, f->dlc);
    }
    const uint8_t cs = f->data[0] >> 5;
    const uint16_t index = (uint16_t)(f->data[1] | (f->data[2] << 8));
    if (cs == 4u) { /* abort */
        const uint32_t code = rd32(&f->data[4]);
        bool listed = false;
        for (size_t i = 0; i < sizeof k_aborts / sizeof k_aborts[0]; i++) {
            listed = listed || k_aborts[i] == code;
        }
        if (!listed) {
            fz_fail(0, "tick %u: node 0x%02X abort code 0x%08X is not in docs/canopen.md",
                    h->ticks, h->base + k, code);
        }
        if (code == 0x05040000u) {
            return; /* the server's own timeout: no request behind it */
        }
    }
    m->sdo_answers++;
    if (m->sdo_answers > m->sdo_requests) {
        fz_fail(0, "tick %u: node 0x%02X sent SDO answer %u to %u requests", h->ticks,
                h->base + k, m->sdo_answers, m->sdo_requests);
    }
    if ((cs == 3u || cs == 2u) && m->last_is_initiate &&
        (index != m->last_index || f->data[3] != m->last_sub)) {
        fz_fail(0, "tick %u: node 0x%02X answers 0x%04X:%u to a request for 0x%04X:%u", h->ticks,
                h->base + k, index, f->data[3], m->last_index, m->last_sub);
    }
}

static void check_outputs(harness_t *h)
{
    const agv_node_output_t *out = &h->out;
    if (out->tx_count > AGV_NODE_TX_MAX) {
        fz_fail(0, "tick %u: tx_count %u", h->ticks, out->tx_count);
    }
    for (unsigned i = 0; i < out->tx_count; i++) {
        const agv_can_frame_t *f = &out->tx[i];
        int k = -1;
        unsigned fn = 0;
        if (!ours(h, f->id, &k, &fn) || f->dlc > 8u) {
            fz_fail(0, "tick %u: sent id 0x%03X dlc %u: not one of ours", h->ticks, f->id, f->dlc);
        }
        if (k < 0) {
            continue;
        }
        co_model_t *m = &h->m[k];
        if (fn == 0x700u) {
            const uint8_t st = f->dlc >= 1u ? f->data[0] : 0xFFu;
            if (f->dlc != 1u) {
                fz_fail(0, "tick %u: node 0x%02X heartbeat of %u bytes", h->ticks, h->base + k,
                        f->dlc);
            }
            if (st == NMT_BOOT) {
                if (!m->boot_due) {
                    fz_fail(0, "tick %u: node 0x%02X boot-up without a reset", h->ticks,
                            h->base + k);
                }
                m->boot_due = false;
            } else if (m->consumer_set) {
                if (st != NMT_STOPPED && st != NMT_OPERATIONAL && st != NMT_PREOP) {
                    fz_fail(0, "tick %u: node 0x%02X heartbeat state 0x%02X", h->ticks,
                            h->base + k, st);
                }
                m->nmt = st; /* the error behaviour may have moved it */
            } else if (st != m->nmt) {
                fz_fail(0, "tick %u: node 0x%02X heartbeat state 0x%02X, the NMT commands say "
                        "0x%02X", h->ticks, h->base + k, st, m->nmt);
            }
            continue;
        }
        if (m->nmt == NMT_STOPPED && !m->consumer_set) {
            fz_fail(0, "tick %u: stopped node 0x%02X sent id 0x%03X", h->ticks, h->base + k, f->id);
        }
        if (fn >= 0x180u && fn <= 0x480u && m->nmt == NMT_PREOP && !m->consumer_set) {
            fz_fail(0, "tick %u: pre-operational node 0x%02X sent a PDO 0x%03X", h->ticks,
                    h->base + k, f->id);
        }
        if (fn == 0x580u) {
            check_sdo_answer(h, k, f);
        }
    }
    bool may_drive = true;
    for (int k = 1; k < CO_NODES; k++) {
        may_drive = may_drive && h->m[k].enable_sent;
    }
    if (out->drive && !may_drive) {
        fz_fail(0, "tick %u: bridges on, but not every drive was sent an enable operation since "
                "its last reset", h->ticks);
    }
    for (int w = 0; w < AGV_WHEEL_COUNT; w++) {
        const float d = out->duty[w];
        if (!(fabsf(d) <= h->max_duty + 1e-6f) || (!out->drive && d != 0.0f)) {
            fz_fail(0, "tick %u: duty %d = %g (drive %d, max %g)", h->ticks, w + 1, (double)d,
                    out->drive, (double)h->max_duty);
        }
    }
}

static void tick(harness_t *h)
{
    static int trace = -1;
    if (trace < 0) {
        trace = getenv("AGV_FUZZ_TRACE") != NULL;
    }
    for (unsigned i = 0; i < h->rx_n; i++) {
        if (trace) {
            const agv_can_frame_t *f = &h->rx[i];
            fprintf(stderr, "tick %u rx 0x%03X [%u]", h->ticks, f->id, f->dlc);
            for (unsigned b = 0; b < f->dlc; b++) {
                fprintf(stderr, " %02X", f->data[b]);
            }
            fputc('\n', stderr);
        }
        model_rx(h, &h->rx[i]);
    }
    h->in.rx = h->rx;
    h->in.rx_count = h->rx_n;
    agv_node_step(&h->node, &h->in, &h->out);
    h->rx_n = 0;
    h->ticks++;
    if (h->out.save_params) {
        g_image_len = agv_node_store_encode(&h->node, (uint32_t)h->ticks, g_image, sizeof g_image);
        agv_node_storage_done(&h->node, g_image_len > 0 ? 0 : -1);
    }
    if (h->out.load_stored) {
        agv_node_load_stored(&h->node, g_image_len > 0 ? g_image : NULL,
                             g_image_len > 0 ? (size_t)g_image_len : 0u);
    }
    check_outputs(h);
    for (int k = 0; k < CO_NODES; k++) {
        h->m[k].resetting = false; /* the stored image is loaded: pre-operational */
    }
}

static void gen_frame(harness_t *h, fz_in_t *in)
{
    const uint8_t kind = fz_u8(in);
    const uint8_t node = (uint8_t)(h->base + fz_u8(in) % CO_NODES);
    uint8_t d[8] = {0};
    switch (kind % 8u) {
    case 0: { /* NMT */
        static const uint8_t cmds[] = {0x01, 0x02, 0x80, 0x81, 0x82};
        const uint8_t sel = fz_u8(in);
        d[0] = sel < 240u ? cmds[sel % 5u] : sel;
        d[1] = (kind & 0x10u) != 0u ? 0u : node;
        queue(h, 0x000u, (kind & 0x20u) != 0u ? (uint8_t)(kind >> 6) : 2u, d);
        break;
    }
    case 1: /* SYNC */
        queue(h, 0x080u, (kind & 0x80u) != 0u ? 1u : 0u, d);
        break;
    case 2:
    case 3: { /* SDO request */
        static const uint8_t ccs[] = {0x2F, 0x2B, 0x27, 0x23, 0x22, 0x21, 0x40, 0x60, 0x70, 0x00,
                                      0x10, 0x80, 0xA0, 0xC0};
        const uint8_t sel = fz_u8(in);
        d[0] = sel < 224u ? ccs[sel % sizeof ccs] : sel;
        const uint8_t obj = fz_u8(in);
        const uint16_t index = obj < 224u ? k_objects[obj % (sizeof k_objects / 2u)] : fz_u16(in);
        d[1] = (uint8_t)index;
        d[2] = (uint8_t)(index >> 8);
        d[3] = fz_u8(in) % 8u;
        for (int i = 4; i < 8; i++) {
            d[i] = fz_u8(in);
        }
        queue(h, (uint16_t)(0x600u + node), (kind & 0x40u) != 0u ? fz_u8(in) % 9u : 8u, d);
        break;
    }
    case 4: { /* RPDO1 of a drive: a controlword step and a target */
        static const uint8_t cw[] = {0x06, 0x07, 0x0F, 0x00, 0x02, 0x80, 0x0F, 0x0F};
        d[0] = cw[fz_u8(in) % 8u];
        d[1] = (kind & 0x80u) != 0u ? 0x01u : 0u; /* halt */
        const int32_t v = (int32_t)(int16_t)fz_u16(in);
        memcpy(&d[2], &v, 4);
        queue(h, (uint16_t)(0x200u + node), 6u, d);
        break;
    }
    case 5: { /* any RPDO, any bytes */
        const uint8_t dlc = fz_u8(in) % 9u;
        for (int i = 0; i < 8; i++) {
            d[i] = fz_u8(in);
        }
        queue(h, (uint16_t)(0x200u + 0x100u * (kind >> 6) + node), dlc, d);
        break;
    }
    case 6: /* a master's heartbeat */
        d[0] = fz_u8(in) % 2u ? NMT_OPERATIONAL : fz_u8(in);
        queue(h, (uint16_t)(0x700u + (fz_u8(in) & 0x7Fu)), 1u, d);
        break;
    default: { /* any id below protocol v1's */
        uint16_t id = fz_u16(in) & 0x7FFu;
        if ((id & 0x7Fu) >= 0x70u) {
            id = (uint16_t)(id & ~0x10u); /* keep out of v1 (fuzz_node's) */
        }
        const uint8_t dlc = fz_u8(in) % 9u;
        for (int i = 0; i < 8; i++) {
            d[i] = fz_u8(in);
        }
        queue(h, id, dlc, d);
        break;
    }
    }
}

static void setup(harness_t *h, fz_in_t *in)
{
    memset(h, 0, sizeof *h);
    g_image_len = 0;
    const uint8_t flags = fz_u8(in);
    const uint8_t base = (uint8_t)(1u + fz_u8(in) % 0x6Bu);
    agv_params_t p;
    agv_params_load_preset(&p, (flags & 1u) != 0u ? AGV_PRESET_PAPER : AGV_PRESET_DEFAULT);
    (void)agv_param_set(&p, P_CANOPEN_ENABLE, 1.0f, false);
    (void)agv_param_set(&p, P_CANOPEN_NODE_ID, (float)base, false);
    h->base = (uint8_t)agv_param_get(&p, agv_param_find(P_CANOPEN_NODE_ID));
    h->max_duty = agv_param_get(&p, agv_param_find(P_MAX_DUTY));
    agv_node_init(&h->node, &p, true, AGV_PRESET_DEFAULT, 0u, 0);
    for (int k = 0; k < CO_NODES; k++) {
        reset_model(&h->m[k], true);
    }
    h->in.supply_v = 24.0f;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz_in_t in = {data, size};
    harness_t *h = &g_h;
    setup(h, &in);
    tick(h); /* the BOOT tick */
    while (fz_more(&in) && h->ticks < MAX_TICKS) {
        const uint8_t op = fz_u8(&in);
        if (op < 200u) {
            const unsigned frames = 1u + op % 4u;
            for (unsigned i = 0; i < frames; i++) {
                gen_frame(h, &in);
            }
            tick(h);
        } else {
            const unsigned n = 1u + (unsigned)(op - 200u) * (unsigned)(1u + fz_u8(&in) % 20u);
            for (unsigned i = 0; i < n && h->ticks < MAX_TICKS; i++) {
                tick(h);
            }
        }
    }
    if (getenv("AGV_FUZZ_TRACE") != NULL) { /* for writing seeds: where the script got to */
        fprintf(stderr, "fuzz_canopen: %u ticks, drive %d, base 0x%02X, node state %d\n", h->ticks,
                h->out.drive, h->base, h->node.state);
        for (int k = 0; k < CO_NODES; k++) {
            fprintf(stderr, "  node 0x%02X: nmt 0x%02X enable %d sdo %u/%u\n", h->base + k,
                    h->m[k].nmt, h->m[k].enable_sent, h->m[k].sdo_answers, h->m[k].sdo_requests);
        }
    }
    return 0;
}
