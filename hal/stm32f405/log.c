/*
 * Debug log on USART2 (PA2, 115200 8N1). hal_log() copies the line into a
 * ring buffer and returns; the TXE interrupt drains it. A line that does not
 * fit is dropped whole and counted. log_poll(), called once per tick, also
 * moves a bounded number of bytes while TXE is set: on the board it rarely
 * finds TXE set (the interrupt keeps the transmitter busy), but it keeps the
 * log flowing where TXE raises no interrupt (QEMU 7.2's USART model).
 * No printf: ll_*() build lines from numbers and strings.
 */
#include <errno.h>

#include "hal_internal.h"

#define LOG_RING_BYTES 2048u /* power of two */
#define LOG_LINE_MAX   200u  /* longer lines are cut */
#define LOG_ISR_BURST  32u   /* bytes per interrupt entry at most */
#define LOG_POLL_BURST 64u   /* bytes per log_poll() at most */

_Static_assert((LOG_RING_BYTES & (LOG_RING_BYTES - 1u)) == 0u, "ring size must be 2^n");

static char s_ring[LOG_RING_BYTES];
/* head: written by producers inside a critical section; tail: written by
 * the USART interrupt only. Free-running, wrapped by the mask. */
static volatile uint32_t s_head;
static volatile uint32_t s_tail;
static volatile uint32_t s_dropped;
static volatile bool s_ready;

void USART2_IRQHandler(void);

void log_init(void)
{
    RCC_APB1ENR |= RCC_APB1ENR_USART2EN;
    (void)RCC_APB1ENR;
    gpio_config(PIN_LOG_TX, GPIO_MODE_AF, GPIO_PULL_NONE, AF_USART2);
    gpio_config(PIN_LOG_RX, GPIO_MODE_AF, GPIO_PULL_UP, AF_USART2);
    USART_CR1(USART2_BASE) = 0u;
    /* Oversampling by 16: BRR = f_pclk / baud, fraction in the low 4 bits. */
    USART_BRR(USART2_BASE) = (g_clk.pclk1_hz + BOARD_LOG_BAUD / 2u) / BOARD_LOG_BAUD;
    USART_CR2(USART2_BASE) = 0u;
    USART_CR3(USART2_BASE) = 0u;
    USART_CR1(USART2_BASE) = USART_CR1_UE | USART_CR1_TE;
    nvic_enable(IRQ_USART2, PRIO_LOG);
    s_ready = true;
    if (s_head != s_tail) {
        USART_CR1(USART2_BASE) |= USART_CR1_TXEIE;
    }
}

uint32_t log_dropped(void)
{
    return s_dropped;
}

void hal_log(const char *line)
{
    if (line == NULL) {
        return;
    }
    size_t n = 0u;
    while (n < LOG_LINE_MAX && line[n] != '\0') {
        n++;
    }
    /* Several producers (application, HAL) may log: copy under a short
     * critical section so lines never interleave. */
    uint32_t pm = irq_save();
    uint32_t used = s_head - s_tail;
    if (n + 2u > LOG_RING_BYTES - used) {
        s_dropped++;
        irq_restore(pm);
        return;
    }
    uint32_t h = s_head;
    for (size_t i = 0u; i < n; i++) {
        s_ring[h++ & (LOG_RING_BYTES - 1u)] = line[i];
    }
    s_ring[h++ & (LOG_RING_BYTES - 1u)] = '\r';
    s_ring[h++ & (LOG_RING_BYTES - 1u)] = '\n';
    mem_barrier();
    s_head = h;
    if (s_ready) {
        USART_CR1(USART2_BASE) |= USART_CR1_TXEIE;
    }
    irq_restore(pm);
}

/* Moves up to max bytes while the transmitter takes them. Callers exclude
 * each other (the interrupt, or main context with interrupts masked). */
static void drain(uint32_t max)
{
    for (uint32_t i = 0u; i < max; i++) {
        if ((USART_SR(USART2_BASE) & USART_SR_TXE) == 0u) {
            return;
        }
        uint32_t t = s_tail;
        if (t == s_head) {
            USART_CR1(USART2_BASE) &= ~USART_CR1_TXEIE;
            return;
        }
        USART_DR(USART2_BASE) = (uint8_t)s_ring[t & (LOG_RING_BYTES - 1u)];
        s_tail = t + 1u;
    }
}

void USART2_IRQHandler(void)
{
    drain(LOG_ISR_BURST);
}

void log_poll(void)
{
    if (!s_ready) {
        return;
    }
    uint32_t pm = irq_save();
    drain(LOG_POLL_BURST);
    irq_restore(pm);
}

/* ---- line builder ------------------------------------------------------------ */

void ll_str(logline_t *l, const char *s)
{
    while (*s != '\0' && l->len + 1u < sizeof l->buf) {
        l->buf[l->len++] = *s++;
    }
    l->buf[l->len] = '\0';
}

void ll_init(logline_t *l, const char *prefix)
{
    l->len = 0u;
    l->buf[0] = '\0';
    ll_str(l, prefix);
}

void ll_u32(logline_t *l, uint32_t v)
{
    char tmp[11];
    size_t n = 0u;
    uint32_t rest = v;
    do {
        tmp[n++] = (char)('0' + (rest % 10u));
        rest /= 10u;
    } while (rest != 0u);
    char out[12];
    for (size_t i = 0u; i < n; i++) {
        out[i] = tmp[n - 1u - i];
    }
    out[n] = '\0';
    ll_str(l, out);
}

void ll_i32(logline_t *l, int32_t v)
{
    if (v < 0) {
        ll_str(l, "-");
        ll_u32(l, 0u - (uint32_t)v);
    } else {
        ll_u32(l, (uint32_t)v);
    }
}

void ll_hex(logline_t *l, uint32_t v)
{
    static const char digits[] = "0123456789ABCDEF";
    char out[11] = "0x";
    for (unsigned i = 0u; i < 8u; i++) {
        out[2u + i] = digits[(v >> (28u - 4u * i)) & 0xFu];
    }
    out[10] = '\0';
    ll_str(l, out);
}

void ll_errno(logline_t *l, int err)
{
    static const struct {
        int code;
        const char *name;
    } names[] = {
        {-EINVAL, "-EINVAL"},     {-ETIMEDOUT, "-ETIMEDOUT"}, {-EIO, "-EIO"},
        {-ENODEV, "-ENODEV"},     {-EAGAIN, "-EAGAIN"},       {-ENETDOWN, "-ENETDOWN"},
        {-EALREADY, "-EALREADY"}, {-ECANCELED, "-ECANCELED"},
    };
    if (err == 0) {
        ll_str(l, "0");
        return;
    }
    for (size_t i = 0u; i < sizeof names / sizeof names[0]; i++) {
        if (names[i].code == err) {
            ll_str(l, names[i].name);
            return;
        }
    }
    ll_i32(l, (int32_t)err);
}

void ll_emit(logline_t *l)
{
    hal_log(l->buf);
}
