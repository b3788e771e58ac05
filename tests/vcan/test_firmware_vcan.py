#!/usr/bin/python3
"""The firmware over a real SocketCAN bus.

agv_sim (the unchanged firmware application on the simulated board) runs in
real time on vcan0. This test is an independent host: it builds every frame
from docs/agv_can.dbc with canmatrix, computes CRCs and inverse kinematics
itself, talks through python-can, and checks what the firmware does.

Run inside sim_host/vcan/with-vcan with Debian's /usr/bin/python3. The last line
is 'N passed, M failed'.
"""
import argparse
import math
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time

import can
import canmatrix.formats
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from crc8_j1850 import crc8_j1850  # noqa: E402  (independent of the C codec)

NODE = 1
R, A_HALF, B_HALF = 0.0762, 0.30, 0.25
C = -(A_HALF + B_HALF)
A_ROWS = [(1, 1, C), (1, -1, C), (-1, -1, C), (-1, 1, C)]  # paper Eq 1

WARN_CMD_TIMEOUT = 1 << 0
FAULT_ESTOP_CMD = 1 << 0
STATE_IDLE, STATE_ENABLED, STATE_FAULT = 1, 2, 3


def inverse_kinematics(vx, vy, wz):
    return [(a * vx + b * vy + c * wz) / R for a, b, c in A_ROWS]


class Host:
    """A host on the bus: DBC-built commands, decoded telemetry."""

    def __init__(self, dbc_path, channel):
        self.db = canmatrix.formats.loadp_flat(dbc_path)
        self.channel = channel
        self.bus = can.Bus(interface="socketcan", channel=channel)
        # ~900 telemetry frames/s: a large buffer so that a descheduled test
        # (one CPU in User-Mode Linux) loses none.
        # SO_RCVBUFFORCE (33 on Linux; Python has no name for it) passes
        # rmem_max as root.
        try:
            self.bus.socket.setsockopt(socket.SOL_SOCKET, getattr(socket, "SO_RCVBUFFORCE", 33),
                                       4 << 20)
        except OSError:
            self.bus.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.counters = {}
        self.latest = {}
        self.history = {}
        self.kernel_times = {}
        self.lock = threading.Lock()
        self.running = True
        self.thread = threading.Thread(target=self._rx, daemon=True)
        self.thread.start()

    def _rx(self):
        # Only store raw frames here: decoding every telemetry frame with
        # canmatrix would starve the single CPU of User-Mode Linux.
        sizes = {f.arbitration_id.id: (f.name, f.size) for f in self.db.frames}
        while self.running:
            msg = self.bus.recv(0.1)
            if msg is None or msg.is_extended_id or msg.arbitration_id not in sizes:
                continue
            name, size = sizes[msg.arbitration_id]
            if len(msg.data) != size:
                continue
            # (when this thread took it, the data, when the kernel received it:
            # behind a busy thread the first time compresses gaps, the last not)
            entry = (time.monotonic(), bytes(msg.data), msg.timestamp)
            with self.lock:
                self.latest[name] = entry
                self.history.setdefault(name, []).append(entry)
                recent = self.kernel_times.setdefault(name, [])
                recent.append((msg.timestamp, entry[1]))  # kernel receive time
                del recent[:-64]

    def decode(self, name, data):
        frame = self.db.frame_by_name(name)
        return {k: float(v.phys_value) for k, v in frame.decode(data).items()}

    def history_of(self, name, since=0.0):
        with self.lock:
            entries = [e for e in self.history.get(name, []) if e[0] >= since]
        return [(e[0], self.decode(name, e[1])) for e in entries]

    def kernel_times_of(self, name, since=0.0):
        """The kernel's receive times of the `name` frames this thread took
        after `since` (its own clock): for gaps and periods."""
        with self.lock:
            return [e[2] for e in self.history.get(name, []) if e[0] >= since]

    def close(self):
        self.running = False
        self.thread.join()
        self.bus.shutdown()

    def frame_bytes(self, name, counter=None, dlc=None, corrupt_crc=False, **phys):
        frame = self.db.frame_by_name(name)
        raw = {}
        for s in frame.signals:
            if s.name in phys:
                value = phys[s.name]
                raw[s.name] = value if s.is_float else int(round(value / float(s.factor)))
            else:
                raw[s.name] = 0
        if "counter" in raw:
            if counter is None:
                counter = (self.counters.get(name, 0) + 1) & 0xF
                self.counters[name] = counter
            raw["counter"] = counter
        data = bytearray(frame.encode(raw))
        if "crc" in [s.name for s in frame.signals]:
            i = frame.signal_by_name("crc").start_bit // 8
            fid = frame.arbitration_id.id
            data[i] = crc8_j1850([fid & 0xFF, fid >> 8] + [b for j, b in enumerate(data) if j != i])
            if corrupt_crc:
                data[i] ^= 0x5A
        if dlc is not None:
            data = data[:dlc]
        return frame.arbitration_id.id, bytes(data)

    def send(self, name, **kw):
        fid, data = self.frame_bytes(name, **kw)
        self.bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))

    def get(self, name):
        with self.lock:
            entry = self.latest.get(name)
        return self.decode(name, entry[1]) if entry else None

    def wait_for(self, predicate, timeout, what):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                if predicate():
                    return True
            except (TypeError, KeyError):
                pass
            time.sleep(0.01)
        raise AssertionError("timed out after %.1f s waiting for %s" % (timeout, what))

    def state(self):
        hb = self.get("HEARTBEAT")
        return int(hb["state"]) if hb else None

    def stream_twist(self, vx, vy, wz, seconds, rate=50.0):
        period = 1.0 / rate
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.send("TWIST_CMD", vx=vx, vy=vy, wz=wz)
            time.sleep(period)

    def param(self, op, param, value=0.0, timeout=2.0, attempts=4):
        """One PARAM_REQ and its PARAM_RSP. Sent again (up to three times) if no answer came
        (the requests are idempotent), as a host would on a loaded bus."""
        for _ in range(attempts):
            t0 = time.monotonic()
            self.send("PARAM_REQ", op=op, param=param, value=value)
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                for _, r in self.history_of("PARAM_RSP", t0):
                    if int(r["param"]) == param and int(r["op"]) == op:
                        return int(r["status"]), r["value"]
                time.sleep(0.01)
        raise AssertionError("no PARAM_RSP for op %d param 0x%04X" % (op, param))


class Firmware:
    """agv_sim on the bus, restartable with the same storage file."""

    def __init__(self, binary, channel, nv_path):
        # The firmware runs at a higher priority than this test: inside
        # User-Mode Linux both share one CPU, and a real controller is never
        # starved by its host either.
        self.nv_path = nv_path
        self.cmd = ["nice", "-n", "-10", binary, "--can", channel, "--nv", nv_path]
        self.proc = None

    def start(self, *extra):
        self.proc = subprocess.Popen(self.cmd + list(extra), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True)

    def stop(self):
        if self.proc and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        out = self.proc.stderr.read() if self.proc else ""
        self.proc = None
        return out


def restart_firmware(h, fw, *args):
    """Restarts agv_sim and waits for a HEARTBEAT of the new process (a
    frame of the old one may still sit in this host's receive backlog)."""
    fw.stop()
    time.sleep(0.2)
    t0 = time.monotonic()
    fw.start(*args)
    h.wait_for(lambda: any(int(v["state"]) == STATE_IDLE
                           for _, v in h.history_of("HEARTBEAT", t0 + 0.1)),
               5.0, "IDLE after a restart")


CHECKS = []


def check(fn):
    CHECKS.append(fn)
    return fn


def on_an_unbroken_stream(fn):
    """Marks a check whose premise is a command stream without a gap beyond
    cmd_timeout_ms: if it fails and the node's watchdog fired meanwhile (DIAG
    cmd_timeouts rose), a loaded machine starved the host's stream (or the
    simulation) and the node did its job; run_suite then runs the check again,
    up to RETRIES_ON_A_STARVED_STREAM times, and says so."""
    fn.unbroken_stream = True
    return fn


RETRIES_ON_A_STARVED_STREAM = 2


def cmd_timeouts(h):
    """DIAG cmd_timeouts from a DIAG received from now on (it leaves every
    100 ms), or None when none came."""
    t = time.monotonic()
    end = t + 0.5
    while time.monotonic() < end:
        fresh = h.history_of("DIAG", t)
        if fresh:
            return int(fresh[-1][1]["cmd_timeouts"])
        time.sleep(0.02)
    return None


def run_check(h, fw, fn):
    """One check, run again when it failed on a starved stream (see
    on_an_unbroken_stream); raises the last AssertionError otherwise."""
    for attempt in range(RETRIES_ON_A_STARVED_STREAM + 1):
        before = cmd_timeouts(h) if getattr(fn, "unbroken_stream", False) else None
        try:
            fn(h, fw)
            return
        except AssertionError as e:
            after = cmd_timeouts(h) if before is not None else None
            # (the counter saturates at 255: from there no rise shows)
            fired = after - before if after is not None else 0
            if fired == 0 or attempt == RETRIES_ON_A_STARVED_STREAM:
                raise
            print("RETRY %s: the watchdog fired %d time(s) during the check, so the host's "
                  "stream had a gap beyond cmd_timeout_ms (a loaded machine); it failed with: %s"
                  % (fn.__name__, fired, e), flush=True)


@check
def heartbeat_and_idle(h, fw):
    h.wait_for(lambda: h.state() == STATE_IDLE, 3.0, "HEARTBEAT state IDLE")
    hb = h.get("HEARTBEAT")
    assert int(hb["protocol_version"]) == 2, hb
    t0 = time.monotonic()
    time.sleep(1.6)
    # counted on the kernel's receive times over one second: this thread may
    # be behind the bus inside a busy User-Mode Linux
    ts = h.kernel_times_of("HEARTBEAT", t0)
    n = len([t for t in ts if t - ts[0] < 1.0]) if ts else 0
    assert 7 <= n <= 13, "heartbeats in 1 s: %d (want about 10)" % n


@check
@on_an_unbroken_stream
def twist_settles_to_inverse_kinematics(h, fw):
    h.send("MODE_CMD", mode=1)
    h.wait_for(lambda: h.state() == STATE_ENABLED, 3.0, "ENABLED")
    vx, vy, wz = 0.3, 0.1, 0.2
    h.stream_twist(vx, vy, wz, 2.0)
    want = inverse_kinematics(vx, vy, wz)
    ref = h.get("WHEEL_REF")
    speed = h.get("WHEEL_SPEED")
    twist = h.get("BODY_TWIST")
    for i in range(4):
        assert abs(ref["w%d" % (i + 1)] - want[i]) < 0.005, ("WHEEL_REF", i, ref, want)
        assert abs(speed["w%d" % (i + 1)] - want[i]) < 0.02 * abs(want[i]) + 0.05, \
            ("WHEEL_SPEED", i, speed, want)
    assert abs(twist["vx"] - vx) < 0.01 and abs(twist["vy"] - vy) < 0.01 \
        and abs(twist["wz"] - wz) < 0.02, twist
    assert abs(twist["slip"]) < 0.05, twist


@check
@on_an_unbroken_stream
def odometry_integrates_the_measured_twist(h, fw):
    t0 = time.monotonic()
    h.stream_twist(0.4, 0.0, 0.0, 1.5)
    time.sleep(0.05)
    poses = h.history_of("ODOM_POSE", t0)
    twists = h.history_of("BODY_TWIST", poses[0][0])
    # Both messages leave every 10 ms of the firmware's time, so the twists
    # between the first and the last pose are len(poses) - 1 periods. Receive
    # times inside User-Mode Linux are too jittery to integrate with.
    n = len(poses) - 1
    start, end = poses[0][1], poses[-1][1]
    dx = dy = 0.0
    for _, v in twists[:n]:
        th = start["theta"]
        dx += (v["vx"] * math.cos(th) - v["vy"] * math.sin(th)) * 0.01
        dy += (v["vx"] * math.sin(th) + v["vy"] * math.cos(th)) * 0.01
    moved = math.hypot(end["x"] - start["x"], end["y"] - start["y"])
    assert moved > 0.3, (start, end)
    assert abs(moved - math.hypot(dx, dy)) < 0.02 * moved + 0.005, (moved, dx, dy, n)


@check
def watchdog_stops_the_base_and_a_fresh_command_resumes(h, fw):
    h.stream_twist(0.3, 0.0, 0.0, 0.5)
    # silence: after 100 ms the warning, then a ramp to standstill
    h.wait_for(lambda: int(h.get("HEARTBEAT")["warnings"]) & WARN_CMD_TIMEOUT, 3.0,
               "CMD_TIMEOUT warning")
    h.wait_for(lambda: all(abs(h.get("WHEEL_REF")["w%d" % i]) < 1e-3 for i in range(1, 5)), 3.0,
               "wheel references at zero")
    assert h.state() == STATE_ENABLED  # not latched by default
    h.stream_twist(0.2, 0.0, 0.0, 0.5)
    assert not int(h.get("HEARTBEAT")["warnings"]) & WARN_CMD_TIMEOUT
    assert h.get("WHEEL_REF")["w1"] > 1.0


@check
def corrupt_stale_and_malformed_frames_are_rejected_and_counted(h, fw):
    h.stream_twist(0.2, 0.0, 0.0, 0.3)
    time.sleep(0.15)
    base = dict(h.get("BUS_STATUS"))
    # bad CRC, sent continuously: counted, and it must not keep the base alive
    end = time.monotonic() + 0.6
    sent_bad = 0
    while time.monotonic() < end:
        h.send("TWIST_CMD", vx=0.2, vy=0.0, wz=0.0, corrupt_crc=True)
        sent_bad += 1
        time.sleep(0.02)
    assert int(h.get("HEARTBEAT")["warnings"]) & WARN_CMD_TIMEOUT, "bad-CRC frames fed the watchdog"
    # a repeated counter
    h.send("TWIST_CMD", vx=0.1, vy=0.0, wz=0.0, counter=5)
    time.sleep(0.01)
    h.send("TWIST_CMD", vx=0.1, vy=0.0, wz=0.0, counter=5)
    # wrong DLC
    h.send("TWIST_CMD", vx=0.1, vy=0.0, wz=0.0, dlc=7)
    delta = lambda key: h.get("BUS_STATUS")[key] - base[key]
    h.wait_for(lambda: delta("rej_crc") == sent_bad and delta("rej_counter") >= 1
               and delta("rej_dlc") >= 1, 3.0,
               "%d CRC, 1 counter and 1 DLC rejects counted in BUS_STATUS" % sent_bad)
    assert delta("rej_crc") == sent_bad, (sent_bad, base, h.get("BUS_STATUS"))
    # NaN parameter value: answered NOT_A_NUMBER, counted as a range reject
    status, _ = h.param(1, 0x0705, float("nan"))
    assert status == 6, status
    h.wait_for(lambda: delta("rej_range") >= 1, 3.0, "the NaN counted as a range reject")


@check
def parameter_write_save_restart_read_back(h, fw):
    status, value = h.param(1, 0x0705, 250.0)  # cmd_timeout_ms
    assert status == 0 and value == 250.0, (status, value)
    status, value = h.param(0, 0x0705)
    assert status == 0 and value == 250.0, (status, value)
    status, _ = h.param(1, 0x0705, 1e9)
    assert status == 2, status                 # out of range
    status, _ = h.param(1, 0x0701, 3)          # node_id while enabled
    assert status == 3, status
    status, _ = h.param(2, 0)                  # save while enabled
    assert status == 3, status
    h.send("MODE_CMD", mode=0)
    h.wait_for(lambda: h.state() == STATE_IDLE, 3.0, "IDLE")
    status, _ = h.param(2, 0)
    assert status == 0, status
    restart_firmware(h, fw)
    status, value = h.param(0, 0x0705)
    assert status == 0 and value == 250.0, ("after restart", status, value)
    status, _ = h.param(3, 0)                  # restore defaults (RAM)
    assert status == 0
    status, value = h.param(0, 0x0705)
    assert value == 100.0, value


@check
def power_loss_during_save_loses_nothing(h, fw):
    """--fault nv-tear:N cuts the power half way through the N-th flash write
    of a save (each save writes the older copy first, then the newer)."""
    for tear, expect in ((1, 100.0), (2, 250.0)):
        fw.stop()
        if os.path.exists(fw.nv_path):
            os.remove(fw.nv_path)
        restart_firmware(h, fw, "--fault", "nv-tear:%d" % tear)
        status, _ = h.param(1, 0x0705, 250.0)
        assert status == 0, status
        status, _ = h.param(2, 0)
        assert status == 5, ("a torn write must be reported", tear, status)
        restart_firmware(h, fw)
        status, value = h.param(0, 0x0705)
        # tear 1: the old copy survives; tear 2: the new copy was complete
        assert status == 0 and value == expect, (tear, status, value)
        hb = h.get("HEARTBEAT")
        assert not int(hb["warnings"]) & (1 << 5), "fell back to defaults (NV_DEFAULTS)"


@check
def a_half_failed_save_never_risks_the_only_good_copy(h, fw):
    """Save 1 completes its first copy and loses the second (write 2 torn);
    save 2 then loses its first write (write 3 torn). The complete copy of
    save 1 must not be the one save 2 erased first."""
    fw.stop()
    if os.path.exists(fw.nv_path):
        os.remove(fw.nv_path)
    restart_firmware(h, fw, "--fault", "nv-tear:2", "--fault", "nv-tear:3")
    assert h.param(1, 0x0705, 250.0)[0] == 0
    assert h.param(2, 0)[0] == 5, "second copy torn: reported"
    assert h.param(1, 0x0705, 300.0)[0] == 0
    assert h.param(2, 0)[0] == 5, "first write of the second save torn: reported"
    restart_firmware(h, fw)
    status, value = h.param(0, 0x0705)
    assert status == 0 and value == 250.0, ("the complete copy of the first save", status, value)
    assert not int(h.get("HEARTBEAT")["warnings"]) & (1 << 5), "fell back to defaults"


@check
def estop_latches_until_clear(h, fw):
    h.send("MODE_CMD", mode=1)
    h.wait_for(lambda: h.state() == STATE_ENABLED, 3.0, "ENABLED")
    h.send("MODE_CMD", mode=2)
    h.wait_for(lambda: h.state() == STATE_FAULT, 3.0, "FAULT after estop")
    assert int(h.get("HEARTBEAT")["faults"]) & FAULT_ESTOP_CMD
    base = h.get("DIAG")["rej_state"]
    h.stream_twist(0.3, 0.0, 0.0, 0.3)
    h.wait_for(lambda: h.get("DIAG")["rej_state"] > base, 3.0, "twist in FAULT refused")
    assert all(abs(h.get("MOTOR_VOLTAGE")["v%d" % i]) < 1e-6 for i in range(1, 5))
    h.send("MODE_CMD", mode=1)  # enable is refused in FAULT
    time.sleep(0.3)
    assert h.state() == STATE_FAULT
    h.send("MODE_CMD", mode=3)
    h.wait_for(lambda: h.state() == STATE_IDLE, 3.0, "IDLE after clear_faults")
    assert int(h.get("HEARTBEAT")["faults"]) == 0


@check
def command_to_wheel_reference_latency(h, fw):
    """Time from a TWIST_CMD leaving this host to the first WHEEL_REF that
    reflects it, with WHEEL_REF sent every tick (1 ms) for the measurement.
    A second socket receives only WHEEL_REF (kernel filter), so the test's
    own speed does not enter the figure; times are the kernel's."""
    ref_id, _ = h.frame_bytes("WHEEL_REF")
    probe = can.Bus(interface="socketcan", channel=h.channel,
                    can_filters=[{"can_id": ref_id, "can_mask": 0x7FF}])
    # The main socket takes only what this test reads meanwhile: inside a
    # loaded User-Mode Linux the reader thread cannot keep up with the full
    # telemetry plus a 1 kHz WHEEL_REF, and a full receive queue drops the
    # PARAM_RSP frames.
    h.bus.set_filters([{"can_id": h.db.frame_by_name(n).arbitration_id.id, "can_mask": 0x7FF}
                       for n in ("HEARTBEAT", "PARAM_RSP")])
    status, _ = h.param(1, 0x0902, 1.0)  # period_wheel_ref_ms
    assert status == 0, status
    h.send("MODE_CMD", mode=1)
    h.wait_for(lambda: h.state() == STATE_ENABLED, 3.0, "ENABLED")
    latencies = []
    try:
        for k in range(12):
            h.stream_twist(0.0, 0.0, 0.0, 0.35)  # at rest: the stop ramp takes 0.3 s
            while probe.recv(0.0) is not None:
                pass
            sent = time.time()
            h.send("TWIST_CMD", vx=0.3, vy=0.0, wz=0.0)
            deadline = time.monotonic() + 2.0
            while time.monotonic() < deadline:
                msg = probe.recv(0.5)
                if msg is not None and h.decode("WHEEL_REF", bytes(msg.data))["w1"] > 0.0:
                    latencies.append((msg.timestamp - sent) * 1e3)
                    break
            else:
                raise AssertionError("no WHEEL_REF reflected the command")
    finally:
        probe.shutdown()
        h.stream_twist(0.0, 0.0, 0.0, 0.1)
        h.param(1, 0x0902, 10.0)
        h.bus.set_filters(None)
    latencies.sort()
    print("     command -> WHEEL_REF latency over vcan: median %.2f ms, p90 %.2f ms, max %.2f ms "
          "(%d samples)" % (latencies[len(latencies) // 2], latencies[int(len(latencies) * 0.9)],
                            latencies[-1], len(latencies)))
    # The figure is a measurement (docs/performance.md), not a timing
    # criterion: inside User-Mode Linux on a shared machine it moves with the
    # load (0.7-1.4 ms quiet, 10 ms with a load of 10 on two cores). The
    # bound only catches a command that waits for something (a tick it
    # should not need, a telemetry period, the next command).
    assert latencies[len(latencies) // 2] < 50.0, latencies


def run_suite(suite, checks, args, before=None):
    """Runs the checks against one agv_sim on the bus (with a fresh storage
    file): PASS/FAIL per check, the firmware's stderr when one failed, the
    summary line '<suite>: N passed, M failed'; exit status 1 on a failure.
    `before(h)` runs first (a wait for the node, say)."""
    passed = failed = 0
    with tempfile.TemporaryDirectory() as tmp:
        fw = Firmware(args.sim, args.channel, os.path.join(tmp, "nv.bin"))
        h = Host(args.dbc, args.channel)
        fw.start()
        try:
            if before is not None:
                before(h)
            for fn in checks:
                t0 = time.monotonic()
                try:
                    run_check(h, fw, fn)
                    passed += 1
                    print("PASS %s (%.1f s)" % (fn.__name__, time.monotonic() - t0), flush=True)
                except AssertionError as e:
                    failed += 1
                    print("FAIL %s: %s" % (fn.__name__, e), flush=True)
        finally:
            h.close()
            log = fw.stop()
            if failed:
                print("agv_sim stderr:\n" + log[-4000:])
    print("%s: %d passed, %d failed" % (suite, passed, failed))
    return 1 if failed else 0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sim", default="build/host/agv_sim")
    ap.add_argument("--dbc", default="docs/agv_can.dbc")
    ap.add_argument("--channel", default="vcan0")
    args = ap.parse_args()
    return run_suite("vcan firmware", CHECKS, args)


if __name__ == "__main__":
    sys.exit(main())
