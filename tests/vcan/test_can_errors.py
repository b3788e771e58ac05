#!/usr/bin/python3
"""CAN controller error frames, end to end.

A real SocketCAN driver reports its controller's state in error frames
(CAN_ERR_FLAG | class bits; data[1] the controller status, data[6]/[7] TEC and
REC: linux/can/error.h). vcan has no controller, but it carries error frames
that a raw socket writes, to every socket on the interface. This test writes
them for the controller agv_sim uses (sim_host/board/socketcan.c decodes them,
sim_host/board/sim_board.c applies them) and checks, from the telemetry the
firmware sends and from agvctl, what docs/simulation.md ("CAN error frames")
and docs/can-protocol.md ("State machine and faults", "Watchdog") promise: the
node's bus state, no fault, the bus-off recovery after 100 ms, the watchdog
stop while the node is deaf, and the warnings CAN_PASSIVE and BUS_OFF_SEEN.

The error-frame layout below is written from linux/can/error.h, not taken
from the adapter. Run inside sim_host/vcan/with-vcan (tests/vcan/
run_firmware_suite.sh). The last line is 'N passed, M failed'.
"""
import argparse
import os
import subprocess
import sys
import threading
import time

import can

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from test_firmware_vcan import (STATE_ENABLED, inverse_kinematics,  # noqa: E402
                                on_an_unbroken_stream, run_suite)

# linux/can/error.h: classes (in the id) and data[1] controller status bits
ERR_TX_TIMEOUT, ERR_LOSTARB, ERR_CRTL, ERR_ACK = 0x001, 0x002, 0x004, 0x020
ERR_BUSOFF, ERR_RESTARTED, ERR_CNT = 0x040, 0x100, 0x200
CRTL_RX_OVERFLOW, CRTL_TX_OVERFLOW = 0x01, 0x02
CRTL_RX_WARNING, CRTL_TX_WARNING, CRTL_RX_PASSIVE, CRTL_TX_PASSIVE = 0x04, 0x08, 0x10, 0x20
CRTL_ACTIVE = 0x40

# BUS_STATUS bus_state (docs/can-protocol.md)
ERROR_ACTIVE, ERROR_WARNING, ERROR_PASSIVE, BUS_OFF = 0, 1, 2, 3
# HEARTBEAT warnings
W_CMD_TIMEOUT, W_CAN_PASSIVE, W_BUS_OFF_SEEN = 1 << 0, 1 << 3, 1 << 4
VX = 0.3


def error_frame(h, cls, ctrl=0, tec=0, rec=0, data0=0):
    """One error frame as a driver would write it (dlc 8, CAN_ERR_DLC)."""
    h.bus.send(can.Message(is_error_frame=True, is_extended_id=False, arbitration_id=cls,
                           data=bytes([data0, ctrl, 0, 0, 0, 0, tec, rec])))


class Stream:
    """A host that keeps sending TWIST_CMD at 50 Hz, as a navigation stack
    would, whatever the bus does."""

    def __init__(self, h, vx):
        self.h, self.vx, self.run = h, vx, True
        self.t = threading.Thread(target=self._loop, daemon=True)
        self.t.start()

    def _loop(self):
        while self.run:
            self.h.send("TWIST_CMD", vx=self.vx, vy=0.0, wz=0.0)
            time.sleep(0.02)

    def stop(self):
        self.run = False
        self.t.join()


def after(h, name, since, timeout=2.0, pred=lambda v: True, what=None):
    """The first `name` frame received after `since` that satisfies pred."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for _, v in h.history_of(name, since):
            if pred(v):
                return v
        time.sleep(0.01)
    raise AssertionError("no %s after the event%s within %.1f s (last: %s)"
                         % (name, " with " + what if what else "", timeout, h.get(name)))


def bus_status_is(h, since, state, tec=None, rec=None):
    def ok(v):
        return int(v["bus_state"]) == state and (tec is None or int(v["tec"]) == tec) \
            and (rec is None or int(v["rec"]) == rec)
    return after(h, "BUS_STATUS", since, pred=ok,
                 what="bus_state %d tec %s rec %s" % (state, tec, rec))


def settle(seconds=0.25):
    """Telemetry that reflects the event: BUS_STATUS, DIAG and HEARTBEAT
    leave every 100 ms."""
    time.sleep(seconds)


def no_fault_and_driving(h, since):
    hb = after(h, "HEARTBEAT", since)
    assert int(hb["state"]) == STATE_ENABLED and int(hb["faults"]) == 0, hb
    ref = after(h, "WHEEL_REF", since)
    want = inverse_kinematics(VX, 0.0, 0.0)
    assert abs(ref["w1"] - want[0]) < 0.01, ("not driving", ref, want)
    return hb


def wait_driving(h):
    """Until the wheel references have reached the stream's twist (the ramp
    from a watchdog stop takes up to about a second)."""
    want = inverse_kinematics(VX, 0.0, 0.0)[0]
    h.wait_for(lambda: abs(h.get("WHEEL_REF")["w1"] - want) < 0.005, 3.0, "the twist reached")
    settle()


class RunningMonitor:
    """agvctl monitor started in the background; the constructor returns once it
    has printed its first decoded frame, so an event injected after that
    falls inside its window even when the machine is slow to start it."""

    def __init__(self, seconds, *args):
        self.p = subprocess.Popen(["build/host/agvctl", "monitor", "--duration", str(seconds)]
                                  + list(args), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True)
        self.first = self.p.stdout.readline()

    def result(self):
        """(exit status, stdout, stderr) once it has ended."""
        out, err = self.p.communicate(timeout=30)
        return self.p.returncode, self.first + out, err


def monitor(seconds, *args):
    """agvctl monitor, as an integrator would run it: (exit status, stdout,
    stderr)."""
    return RunningMonitor(seconds, *args).result()


def lines_of(out, name):
    return [ln for ln in out.splitlines() if (" %s " % name) in ln]


def monitor_warnings(out):
    """The warnings field of every HEARTBEAT line agvctl printed."""
    return [int(ln.split("warnings=")[1].split()[0], 16) for ln in lines_of(out, "HEARTBEAT")]


CHECKS = []


def check(fn):
    CHECKS.append(fn)
    return fn


@check
@on_an_unbroken_stream
def warning_and_passive_are_reported_not_faulted(h, fw):
    h.send("MODE_CMD", mode=1)
    h.wait_for(lambda: h.state() == STATE_ENABLED, 3.0, "ENABLED")
    s = Stream(h, VX)
    try:
        wait_driving(h)
        t = time.monotonic()
        error_frame(h, ERR_CRTL | ERR_CNT, CRTL_TX_WARNING, tec=100, rec=3)
        bus_status_is(h, t, ERROR_WARNING, 100, 3)
        settle()
        hb = no_fault_and_driving(h, time.monotonic() - 0.15)
        assert not int(hb["warnings"]) & W_CAN_PASSIVE, "CAN_PASSIVE at error-warning: %s" % hb

        # error-passive while agvctl watches: it reports the controller's
        # state change, and decodes the node's own report of it
        mon = RunningMonitor(1.0)
        t = time.monotonic()
        error_frame(h, ERR_CRTL | ERR_CNT, CRTL_TX_PASSIVE, tec=130, rec=3)
        bus_status_is(h, t, ERROR_PASSIVE, 130, 3)
        settle()
        hb = no_fault_and_driving(h, time.monotonic() - 0.15)
        assert int(hb["warnings"]) & W_CAN_PASSIVE, "no CAN_PASSIVE at error-passive: %s" % hb
        rc, out, err = mon.result()
        assert rc == 0, (rc, err)
        assert "reports: error-passive, TEC=130 REC=3" in err, err
        assert any("bus_state=passive" in ln and "tec=130" in ln
                   for ln in lines_of(out, "BUS_STATUS")), out[-2000:]
        assert any(w & W_CAN_PASSIVE for w in monitor_warnings(out)), out[-2000:]

        # receive side passive; then a frame with the counters alone
        # (CAN_ERR_CNT) moves them without a state change
        t = time.monotonic()
        error_frame(h, ERR_CRTL | ERR_CNT, CRTL_RX_PASSIVE, tec=0, rec=128)
        bus_status_is(h, t, ERROR_PASSIVE, 0, 128)
        t = time.monotonic()
        error_frame(h, ERR_CNT, tec=20, rec=127)
        bus_status_is(h, t, ERROR_PASSIVE, 20, 127)

        # back to error-active: the warning goes
        t = time.monotonic()
        error_frame(h, ERR_CRTL | ERR_CNT, CRTL_ACTIVE, tec=0, rec=0)
        bus_status_is(h, t, ERROR_ACTIVE, 0, 0)
        settle()
        hb = no_fault_and_driving(h, time.monotonic() - 0.15)
        assert not int(hb["warnings"]) & (W_CAN_PASSIVE | W_BUS_OFF_SEEN), hb
    finally:
        s.stop()


def gaps(h, name, since):
    ts = h.kernel_times_of(name, since)
    return max(b - a for a, b in zip(ts, ts[1:])) if len(ts) > 1 else None


@check
def bus_off_deaf_watchdog_stop_and_recovery(h, fw):
    """Bus-off while a host streams twists: the node neither hears nor sends
    for the 100 ms until it asks to recover, so the watchdog (100 ms) stops
    the base; after the recovery both error counters are 0, the next command
    resumes the motion, BUS_OFF_SEEN stays, no fault."""
    s = Stream(h, VX)
    try:
        wait_driving(h)
        # counters up first (passive), so that the recovery has to clear them
        t = time.monotonic()
        error_frame(h, ERR_CRTL | ERR_CNT, CRTL_RX_PASSIVE, tec=0, rec=130)
        bus_status_is(h, t, ERROR_PASSIVE, 0, 130)
        settle()
        diag0, bs0 = h.get("DIAG"), h.get("BUS_STATUS")
        t_off = time.monotonic()
        error_frame(h, ERR_BUSOFF)
        time.sleep(0.03)
        h.send("TWIST_CMD", vx=VX, vy=0.0, wz=0.0, corrupt_crc=True)  # a deaf node never counts it
        time.sleep(0.6)
        gap = gaps(h, "ODOM_POSE", t_off - 0.1)
        # 100 ms deaf and mute, plus the scheduling of one CPU in UML
        assert gap is not None and 0.08 <= gap <= 0.35, "telemetry gap %.3f s" % gap
        bs = bus_status_is(h, t_off + 0.2, ERROR_ACTIVE)
        assert int(bs["bus_off_count"]) == int(bs0["bus_off_count"]) + 1, (bs0, bs)
        assert int(bs["tec"]) == 0 and int(bs["rec"]) == 0, "error counters after recovery: %s" % bs
        assert int(bs["rej_crc"]) == int(bs0["rej_crc"]), "heard a frame while bus-off: %s" % bs
        diag = after(h, "DIAG", t_off + 0.2)
        assert int(diag["cmd_timeouts"]) == int(diag0["cmd_timeouts"]) + 1, \
            "the watchdog did not expire while the node was deaf: %s -> %s" % (diag0, diag)
        hb = no_fault_and_driving(h, time.monotonic() - 0.15)
        assert int(hb["warnings"]) & W_BUS_OFF_SEEN and not int(hb["warnings"]) & W_CAN_PASSIVE, hb
        print("     bus-off: telemetry gap %.0f ms, bus_off_count %d, cmd_timeouts +1, resumed"
              % (gap * 1e3, int(bs["bus_off_count"])))
    finally:
        s.stop()
    rc, out, err = monitor(0.5)
    assert rc == 0, (rc, err)
    assert any("bus_off_count=1 " in ln for ln in lines_of(out, "BUS_STATUS")), out[-1500:]
    ws = monitor_warnings(out)
    assert ws and all(w & W_BUS_OFF_SEEN and not w & W_CAN_PASSIVE for w in ws), out[-1500:]


@check
def kernel_restart_ends_bus_off(h, fw):
    """With restart-ms below the node's 100 ms, the kernel restarts the
    controller itself and says so (CAN_ERR_RESTARTED): the node is back then."""
    s = Stream(h, VX)
    try:
        wait_driving(h)
        bs0 = h.get("BUS_STATUS")
        t_off = time.monotonic()
        error_frame(h, ERR_BUSOFF)
        time.sleep(0.04)
        error_frame(h, ERR_RESTARTED)
        time.sleep(0.4)
        gap = gaps(h, "ODOM_POSE", t_off - 0.1)
        assert gap is not None and gap < 0.09, "telemetry gap %.3f s after a 40 ms restart" % gap
        bs = bus_status_is(h, t_off + 0.1, ERROR_ACTIVE, 0, 0)
        assert int(bs["bus_off_count"]) == int(bs0["bus_off_count"]) + 1, (bs0, bs)
        no_fault_and_driving(h, time.monotonic() - 0.15)
    finally:
        s.stop()


@check
def host_tool_sees_the_shared_controller_go_bus_off(h, fw):
    """agvctl on the same interface shares the controller: it reports the
    bus-off and gives up with exit status 4 (bus failure)."""
    mon = RunningMonitor(2.0)
    error_frame(h, ERR_BUSOFF)
    rc, _, err = mon.result()
    assert rc == 4, (rc, err)
    assert "reports: bus-off" in err and "is bus-off" in err, err


@check
@on_an_unbroken_stream
def lost_arbitration_and_missing_ack_change_nothing(h, fw):
    """Arbitration lost: the controller sends the frame again once the bus is
    free (that is how CAN prioritises); no ACK: the error counters carry its
    effect. Neither moves the node's state or a counter."""
    s = Stream(h, VX)
    try:
        wait_driving(h)
        bs0, diag0 = h.get("BUS_STATUS"), h.get("DIAG")
        for k in range(5):
            error_frame(h, ERR_LOSTARB, data0=k + 1)  # data[0]: the bit where it was lost
            error_frame(h, ERR_ACK)
            time.sleep(0.02)
        settle(0.3)
        bs, diag = h.get("BUS_STATUS"), h.get("DIAG")
        for k in ("bus_state", "tec", "rec", "bus_off_count"):
            assert bs[k] == bs0[k], (k, bs0, bs)
        for k in ("tx_dropped", "rx_overflow"):
            assert diag[k] == diag0[k], (k, diag0, diag)
        hb = no_fault_and_driving(h, time.monotonic() - 0.15)
        assert not int(hb["warnings"]) & W_CAN_PASSIVE, hb
    finally:
        s.stop()


@check
@on_an_unbroken_stream
def tx_timeout_and_controller_overflows_are_counted(h, fw):
    """A frame the driver gave up on (tx timeout) or a transmit overflow is a
    frame lost: DIAG tx_dropped; a receive overflow lost received frames:
    DIAG rx_overflow. No state change, no fault."""
    s = Stream(h, VX)
    try:
        wait_driving(h)
        diag0 = h.get("DIAG")
        t = time.monotonic()
        error_frame(h, ERR_TX_TIMEOUT)
        error_frame(h, ERR_TX_TIMEOUT)
        error_frame(h, ERR_CRTL | ERR_CNT, CRTL_TX_OVERFLOW)
        error_frame(h, ERR_CRTL | ERR_CNT, CRTL_RX_OVERFLOW)
        diag = after(h, "DIAG", t + 0.05,
                     pred=lambda v: v["tx_dropped"] == diag0["tx_dropped"] + 3
                     and v["rx_overflow"] == diag0["rx_overflow"] + 1,
                     what="tx_dropped +3, rx_overflow +1")
        bus_status_is(h, t, ERROR_ACTIVE)
        no_fault_and_driving(h, time.monotonic() - 0.15)
        print("     tx timeout x2 + tx overflow: tx_dropped %d -> %d; rx overflow: rx_overflow %d -> %d"
              % (diag0["tx_dropped"], diag["tx_dropped"], diag0["rx_overflow"], diag["rx_overflow"]))
    finally:
        s.stop()
        h.send("MODE_CMD", mode=0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sim", default="build/host/agv_sim")
    ap.add_argument("--dbc", default="docs/agv_can.dbc")
    ap.add_argument("--channel", default="vcan0")
    args = ap.parse_args()
    return run_suite("vcan error frames", CHECKS, args,
                     before=lambda h: h.wait_for(lambda: h.state() is not None, 5.0, "a HEARTBEAT"))


if __name__ == "__main__":
    sys.exit(main())
