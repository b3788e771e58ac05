/*
 * bxCAN1 on PB8 (RX) / PB9 (TX), transceiver standby on PC10.
 *
 * Bit timing from PCLK1 (42 MHz nominal): chosen by can_timing() as the
 * exact divider with the sample point nearest 87.5 %; for 42 MHz that gives
 *   125 kbit/s: BRP 21, 16 tq, TS1 13, TS2 2, SJW 2 -> 87.5 %
 *   250 kbit/s: BRP 12, 14 tq, TS1 11, TS2 2, SJW 2 -> 85.7 %
 *   500 kbit/s: BRP  6, 14 tq, TS1 11, TS2 2, SJW 2 -> 85.7 %
 *     1 Mbit/s: BRP  3, 14 tq, TS1 11, TS2 2, SJW 2 -> 85.7 %
 * (42 MHz has no exact 16-tq divider for 250 k..1 M; 85.7 % is within the
 * CiA 85..90 % band.)
 *
 * Receive: filters (16-bit mask mode, 2 per bank, banks 0..13; kept in RAM
 * and re-applied by hal_can_start) all feed FIFO0 so frames keep their
 * arrival order; FIFO0 and FIFO1 interrupts (same
 * priority, hence one producer) copy standard data frames into a ring that
 * hal_can_receive() (main context, the one consumer) empties.
 * Transmit: a software queue (producer: hal_can_send in main context)
 * drained into the three mailboxes, in request order (TXFP), by the TX
 * interrupt and by hal_can_send itself with interrupts masked.
 * Errors: bus-off is counted in the status-change interrupt; automatic
 * recovery is off (ABOM = 0): hal_can_recover() re-enters and leaves
 * initialisation mode, after which the controller rejoins the bus on its own
 * once it has seen 128 x 11 recessive bits.
 *
 * Ring indices are free-running 32-bit counters, each written by one side
 * only; data is written before the index that publishes it (mem_barrier).
 */
#include <errno.h>

#include "can_timing.h"
#include "hal_internal.h"

#define RX_RING 32u
#define TX_RING 32u
#define ENTER_INIT_TIMEOUT_US 2000u
#define LEAVE_INIT_TIMEOUT_US 10000u /* needs 11 recessive bits: 88 us at 125 k */
/* In the control loop: 11 recessive bits come after the longest frame
 * (160 bits with stuffing, 1.3 ms at 125 kbit/s). */
#define RECOVER_LEAVE_TIMEOUT_US 2000u
#define CAN_FILTERS_MAX (2u * CAN_FILTER_BANKS_CAN1)

_Static_assert((RX_RING & (RX_RING - 1u)) == 0u && (TX_RING & (TX_RING - 1u)) == 0u,
               "ring sizes must be 2^n");


static agv_can_frame_t s_rx[RX_RING];
static volatile uint32_t s_rx_head; /* RX interrupts */
static volatile uint32_t s_rx_tail; /* hal_can_receive */
static agv_can_frame_t s_tx[TX_RING];
static volatile uint32_t s_tx_head; /* hal_can_send */
static volatile uint32_t s_tx_tail; /* tx_pump, under exclusion */

static volatile bool s_started;
static volatile bool s_was_bus_off;
static volatile uint32_t s_bus_off_count;
static volatile uint32_t s_rx_overflow;
static volatile uint32_t s_tx_dropped;
static bool s_pins_ready;
/* The installed filters, re-applied after the controller reset in
 * hal_can_start(), so the call order does not matter. */
static agv_can_filter_t s_filters[2u * CAN_FILTER_BANKS_CAN1];
static size_t s_filter_count;

static void filters_apply(void);
void CAN1_TX_IRQHandler(void);
void CAN1_RX0_IRQHandler(void);
void CAN1_RX1_IRQHandler(void);
void CAN1_SCE_IRQHandler(void);

void can_early_init(void)
{
    /* Transceiver passive until the controller is up; the controller pins
     * stay inputs so nothing can drive the bus. */
    gpio_write(PIN_CAN_STB, true);
    gpio_config(PIN_CAN_STB, GPIO_MODE_OUT, GPIO_PULL_NONE, 0u);
    gpio_config(PIN_CAN_RX, GPIO_MODE_IN, GPIO_PULL_UP, 0u);
    gpio_config(PIN_CAN_TX, GPIO_MODE_IN, GPIO_PULL_UP, 0u);
    s_pins_ready = true;
}

static void irqs_off(void)
{
    nvic_disable(IRQ_CAN1_TX);
    nvic_disable(IRQ_CAN1_RX0);
    nvic_disable(IRQ_CAN1_RX1);
    nvic_disable(IRQ_CAN1_SCE);
}

/* "hal: CAN start 500000 bit/s (BRP 6 TS1 11 TS2 2 SJW 2 SP 857 permille): " */
static void log_start(logline_t *l, uint32_t bitrate, const can_timing_t *t)
{
    ll_init(l, "hal: CAN start ");
    ll_u32(l, bitrate);
    ll_str(l, " bit/s (BRP ");
    ll_u32(l, t->brp);
    ll_str(l, " TS1 ");
    ll_u32(l, t->ts1);
    ll_str(l, " TS2 ");
    ll_u32(l, t->ts2);
    ll_str(l, " SJW ");
    ll_u32(l, t->sjw);
    ll_str(l, " SP ");
    ll_u32(l, t->sp_permille);
    ll_str(l, " permille): ");
}

static int start_failed(uint32_t bitrate, const can_timing_t *t, int rc, const char *why)
{
    gpio_write(PIN_CAN_STB, true);
    hal_boot_flag(AGV_HAL_BOOT_CAN_INIT_FAILED);
    logline_t l;
    log_start(&l, bitrate, t);
    ll_errno(&l, rc);
    ll_str(&l, " (");
    ll_str(&l, why);
    ll_str(&l, ")");
    ll_emit(&l);
    return rc;
}

int hal_can_start(uint32_t bitrate_bps)
{
    if (bitrate_bps != 125000u && bitrate_bps != 250000u && bitrate_bps != 500000u &&
        bitrate_bps != 1000000u) {
        return -EINVAL;
    }
    if (!s_pins_ready) {
        return -ENODEV; /* hal_init() has not run */
    }
    can_timing_t t = {0u, 0u, 0u, 0u, 0u};
    if (can_timing(g_clk.pclk1_hz, bitrate_bps, &t) != 0) {
        return start_failed(bitrate_bps, &t, -EINVAL, "no exact bit timing at this PCLK1");
    }

    irqs_off();
    s_started = false;
    RCC_APB1ENR |= RCC_APB1ENR_CAN1EN;
    RCC_APB1RSTR |= RCC_APB1RSTR_CAN1RST;
    RCC_APB1RSTR &= ~RCC_APB1RSTR_CAN1RST;
    (void)RCC_APB1ENR;

    /* Leave sleep, request initialisation. */
    CAN_MCR = CAN_MCR_DBF | CAN_MCR_INRQ;
    if (!hal_poll_reg(&CAN_MSR, CAN_MSR_INAK | CAN_MSR_SLAK, CAN_MSR_INAK, ENTER_INIT_TIMEOUT_US)) {
        return start_failed(bitrate_bps, &t, -ETIMEDOUT,
                            "no INAK: controller did not enter initialisation mode");
    }
    gpio_config(PIN_CAN_RX, GPIO_MODE_AF, GPIO_PULL_UP, AF_CAN1);
    gpio_config(PIN_CAN_TX, GPIO_MODE_AF, GPIO_PULL_NONE, AF_CAN1);

    /* No automatic bus-off recovery, retransmission on, FIFOs overwrite
     * the oldest frame on overrun (counted), TX in request order. */
    CAN_MCR = CAN_MCR_DBF | CAN_MCR_INRQ | CAN_MCR_TXFP;
    CAN_BTR = ((t.brp - 1u) << CAN_BTR_BRP_Pos) | ((t.ts1 - 1u) << CAN_BTR_TS1_Pos) |
              ((t.ts2 - 1u) << CAN_BTR_TS2_Pos) | ((t.sjw - 1u) << CAN_BTR_SJW_Pos);
    CAN_IER = CAN_IER_TMEIE | CAN_IER_FMPIE0 | CAN_IER_FOVIE0 | CAN_IER_FMPIE1 |
              CAN_IER_FOVIE1 | CAN_IER_EWGIE | CAN_IER_EPVIE | CAN_IER_BOFIE | CAN_IER_ERRIE;
    filters_apply(); /* the reset above cleared the filter banks */
    s_rx_head = 0u;
    s_rx_tail = 0u;
    s_tx_head = 0u;
    s_tx_tail = 0u;
    s_was_bus_off = false;

    gpio_write(PIN_CAN_STB, false); /* transceiver on: the controller sees the bus */
    CAN_MCR = CAN_MCR_DBF | CAN_MCR_TXFP;
    if (!hal_poll_reg(&CAN_MSR, CAN_MSR_INAK, 0u, LEAVE_INIT_TIMEOUT_US)) {
        CAN_MCR = CAN_MCR_DBF | CAN_MCR_INRQ;
        return start_failed(bitrate_bps, &t, -ETIMEDOUT,
                            "INAK stuck: no 11 recessive bits on the bus");
    }
    s_started = true;
    nvic_enable(IRQ_CAN1_TX, PRIO_CAN);
    nvic_enable(IRQ_CAN1_RX0, PRIO_CAN);
    nvic_enable(IRQ_CAN1_RX1, PRIO_CAN);
    nvic_enable(IRQ_CAN1_SCE, PRIO_CAN);

    logline_t l;
    log_start(&l, bitrate_bps, &t);
    ll_str(&l, "0");
    ll_emit(&l);
    return 0;
}

static uint32_t filter_word(const agv_can_filter_t *f)
{
    /* Low half: identifier, high half: mask. RTR and IDE are always in the
     * mask and zero in the identifier: only standard data frames pass. */
    uint32_t id = ((uint32_t)f->match & 0x7FFu) << CAN_F16_STID_Pos;
    uint32_t mask = (((uint32_t)f->mask & 0x7FFu) << CAN_F16_STID_Pos) | CAN_F16_RTR | CAN_F16_IDE;
    return (mask << 16) | id;
}

static void filters_apply(void)
{
    const uint32_t banks_mask = (1u << CAN_FILTER_BANKS_CAN1) - 1u;
    CAN_FMR = (CAN_FMR & ~CAN_FMR_CAN2SB_Msk) | (CAN_FILTER_BANKS_CAN1 << CAN_FMR_CAN2SB_Pos) |
              CAN_FMR_FINIT;
    CAN_FA1R &= ~banks_mask;
    CAN_FM1R &= ~banks_mask;  /* mask mode */
    CAN_FS1R &= ~banks_mask;  /* two 16-bit filters per bank */
    CAN_FFA1R &= ~banks_mask; /* FIFO0 */
    for (size_t b = 0u; 2u * b < s_filter_count; b++) {
        const agv_can_filter_t *f0 = &s_filters[2u * b];
        const agv_can_filter_t *f1 = (2u * b + 1u < s_filter_count) ? &s_filters[2u * b + 1u] : f0;
        CAN_FR1(b) = filter_word(f0);
        CAN_FR2(b) = filter_word(f1);
        CAN_FA1R |= 1u << b;
    }
    CAN_FMR &= ~CAN_FMR_FINIT;
}

int hal_can_set_filters(const agv_can_filter_t *filters, size_t count)
{
    if (count > CAN_FILTERS_MAX || (count > 0u && filters == NULL)) {
        return -EINVAL;
    }
    for (size_t i = 0u; i < count; i++) {
        s_filters[i] = filters[i];
    }
    s_filter_count = count;
    RCC_APB1ENR |= RCC_APB1ENR_CAN1EN;
    (void)RCC_APB1ENR;
    filters_apply();
    return 0;
}

/* Moves queued frames into free mailboxes. Callers exclude each other: the
 * CAN interrupts share one priority, main context masks interrupts. */
static void tx_pump(void)
{
    for (unsigned k = 0u; k < 3u; k++) {
        uint32_t tail = s_tx_tail;
        if (tail == s_tx_head) {
            return;
        }
        uint32_t tsr = CAN_TSR;
        if ((tsr & CAN_TSR_TME_Msk) == 0u) {
            return;
        }
        uint32_t mb = (tsr >> CAN_TSR_CODE_Pos) & 3u;
        if (mb > 2u) {
            return;
        }
        mem_barrier();
        const agv_can_frame_t *f = &s_tx[tail & (TX_RING - 1u)];
        const uint8_t *d = f->data;
        CAN_TDTR(mb) = f->dlc;
        CAN_TDLR(mb) = (uint32_t)d[0] | ((uint32_t)d[1] << 8) | ((uint32_t)d[2] << 16) |
                       ((uint32_t)d[3] << 24);
        CAN_TDHR(mb) = (uint32_t)d[4] | ((uint32_t)d[5] << 8) | ((uint32_t)d[6] << 16) |
                       ((uint32_t)d[7] << 24);
        CAN_TIR(mb) = ((uint32_t)f->id << CAN_TIR_STID_Pos) | CAN_TIR_TXRQ;
        s_tx_tail = tail + 1u;
    }
}

int hal_can_send(const agv_can_frame_t *frame)
{
    if (frame == NULL || frame->id > 0x7FFu || frame->dlc > 8u) {
        return -EINVAL;
    }
    if (!s_started || (CAN_ESR & CAN_ESR_BOFF) != 0u) {
        return -ENETDOWN;
    }
    uint32_t head = s_tx_head;
    if (head - s_tx_tail >= TX_RING) {
        s_tx_dropped++;
        return -EAGAIN;
    }
    s_tx[head & (TX_RING - 1u)] = *frame;
    mem_barrier();
    s_tx_head = head + 1u;
    uint32_t pm = irq_save();
    tx_pump();
    irq_restore(pm);
    return 0;
}

int hal_can_receive(agv_can_frame_t *frame)
{
    uint32_t tail = s_rx_tail;
    if (frame == NULL || tail == s_rx_head) {
        return -EAGAIN;
    }
    mem_barrier(); /* read the slot only after seeing the index */
    *frame = s_rx[tail & (RX_RING - 1u)];
    mem_barrier();
    s_rx_tail = tail + 1u;
    return 0;
}

static void rx_fifo(uint32_t fifo)
{
    for (unsigned k = 0u; k < 3u; k++) { /* the FIFO holds 3 */
        uint32_t rfr = CAN_RFR(fifo);
        if ((rfr & CAN_RFR_FOVR) != 0u) {
            s_rx_overflow++;
            CAN_RFR(fifo) = CAN_RFR_FOVR | CAN_RFR_FULL;
        }
        if ((rfr & CAN_RFR_FMP_Msk) == 0u) {
            return;
        }
        uint32_t rir = CAN_RIR(fifo);
        uint32_t rdtr = CAN_RDTR(fifo);
        uint32_t lo = CAN_RDLR(fifo);
        uint32_t hi = CAN_RDHR(fifo);
        CAN_RFR(fifo) = CAN_RFR_RFOM;
        if ((rir & (CAN_RIR_IDE | CAN_RIR_RTR)) != 0u) {
            continue; /* the filters pass neither; ignore if one slips through */
        }
        uint32_t head = s_rx_head;
        if (head - s_rx_tail >= RX_RING) {
            s_rx_overflow++;
            continue;
        }
        agv_can_frame_t *f = &s_rx[head & (RX_RING - 1u)];
        f->id = (uint16_t)((rir >> CAN_RIR_STID_Pos) & 0x7FFu);
        uint32_t dlc = rdtr & CAN_DLC_Msk;
        f->dlc = (uint8_t)((dlc > 8u) ? 8u : dlc);
        for (unsigned i = 0u; i < 4u; i++) {
            f->data[i] = (uint8_t)(lo >> (8u * i));
            f->data[4u + i] = (uint8_t)(hi >> (8u * i));
        }
        mem_barrier();
        s_rx_head = head + 1u;
    }
}

void CAN1_RX0_IRQHandler(void)
{
    rx_fifo(0u);
}

void CAN1_RX1_IRQHandler(void)
{
    rx_fifo(1u);
}

void CAN1_TX_IRQHandler(void)
{
    CAN_TSR = CAN_TSR_RQCP0 | CAN_TSR_RQCP1 | CAN_TSR_RQCP2;
    tx_pump();
}

void CAN1_SCE_IRQHandler(void)
{
    uint32_t esr = CAN_ESR;
    CAN_MSR = CAN_MSR_ERRI;
    bool boff = (esr & CAN_ESR_BOFF) != 0u;
    if (boff && !s_was_bus_off) {
        s_bus_off_count++;
        /* Whatever waits is stale by the time the bus is back. */
        CAN_TSR = CAN_TSR_ABRQ0 | CAN_TSR_ABRQ1 | CAN_TSR_ABRQ2;
        s_tx_tail = s_tx_head;
    }
    s_was_bus_off = boff;
}

void hal_can_status(agv_can_status_t *status)
{
    if (status == NULL) {
        return;
    }
    uint32_t esr = s_started ? CAN_ESR : 0u;
    if (!s_started || (esr & CAN_ESR_BOFF) != 0u) {
        status->state = AGV_CAN_BUS_OFF; /* not started counts as off the bus */
    } else if ((esr & CAN_ESR_EPVF) != 0u) {
        status->state = AGV_CAN_ERROR_PASSIVE;
    } else if ((esr & CAN_ESR_EWGF) != 0u) {
        status->state = AGV_CAN_ERROR_WARNING;
    } else {
        status->state = AGV_CAN_ERROR_ACTIVE;
    }
    status->tec = (uint8_t)(esr >> CAN_ESR_TEC_Pos);
    status->rec = (uint8_t)(esr >> CAN_ESR_REC_Pos);
    status->bus_off_count = s_bus_off_count;
    status->rx_overflow = s_rx_overflow;
    status->tx_dropped = s_tx_dropped;
}

uint32_t can_last_error_code(void)
{
    return s_started ? (CAN_ESR >> CAN_ESR_LEC_Pos) & 7u : 0u;
}

int hal_can_recover(void)
{
    if (!s_started) {
        return -ENETDOWN;
    }
    if ((CAN_ESR & CAN_ESR_BOFF) == 0u) {
        return -EALREADY;
    }
    /* Enter and leave initialisation mode (RM0090, bus-off recovery with
     * ABOM = 0). Leaving needs 11 recessive bits, at most one frame on a
     * busy bus: a bus held dominant keeps INAK set, and the node asks again
     * later. Both waits are bounded (hal_poll_reg). */
    CAN_MCR = CAN_MCR_DBF | CAN_MCR_TXFP | CAN_MCR_INRQ;
    if (!hal_poll_reg(&CAN_MSR, CAN_MSR_INAK, CAN_MSR_INAK, ENTER_INIT_TIMEOUT_US)) {
        CAN_MCR = CAN_MCR_DBF | CAN_MCR_TXFP; /* withdraw the request */
        return -ETIMEDOUT;
    }
    s_was_bus_off = false;
    CAN_MCR = CAN_MCR_DBF | CAN_MCR_TXFP;
    if (!hal_poll_reg(&CAN_MSR, CAN_MSR_INAK, 0u, RECOVER_LEAVE_TIMEOUT_US)) {
        /* INRQ stays clear: the controller leaves by itself once the bus
         * shows 11 recessive bits. */
        return -ETIMEDOUT;
    }
    /* Leaving init starts the 128 x 11 recessive-bit count; not waited for
     * here, hal_can_status() shows when the controller is back. */
    return 0;
}
