/*
 * Linux SocketCAN adapter: the one file that includes the Linux CAN and
 * socket headers. See sim_host/board/socketcan.h for the contract.
 */
#include "board/socketcan.h"

#include <errno.h>
#include <fcntl.h>
#include <net/if.h>
#include <net/if_arp.h>
#include <poll.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/uio.h>
#include <time.h>
#include <unistd.h>

#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>

#ifndef ARPHRD_CAN
#define ARPHRD_CAN 280 /* linux/if_arp.h; glibc's net/if_arp.h may lack it */
#endif

/* Skipped frames read per socketcan_recv call before it returns (bounds the
 * work of one call when someone floods the bus with extended frames). */
#define SKIP_LIMIT 32
#define FILTER_MAX 512 /* CAN_RAW_FILTER_MAX */

static uint64_t now_realtime_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
}

static int neg_errno(void)
{
    return errno != 0 ? -errno : -EIO;
}

int socketcan_open(const char *iface, int *fd)
{
    if (iface == NULL || fd == NULL || iface[0] == '\0' || strlen(iface) >= IFNAMSIZ) {
        return -EINVAL;
    }
    /* Name first: "no such interface" is the clearer message even on a
     * kernel without CAN support. */
    const unsigned idx = if_nametoindex(iface);
    if (idx == 0u) {
        return errno == ENODEV || errno == ENXIO || errno == 0 ? -ENODEV : -errno;
    }
    const int s = socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC | SOCK_NONBLOCK, CAN_RAW);
    if (s < 0) {
        return errno == EPROTONOSUPPORT ? -EAFNOSUPPORT : neg_errno();
    }
    int rc; /* set on every path to fail */
    struct ifreq ifr;
    memset(&ifr, 0, sizeof ifr);
    memcpy(ifr.ifr_name, iface, strlen(iface) + 1u);
    if (ioctl(s, SIOCGIFHWADDR, &ifr) < 0) {
        rc = neg_errno();
        goto fail;
    }
    if (ifr.ifr_hwaddr.sa_family != ARPHRD_CAN) {
        rc = -EMEDIUMTYPE;
        goto fail;
    }
    if (ioctl(s, SIOCGIFFLAGS, &ifr) < 0) {
        rc = neg_errno();
        goto fail;
    }
    if ((ifr.ifr_flags & IFF_UP) == 0) {
        rc = -ENETDOWN;
        goto fail;
    }

    const int off = 0;
    const int on = 1;
    const can_err_mask_t err_mask = CAN_ERR_BUSOFF | CAN_ERR_CRTL | CAN_ERR_RESTARTED |
                                    CAN_ERR_TX_TIMEOUT | CAN_ERR_ACK;
    if (setsockopt(s, SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, &off, sizeof off) < 0 ||
        setsockopt(s, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, sizeof err_mask) < 0) {
        rc = neg_errno();
        goto fail;
    }
    /* Kernel receive timestamps; not fatal if refused (recv falls back). */
    (void)setsockopt(s, SOL_SOCKET, SO_TIMESTAMPNS, &on, sizeof on);
    /* A large receive buffer: a monitor that is briefly descheduled (one CPU
     * under User-Mode Linux) must not lose telemetry at ~900 frames/s. As
     * root the size is forced past rmem_max; otherwise the kernel caps it. */
    const int rcvbuf = 4 * 1024 * 1024;
    if (setsockopt(s, SOL_SOCKET, SO_RCVBUFFORCE, &rcvbuf, sizeof rcvbuf) < 0) {
        (void)setsockopt(s, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
    }

    struct sockaddr_can addr;
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    addr.can_ifindex = (int)idx;
    if (bind(s, (const struct sockaddr *)&addr, sizeof addr) < 0) {
        rc = neg_errno();
        goto fail;
    }
    *fd = s;
    return 0;

fail:
    close(s);
    return rc;
}

int socketcan_set_filters(int fd, const uint16_t *match, const uint16_t *mask, size_t n)
{
    if (fd < 0 || n > FILTER_MAX || (n > 0u && (match == NULL || mask == NULL))) {
        return -EINVAL;
    }
    struct can_filter flt[FILTER_MAX];
    for (size_t i = 0; i < n; i++) {
        if (match[i] > CAN_SFF_MASK || mask[i] > CAN_SFF_MASK) {
            return -EINVAL;
        }
        /* EFF and RTR bits in the mask with 0 in the id: standard data
         * frames only. */
        flt[i].can_id = match[i];
        flt[i].can_mask = (canid_t)mask[i] | CAN_EFF_FLAG | CAN_RTR_FLAG;
    }
    if (setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, n > 0u ? flt : NULL,
                   (socklen_t)(n * sizeof flt[0])) < 0) {
        return errno == EBADF || errno == ENOTSOCK ? -EINVAL : neg_errno();
    }
    return 0;
}

int socketcan_send(int fd, const agv_can_frame_t *f)
{
    if (fd < 0 || f == NULL || f->id > CAN_SFF_MASK || f->dlc > CAN_MAX_DLEN) {
        return -EINVAL;
    }
    struct can_frame cf;
    memset(&cf, 0, sizeof cf);
    cf.can_id = f->id;
    cf.can_dlc = f->dlc;
    memcpy(cf.data, f->data, f->dlc);
    const ssize_t w = write(fd, &cf, sizeof cf);
    if (w == (ssize_t)sizeof cf) {
        return 0;
    }
    if (w >= 0) {
        return -EIO;
    }
    switch (errno) {
    case EAGAIN:
#if EWOULDBLOCK != EAGAIN
    case EWOULDBLOCK:
#endif
    case ENOBUFS:
        return -EAGAIN;
    case EBADF:
    case ENOTSOCK:
        return -EINVAL;
    default:
        return neg_errno();
    }
}

static void decode_error_frame(const struct can_frame *cf, socketcan_event_t *ev)
{
    const canid_t cls = cf->can_id & CAN_ERR_MASK;
    uint32_t fl = 0u;
    if ((cls & CAN_ERR_BUSOFF) != 0u) {
        fl |= SOCKETCAN_EV_BUS_OFF;
    }
    if ((cls & CAN_ERR_RESTARTED) != 0u) {
        fl |= SOCKETCAN_EV_RESTARTED;
    }
    if ((cls & CAN_ERR_TX_TIMEOUT) != 0u) {
        fl |= SOCKETCAN_EV_TX_TIMEOUT;
    }
    if ((cls & CAN_ERR_ACK) != 0u) {
        fl |= SOCKETCAN_EV_NO_ACK;
    }
    if ((cls & CAN_ERR_CRTL) != 0u && cf->can_dlc >= 2u) {
        const uint8_t c = cf->data[1];
        if ((c & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)) != 0u) {
            fl |= SOCKETCAN_EV_ERROR_PASSIVE;
        }
        if ((c & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING)) != 0u) {
            fl |= SOCKETCAN_EV_ERROR_WARNING;
        }
        if ((c & CAN_ERR_CRTL_ACTIVE) != 0u) {
            fl |= SOCKETCAN_EV_ERROR_ACTIVE;
        }
        if ((c & CAN_ERR_CRTL_RX_OVERFLOW) != 0u) {
            fl |= SOCKETCAN_EV_RX_OVERFLOW;
        }
        if ((c & CAN_ERR_CRTL_TX_OVERFLOW) != 0u) {
            fl |= SOCKETCAN_EV_TX_OVERFLOW;
        }
    }
    if ((cls & ~(canid_t)(CAN_ERR_BUSOFF | CAN_ERR_RESTARTED | CAN_ERR_TX_TIMEOUT | CAN_ERR_ACK |
                          CAN_ERR_CRTL | CAN_ERR_CNT)) != 0u) {
        fl |= SOCKETCAN_EV_OTHER;
    }
    ev->tx_errors = 0u;
    ev->rx_errors = 0u;
    /* Drivers fill data[6]/data[7] with TEC/REC; CAN_ERR_CNT says so
     * explicitly on newer kernels. */
    if (((cls & CAN_ERR_CNT) != 0u || (cls & CAN_ERR_CRTL) != 0u) && cf->can_dlc == 8u) {
        fl |= SOCKETCAN_EV_COUNTERS;
        ev->tx_errors = cf->data[6];
        ev->rx_errors = cf->data[7];
    }
    if (fl == 0u) {
        fl = SOCKETCAN_EV_OTHER; /* e.g. CRTL with an unspecified status */
    }
    ev->flags = fl;
}

int socketcan_recv(int fd, agv_can_frame_t *f, socketcan_event_t *ev, uint64_t *timestamp_ns)
{
    if (fd < 0) {
        return -EINVAL;
    }
    for (int skipped = 0; skipped < SKIP_LIMIT; skipped++) {
        struct canfd_frame cf; /* room for an FD frame, should one arrive */
        struct iovec iov = { .iov_base = &cf, .iov_len = sizeof cf };
        union {
            char buf[CMSG_SPACE(sizeof(struct timespec))];
            struct cmsghdr align;
        } ctl;
        struct msghdr msg;
        memset(&msg, 0, sizeof msg);
        msg.msg_iov = &iov;
        msg.msg_iovlen = 1;
        msg.msg_control = ctl.buf;
        msg.msg_controllen = sizeof ctl.buf;

        const ssize_t r = recvmsg(fd, &msg, MSG_DONTWAIT);
        if (r < 0) {
            if (errno == EAGAIN || errno == EWOULDBLOCK) {
                return -EAGAIN;
            }
            return errno == EBADF || errno == ENOTSOCK ? -EINVAL : neg_errno();
        }
        if (r != (ssize_t)CAN_MTU) {
            continue; /* CAN FD or truncated: not ours */
        }
        struct can_frame c;
        memcpy(&c, &cf, sizeof c);
        const bool is_err = (c.can_id & CAN_ERR_FLAG) != 0u;
        if (!is_err && ((c.can_id & (CAN_EFF_FLAG | CAN_RTR_FLAG)) != 0u || c.can_dlc > 8u)) {
            continue; /* extended id, remote request or malformed */
        }

        uint64_t ts = 0u;
        for (struct cmsghdr *cm = CMSG_FIRSTHDR(&msg); cm != NULL; cm = CMSG_NXTHDR(&msg, cm)) {
            if (cm->cmsg_level == SOL_SOCKET && cm->cmsg_type == SCM_TIMESTAMPNS) {
                struct timespec t;
                memcpy(&t, CMSG_DATA(cm), sizeof t);
                ts = (uint64_t)t.tv_sec * 1000000000u + (uint64_t)t.tv_nsec;
            }
        }
        if (timestamp_ns != NULL) {
            *timestamp_ns = ts != 0u ? ts : now_realtime_ns();
        }

        if (is_err) {
            socketcan_event_t e;
            decode_error_frame(&c, &e);
            if (ev != NULL) {
                *ev = e;
            }
            return SOCKETCAN_RX_EVENT;
        }
        if (f != NULL) {
            f->id = (uint16_t)(c.can_id & CAN_SFF_MASK);
            f->dlc = c.can_dlc;
            memset(f->data, 0, sizeof f->data);
            memcpy(f->data, c.data, c.can_dlc);
        }
        return SOCKETCAN_RX_DATA;
    }
    return SOCKETCAN_RX_SKIPPED;
}

int socketcan_drain(int fd, socketcan_event_t *ev)
{
    if (fd < 0) {
        return -EINVAL;
    }
    int n = 0;
    while (n < 65536) {
        socketcan_event_t e;
        const int r = socketcan_recv(fd, NULL, &e, NULL);
        if (r == -EAGAIN) {
            break;
        }
        if (r < 0) {
            return r;
        }
        if (r == SOCKETCAN_RX_EVENT && ev != NULL) {
            ev->flags |= e.flags;
            ev->tx_errors = e.tx_errors;
            ev->rx_errors = e.rx_errors;
        }
        n++;
    }
    return n;
}

int socketcan_wait(int fd, int timeout_ms)
{
    if (fd < 0) {
        return -EINVAL;
    }
    struct pollfd p = { .fd = fd, .events = POLLIN, .revents = 0 };
    const int r = poll(&p, 1, timeout_ms < 0 ? -1 : timeout_ms);
    if (r < 0) {
        return neg_errno();
    }
    if (r > 0 && (p.revents & POLLNVAL) != 0) {
        return -EINVAL;
    }
    /* POLLERR (e.g. interface went down) counts as readable: recv reports it. */
    return r > 0 ? 1 : 0;
}

char *socketcan_event_str(const socketcan_event_t *ev, char *buf, size_t n)
{
    static const struct {
        uint32_t bit;
        const char *name;
    } k_names[] = {
        { SOCKETCAN_EV_BUS_OFF, "bus-off" },
        { SOCKETCAN_EV_ERROR_PASSIVE, "error-passive" },
        { SOCKETCAN_EV_ERROR_WARNING, "error-warning" },
        { SOCKETCAN_EV_ERROR_ACTIVE, "back to error-active" },
        { SOCKETCAN_EV_RESTARTED, "controller restarted" },
        { SOCKETCAN_EV_RX_OVERFLOW, "controller rx overflow" },
        { SOCKETCAN_EV_TX_OVERFLOW, "controller tx overflow" },
        { SOCKETCAN_EV_TX_TIMEOUT, "tx timeout" },
        { SOCKETCAN_EV_NO_ACK, "no ACK" },
        { SOCKETCAN_EV_OTHER, "other bus error" },
    };
    if (buf == NULL || n == 0u) {
        return buf;
    }
    buf[0] = '\0';
    if (ev == NULL) {
        return buf;
    }
    size_t len = 0u;
    for (size_t i = 0; i < sizeof k_names / sizeof k_names[0]; i++) {
        if ((ev->flags & k_names[i].bit) != 0u && len < n) {
            const int w = snprintf(buf + len, n - len, "%s%s", len > 0u ? ", " : "",
                                   k_names[i].name);
            len = w > 0 ? len + (size_t)w : len;
        }
    }
    if ((ev->flags & SOCKETCAN_EV_COUNTERS) != 0u && len < n) {
        (void)snprintf(buf + len, n - len, "%sTEC=%u REC=%u", len > 0u ? ", " : "",
                       (unsigned)ev->tx_errors, (unsigned)ev->rx_errors);
    }
    return buf;
}

void socketcan_close(int fd)
{
    if (fd >= 0) {
        close(fd);
    }
}
