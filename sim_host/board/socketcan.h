/*
 * Linux SocketCAN adapter for the host tools and the host simulation.
 *
 * sim_host/board/socketcan.c is the only file of the project that includes the
 * Linux CAN and socket headers; this header passes only ints, plain structs
 * and agv_can_frame_t. One CAN_RAW socket per call of socketcan_open, bound to
 * one interface, non-blocking.
 *
 * Only classic CAN 2.0A data frames (11-bit id, dlc 0..8) travel through
 * this API. Extended-id, RTR and CAN FD frames are never delivered (they
 * are skipped on receive); error frames from the driver become events.
 *
 * Every function that can fail returns a negative errno value (<errno.h>);
 * the values each can return are listed with it.
 */
#ifndef SOCKETCAN_H
#define SOCKETCAN_H

#include <stddef.h>
#include <stdint.h>

#include "agv/can_frame.h"

/* ---- error events ------------------------------------------------------------
 * Bits of socketcan_event_t.flags, decoded from a driver's error frame
 * (linux/can/error.h: the class in the id, data[1] the controller status,
 * data[6]/data[7] TEC/REC). A real controller (e.g. an USB adapter) sends
 * them; vcan only carries those another socket writes (tests/vcan/
 * test_can_errors.py). What the simulated board makes of each:
 * docs/simulation.md, "CAN error frames". */
#define SOCKETCAN_EV_BUS_OFF       (1u << 0)  /* controller went bus-off */
#define SOCKETCAN_EV_ERROR_PASSIVE (1u << 1)  /* TEC or REC reached 128 */
#define SOCKETCAN_EV_ERROR_WARNING (1u << 2)  /* TEC or REC reached 96 */
#define SOCKETCAN_EV_ERROR_ACTIVE  (1u << 3)  /* back to error-active */
#define SOCKETCAN_EV_RESTARTED     (1u << 4)  /* controller restarted after bus-off */
#define SOCKETCAN_EV_RX_OVERFLOW   (1u << 5)  /* controller receive buffer overflow */
#define SOCKETCAN_EV_TX_OVERFLOW   (1u << 6)  /* controller transmit buffer overflow */
#define SOCKETCAN_EV_TX_TIMEOUT    (1u << 7)  /* frame not sent in time (by the driver) */
#define SOCKETCAN_EV_NO_ACK        (1u << 8)  /* nobody acknowledged a frame */
#define SOCKETCAN_EV_COUNTERS      (1u << 9)  /* tx_errors and rx_errors are valid */
#define SOCKETCAN_EV_ARB_LOST      (1u << 10) /* a frame lost arbitration (retried by the controller) */
#define SOCKETCAN_EV_OTHER         (1u << 15) /* another error class (protocol, transceiver...) */

typedef struct {
    uint32_t flags;    /* SOCKETCAN_EV_* */
    uint8_t tx_errors; /* transmit error counter (TEC), if SOCKETCAN_EV_COUNTERS */
    uint8_t rx_errors; /* receive error counter (REC), if SOCKETCAN_EV_COUNTERS */
} socketcan_event_t;

/* Return values of socketcan_recv (>= 0). */
#define SOCKETCAN_RX_SKIPPED 0 /* only non-classic frames were pending (see socketcan_recv) */
#define SOCKETCAN_RX_DATA    1 /* *f holds a classic data frame */
#define SOCKETCAN_RX_EVENT   2 /* *ev holds an error event */

/* Opens a CAN_RAW socket on interface `iface` (e.g. "vcan0") and stores its
 * descriptor in *fd. The socket is non-blocking and close-on-exec, receives
 * every standard data frame of other sockets and nodes (until
 * socketcan_set_filters), never its own frames, and error frames for bus-off,
 * controller state changes (warning, passive, active, overflow), restarts,
 * transmit timeouts, missing ACKs, lost arbitration and error counters. Frames it sends are still looped back
 * to the other sockets of this machine (candump, a simulator).
 * Receive timestamps are the kernel's (CLOCK_REALTIME).
 * Errors: -EINVAL null argument, empty name or longer than 15 characters;
 * -ENODEV no interface of that name; -EMEDIUMTYPE the interface is not a CAN
 * interface; -ENETDOWN the interface is down; -EAFNOSUPPORT the kernel has
 * no SocketCAN (CAN_RAW) support; -EACCES/-EPERM not permitted; other
 * -errno from socket(2)/bind(2)/setsockopt(2). */
int socketcan_open(const char *iface, int *fd);

/* Replaces the receive filters: a frame is received when, for some i,
 * (id & mask[i]) == (match[i] & mask[i]). match and mask are 11-bit values;
 * only standard data frames ever match. n == 0 receives no data frames at
 * all (error events still arrive). One filter {0, 0} receives everything.
 * Errors: -EINVAL null array with n > 0, n > 512, a value above 0x7FF, or a
 * bad fd; other -errno from setsockopt(2). */
int socketcan_set_filters(int fd, const uint16_t *match, const uint16_t *mask, size_t n);

/* Queues one frame for transmission (never blocks).
 * Errors: -EINVAL null frame, id > 0x7FF or dlc > 8, bad fd; -EAGAIN the
 * socket's or the interface's transmit queue is full (ENOBUFS or EAGAIN
 * from the kernel: retry later; persistent on a bus where nobody
 * acknowledges or in bus-off); -ENETDOWN interface down (or bus-off without
 * automatic restart); -EIO short write; other -errno from write(2). */
int socketcan_send(int fd, const agv_can_frame_t *f);

/* Discards every frame already queued on the socket, e.g. frames that
 * arrived under the previous filters (the socket receives everything from
 * socketcan_open until socketcan_set_filters). Error frames are discarded too, but
 * their flags are ORed into ev->flags (ev may be NULL; its counters are
 * those of the last error frame). Reads at most 65536 frames.
 * Returns the number of frames discarded, or -EINVAL bad fd, -ENETDOWN,
 * other -errno from recvmsg(2). */
int socketcan_drain(int fd, socketcan_event_t *ev);

/* Receives one pending frame without blocking. Returns
 *   SOCKETCAN_RX_DATA (1): *f holds a classic data frame;
 *   SOCKETCAN_RX_EVENT (2): *ev holds an error event (its flags are never 0);
 *   SOCKETCAN_RX_SKIPPED (0): it read and dropped 32 extended-id, RTR or
 *     malformed frames in a row and stopped there (bounded work per call);
 *     call again;
 *   -EAGAIN: nothing pending; -EINVAL bad fd; -ENETDOWN the interface went
 *   down; other -errno from recvmsg(2).
 * f, ev and timestamp_ns may be NULL (that part is discarded). On 1 and 2,
 * *timestamp_ns is the kernel's receive time in ns since the epoch
 * (CLOCK_REALTIME), or the time of the call if the kernel gave none. */
int socketcan_recv(int fd, agv_can_frame_t *f, socketcan_event_t *ev, uint64_t *timestamp_ns);

/* Waits until the socket is readable (a frame, an event or an error is
 * pending) or timeout_ms passes (< 0: forever, 0: just check).
 * Returns 1 readable, 0 timeout, -EINTR interrupted by a signal, -EINVAL
 * bad fd, other -errno from poll(2). */
int socketcan_wait(int fd, int timeout_ms);

/* Writes a readable list of the event's flags ("bus-off, error-passive,
 * TEC=128 REC=0") into buf (always NUL-terminated when n > 0). Returns buf. */
char *socketcan_event_str(const socketcan_event_t *ev, char *buf, size_t n);

/* Closes the socket (fd < 0 is ignored). */
void socketcan_close(int fd);

#endif /* SOCKETCAN_H */
