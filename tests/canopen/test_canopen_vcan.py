#!/usr/bin/python3
"""The firmware's CANopen interface over a real SocketCAN bus.

agv_sim (the unchanged firmware application on the simulated board) runs in
real time on vcan0. This test is a CANopen master written here from CiA 301
and CiA 402 (no CANopen library, nothing shared with the firmware's C): NMT,
SYNC, heartbeat producer, SDO client (expedited and segmented), PDOs. It
boots the bus, reads the identity and every object of the EDS files, walks
the drives through the CiA 402 state machine, runs profile velocity by SDO
and by PDOs on SYNC and checks the wheel speeds against the plant's truth
(agv_sim --log), remaps a PDO, triggers every fault path, stores and
restores parameters across a restart (agv_sim --nv), and sends malformed
frames.

Run inside sim_host/vcan/with-vcan with Debian's /usr/bin/python3. The last
line is 'N passed, M failed'.
"""
import argparse
import bisect
import csv
import os
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time

import can

# The process wrapper only (start, stop, its stderr); the master below is this file's own.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "vcan"))
from test_firmware_vcan import Firmware  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
BASE = 0x20                    # canopen_node_id
VEHICLE = BASE
DRIVE = [None] + [BASE + w for w in range(1, 5)]  # DRIVE[1..4]
MASTER = 0x01                  # this master's node-id (its heartbeat: 0x701)
R, A_HALF, B_HALF = 0.0762, 0.30, 0.25
A_ROWS = [(1, 1, -(A_HALF + B_HALF)), (1, -1, -(A_HALF + B_HALF)),
          (-1, -1, -(A_HALF + B_HALF)), (-1, 1, -(A_HALF + B_HALF))]  # paper Eq 1

# CiA 402 statusword (mask, value) by state
STATES = {"not ready": (0x4F, 0x00), "switch on disabled": (0x4F, 0x40),
          "ready to switch on": (0x6F, 0x21), "switched on": (0x6F, 0x23),
          "operation enabled": (0x6F, 0x27), "quick stop active": (0x6F, 0x07),
          "fault reaction active": (0x4F, 0x0F), "fault": (0x4F, 0x08)}
TYPE_BYTES = {0x0001: 1, 0x0002: 1, 0x0003: 2, 0x0004: 4, 0x0005: 1, 0x0006: 2, 0x0007: 4}


def state_of(sw):
    for name, (mask, value) in STATES.items():
        if sw & mask == value:
            return name
    return "?"


def wheel_speeds(vx, vy, wz):
    return [(a * vx + b * vy + c * wz) / R for a, b, c in A_ROWS]


class SdoAbort(Exception):
    def __init__(self, code):
        super().__init__("SDO abort 0x%08X" % code)
        self.code = code


class Master:
    """A CANopen master on the bus."""

    def __init__(self, channel):
        # Only the five nodes' frames (their node-id in the low seven bits:
        # EMCY, TPDOs, SDO answers, heartbeats) reach this socket: protocol
        # v1's ~900 telemetry frames/s would cost a system call each, and
        # inside User-Mode Linux this process shares one CPU with agv_sim.
        self.bus = can.Bus(interface="socketcan", channel=channel,
                           can_filters=[{"can_id": BASE + k, "can_mask": 0x7F} for k in range(5)])
        try:
            self.bus.socket.setsockopt(socket.SOL_SOCKET, getattr(socket, "SO_RCVBUFFORCE", 33), 8 << 20)
        except OSError:
            self.bus.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
        self.log = {}                  # id -> [(kernel receive time, bytes)], in order
        self.lock = threading.Lock()
        self.running = True
        self.hb_period = None
        self.rx = threading.Thread(target=self._rx, daemon=True)
        self.rx.start()
        self.hb = threading.Thread(target=self._heartbeat, daemon=True)
        self.hb.start()

    def _rx(self):
        while self.running:
            msg = self.bus.recv(0.1)
            if msg is None or msg.is_extended_id or msg.is_error_frame:
                continue
            # Protocol v1 telemetry (low 7 bits 0x70..0x7F) is not ours: not kept.
            if msg.arbitration_id & 0x70 == 0x70:
                continue
            # The kernel's receive time: a frame that came before a request
            # is never taken for its answer, however late this thread sees it.
            with self.lock:
                self.log.setdefault(msg.arbitration_id, []).append((msg.timestamp, bytes(msg.data)))

    def _heartbeat(self):
        while self.running:
            period = self.hb_period
            if period:
                self.send(0x700 + MASTER, [0x05])
                time.sleep(period)
            else:
                time.sleep(0.01)

    def close(self):
        self.running = False
        self.rx.join()
        self.hb.join()
        self.bus.shutdown()

    def send(self, cob_id, data):
        self.bus.send(can.Message(arbitration_id=cob_id, data=bytes(data), is_extended_id=False))

    def frames(self, cob_id=None, since=0.0):
        """(time, id, data) of the frames received since `since`. Only the
        tail is copied under the lock, so the receive thread never waits."""
        ids = [cob_id] if cob_id is not None else None
        out = []
        with self.lock:
            for i in ids if ids is not None else list(self.log):
                entries = self.log.get(i, [])
                k = bisect.bisect_left(entries, (since, b""))
                out.extend((t, i, d) for t, d in entries[k:])
        return sorted(out) if ids is None else out

    def clear(self):
        with self.lock:
            self.log = {}

    def wait(self, predicate, timeout, what):
        end = time.time() + timeout
        while True:
            late = time.time() >= end  # looked at once more after the deadline:
            r = predicate()            # this process may have been descheduled
            if r:
                return r
            if late:
                raise AssertionError("timed out after %.1f s waiting for %s" % (timeout, what))
            time.sleep(0.005)

    def wait_frame(self, cob_id, since, timeout=1.0, what=None):
        return self.wait(lambda: self.frames(cob_id, since), timeout,
                         what or "a frame 0x%03X" % cob_id)[0]

    # ---- NMT, SYNC ----------------------------------------------------------
    def nmt(self, cs, node=0):
        self.send(0x000, [cs, node])
        time.sleep(0.02)

    def sync(self):
        self.send(0x080, [])

    # ---- SDO client ---------------------------------------------------------
    def sdo(self, node, req, timeout=1.0):
        initiate = req[0] >> 5 in (1, 2)
        def answer():
            for _, _, d in self.frames(0x580 + node, t0):
                # an initiate is answered for its own index and sub-index
                if not initiate or d[0] == 0x80 or d[1:4] == bytes(req[1:4]):
                    return d
            return None
        first = time.time()
        t0 = time.time()
        for attempt in range(5):
            # A request is idempotent: the answer to any attempt will do.
            self.send(0x600 + node, req)
            try:
                return self.wait(answer, timeout, "SDO answer of 0x%02X" % node)
            except AssertionError:
                if attempt == 4:
                    seen = ["%.3f %03X %s" % (t - first, i, d.hex()) for t, i, d in
                            self.frames(since=first - 0.5) if i in (0x600 + node, 0x580 + node)]
                    raise AssertionError("no SDO answer of 0x%02X to %s; frames: %s"
                                         % (node, bytes(req).hex(), seen))
        raise AssertionError("unreachable")

    def upload(self, node, index, sub):
        r = self.sdo(node, [0x40, index & 0xFF, index >> 8, sub, 0, 0, 0, 0])
        if r[0] == 0x80:
            raise SdoAbort(struct.unpack_from("<I", r, 4)[0])
        assert r[1] | r[2] << 8 == index and r[3] == sub, r.hex()
        if r[0] & 0x02:  # expedited
            n = 4 - ((r[0] >> 2) & 3) if r[0] & 1 else 4
            return r[4:4 + n]
        size = struct.unpack_from("<I", r, 4)[0]
        out = b""
        toggle = 0
        while True:
            s = self.sdo(node, [0x60 | toggle << 4, 0, 0, 0, 0, 0, 0, 0])
            if s[0] == 0x80:
                raise SdoAbort(struct.unpack_from("<I", s, 4)[0])
            assert (s[0] >> 5) == 0 and (s[0] >> 4) & 1 == toggle, s.hex()
            out += s[1:8 - ((s[0] >> 1) & 7)]
            if s[0] & 1:
                break
            toggle ^= 1
        assert len(out) == size, (out, size)
        return out

    def read(self, node, index, sub=0, signed=False):
        raw = self.upload(node, index, sub)
        return int.from_bytes(raw, "little", signed=signed)

    def download(self, node, index, sub, value, size):
        cmd = {1: 0x2F, 2: 0x2B, 4: 0x23}[size]
        data = (value & ((1 << (8 * size)) - 1)).to_bytes(size, "little") + bytes(4 - size)
        r = self.sdo(node, [cmd, index & 0xFF, index >> 8, sub] + list(data))
        if r[0] == 0x80:
            raise SdoAbort(struct.unpack_from("<I", r, 4)[0])
        assert r[0] == 0x60 and r[1] | r[2] << 8 == index and r[3] == sub, r.hex()

    def write(self, node, index, sub, value, size):
        self.download(node, index, sub, value, size)

    def abort_of(self, fn, *args):
        try:
            fn(*args)
        except SdoAbort as e:
            return e.code
        raise AssertionError("no abort for %s%r" % (fn.__name__, args))

    # ---- CiA 402 ------------------------------------------------------------
    def statusword(self, wheel):
        return self.read(DRIVE[wheel], 0x6041)

    def state(self, wheel):
        return state_of(self.statusword(wheel))

    def controlword(self, wheel, cw):
        self.write(DRIVE[wheel], 0x6040, 0, cw, 2)

    def enable(self, wheel):
        for cw in (0x0006, 0x0007, 0x000F):
            self.controlword(wheel, cw)
        assert self.state(wheel) == "operation enabled", self.state(wheel)

    def rpdo1(self, wheel, cw, target):
        self.send(0x200 + DRIVE[wheel], struct.pack("<Hi", cw, target))

    def cycle(self, cw, targets, period=0.01):
        """One SYNC period of a cyclic master: four RPDOs, then SYNC."""
        for w in range(1, 5):
            self.rpdo1(w, cw, targets[w - 1])
        self.sync()
        time.sleep(period)

    def stream(self, cw, targets, seconds, period=0.01):
        end = time.time() + seconds
        n = 0
        while time.time() < end:
            self.cycle(cw, targets, period)
            n += 1
        return n


def restart(m, fw, *args):
    """Restarts agv_sim; returns once all five boot-ups of the new process came."""
    fw.stop()
    time.sleep(0.2)
    t0 = time.time()
    fw.start(*args)
    for k in range(5):
        f = m.wait_frame(0x700 + BASE + k, t0, 5.0, "boot-up of 0x%02X" % (BASE + k))
        assert f[2] == b"\x00", f
    time.sleep(0.05)
    return t0


def eds_objects(path):
    """(index, sub) -> (DataType, AccessType, DefaultValue) from an EDS file."""
    sections, cur = {}, None
    for line in open(path, encoding="ascii"):
        line = line.strip()
        if line.startswith("["):
            cur = sections.setdefault(line[1:-1], {})
        elif "=" in line and cur is not None:
            k, v = line.split("=", 1)
            cur[k] = v
    out = {}
    for name, sec in sections.items():
        if "DataType" not in sec:
            continue
        if "sub" in name:
            index, sub = int(name[:4], 16), int(name[7:], 16)
        else:
            index, sub = int(name, 16), 0
        out[(index, sub)] = (int(sec["DataType"], 16), sec["AccessType"], sec["DefaultValue"])
    return out


def eds_default(text):
    if text.startswith("$NODEID+"):
        return None  # node-specific: checked elsewhere
    return int(text, 0)


def v1_set(ctx, name, value):
    r = subprocess.run([ctx["agvctl"], "set", name, value, "--timeout", "1000"],
                       capture_output=True, text=True)
    assert r.returncode == 0, (r.stdout, r.stderr)


def load_tolerant(ctx):
    """The streaming checks below run on a shared machine, where this
    process may be descheduled for longer than the default command timeout
    (100 ms, which the unit tests check exactly): 500 ms."""
    v1_set(ctx, "cmd_timeout_ms", "500")


CHECKS = []


def check(fn):
    CHECKS.append(fn)
    return fn


@check
def boot_up_and_nmt(m, fw, ctx):
    t0 = restart(m, fw)
    for k in range(5):
        assert len(m.frames(0x700 + BASE + k, t0)) == 1  # exactly one boot-up each
    # Pre-operational: heartbeat state 0x7F once 0x1017 asks for it.
    m.write(DRIVE[1], 0x1017, 0, 50, 2)
    t = time.time()
    f = m.wait_frame(0x700 + DRIVE[1], t, 3.0)
    assert f[2] == b"\x7f", f
    m.nmt(0x01, DRIVE[1])                # start
    t = time.time()
    m.wait(lambda: any(d == b"\x05" for _, _, d in m.frames(0x700 + DRIVE[1], t)), 3.0, "operational")
    m.nmt(0x02, DRIVE[1])                # stop
    t = time.time()
    m.wait(lambda: any(d == b"\x04" for _, _, d in m.frames(0x700 + DRIVE[1], t)), 3.0, "stopped")
    t = time.time()
    m.send(0x600 + DRIVE[1], [0x40, 0x00, 0x10, 0, 0, 0, 0, 0])
    time.sleep(0.2)
    assert not m.frames(0x580 + DRIVE[1], t), "SDO answered in stopped"
    m.nmt(0x80, DRIVE[1])                # pre-operational
    t = time.time()
    m.wait(lambda: any(d == b"\x7f" for _, _, d in m.frames(0x700 + DRIVE[1], t)), 3.0, "pre-op")
    assert m.read(DRIVE[1], 0x1000) == 0x00000192
    # Reset communication: a new boot-up, the communication objects back.
    t = time.time()
    m.nmt(0x82, DRIVE[1])
    f = m.wait_frame(0x700 + DRIVE[1], t, 3.0)
    assert f[2] == b"\x00", f
    assert m.read(DRIVE[1], 0x1017) == 1000


@check
def identity(m, fw, ctx):
    assert m.read(VEHICLE, 0x1000) == 0
    for w in range(1, 5):
        assert m.read(DRIVE[w], 0x1000) == 0x192          # CiA 402
        assert m.read(DRIVE[w], 0x1018, 2) == 0x402
        assert m.read(DRIVE[w], 0x1014) == 0x80 + DRIVE[w]
    assert m.read(VEHICLE, 0x1018, 0) == 4
    assert m.read(VEHICLE, 0x1018, 2) == 0x301
    assert m.upload(VEHICLE, 0x1008, 0) == b"MHeLFAGV vehicle"    # segmented
    assert m.upload(DRIVE[3], 0x1008, 0) == b"MHeLFAGV wheel drive"
    assert len(m.upload(DRIVE[3], 0x1009, 0)) > 4


@check
def every_eds_object_answers(m, fw, ctx):
    """The EDS against the running firmware: every readable object uploads
    with its data type's size, every const one with its default."""
    n = 0
    for node, eds in ((VEHICLE, "vehicle.eds"), (DRIVE[2], "drive.eds")):
        for (index, sub), (dtype, access, default) in sorted(eds_objects(os.path.join(ctx["eds_dir"], eds)).items()):
            if access == "wo":
                continue
            raw = m.upload(node, index, sub)
            n += 1
            if dtype == 0x0009:
                assert raw.decode() == default, (hex(index), raw, default)
                continue
            assert len(raw) == TYPE_BYTES[dtype], (hex(index), sub, raw)
            if access == "const" and eds_default(default) is not None:
                assert int.from_bytes(raw, "little") == eds_default(default), (hex(index), sub)
        # An object of the other kind does not exist here.
        assert m.abort_of(m.upload, node, 0x6041 if node == VEHICLE else 0x2000, 0 if node == VEHICLE else 1) == 0x06020000
    print("     %d objects uploaded" % n)


@check
def state_machine_walk(m, fw, ctx):
    assert m.state(1) == "switch on disabled"
    for cw, want in ((0x0006, "ready to switch on"), (0x0007, "switched on"),
                     (0x000F, "operation enabled"), (0x0007, "switched on"),
                     (0x0006, "ready to switch on"), (0x0000, "switch on disabled")):
        m.controlword(1, cw)
        assert m.state(1) == want, (hex(cw), m.state(1), want)
    sw = m.statusword(1)
    assert sw & 0x0200, "remote"
    # Three drives enabled do not power the base; the fourth does.
    for w in (1, 2, 3):
        m.enable(w)
    assert m.read(VEHICLE, 0x2005, 1) == 1           # v1 state IDLE
    assert m.statusword(1) & 0x0800                  # internal limit: not moving the base
    m.enable(4)
    m.wait(lambda: m.read(VEHICLE, 0x2005, 1) == 2, 3.0, "the node ENABLED")
    assert m.read(VEHICLE, 0x2005, 5) == 2           # owner: drives
    m.controlword(1, 0x0000)
    m.wait(lambda: m.read(VEHICLE, 0x2005, 1) == 1, 3.0, "the node IDLE again")
    for w in (2, 3, 4):
        m.controlword(w, 0x0000)


@check
def profile_velocity_by_sdo(m, fw, ctx):
    """An SDO-only master must refresh every target within the command
    timeout; on a loaded machine four round trips may take longer than
    the default 100 ms, so this master raises it (protocol v1 parameter)."""
    v1_set(ctx, "cmd_timeout_ms", "1000")
    for w in range(1, 5):
        m.enable(w)
    targets = [round(x * 1000) for x in wheel_speeds(0.2, 0.0, 0.0)]
    start = time.time()
    seen = [None] * 4
    ok = lambda w: seen[w] is not None and abs(seen[w] - targets[w]) < 0.02 * abs(targets[w]) + 50
    while time.time() < start + 8.0:               # refreshed within the command timeout
        for w in range(1, 5):
            m.write(DRIVE[w], 0x60FF, 0, targets[w - 1], 4)
        if time.time() > start + 1.0:              # after the ramp: the wheels' speeds
            for w in range(1, 5):
                seen[w - 1] = m.read(DRIVE[w], 0x606C, signed=True)
            if all(ok(w) for w in range(4)):
                break
        time.sleep(0.02)
    assert all(ok(w) for w in range(4)), (seen, targets)
    for w in range(1, 5):
        assert state_of(m.statusword(w)) == "operation enabled"
    for w in range(1, 5):
        m.controlword(w, 0x0000)
    v1_set(ctx, "cmd_timeout_ms", "100")


@check
def profile_velocity_by_pdo_on_sync_against_the_truth(m, fw, ctx):
    log = os.path.join(ctx["tmp"], "pdo.csv")
    restart(m, fw, "--log", log)
    load_tolerant(ctx)
    m.nmt(0x01)
    zero = [0, 0, 0, 0]
    for cw in (0x0006, 0x0007, 0x000F):
        m.stream(cw, zero, 0.05)
    for w in range(1, 5):
        assert m.state(w) == "operation enabled"
    targets = [round(x * 1000) for x in wheel_speeds(0.3, 0.1, 0.2)]
    t0 = time.time()
    syncs = m.stream(0x000F, targets, 3.0)
    # Each SYNC made every drive send TPDO1 (statusword, velocity actual);
    # SYNCs that reach a late tick together are answered once.
    counts = [len(m.frames(0x180 + DRIVE[w], t0)) for w in range(1, 5)]
    assert max(counts) - min(counts) <= 2 and min(counts) >= 0.5 * syncs, (counts, syncs)
    for w in range(1, 5):
        _, _, d = m.frames(0x180 + DRIVE[w], t0)[-1]
        sw, v = struct.unpack("<Hi", d)
        assert state_of(sw) == "operation enabled", hex(sw)
        assert abs(v - targets[w - 1]) < 0.02 * abs(targets[w - 1]) + 50, (w, v, targets)
    m.stream(0x000F, targets, 0.3)
    fw.stop()                                         # flushes the log
    rows = list(csv.DictReader(open(log)))
    last = [r for r in rows if float(r["t"]) > float(rows[-1]["t"]) - 0.8][:-20]
    assert len(last) > 20, len(rows)
    for w in range(1, 5):
        truth = sum(float(r["w_true%d" % w]) for r in last) / len(last)
        want = targets[w - 1] / 1000.0
        assert abs(truth - want) < 0.02 * abs(want) + 0.05, (w, truth, want)
    print("     plant truth within 2 %% + 0.05 rad/s of %s mrad/s on all four wheels" % targets)
    restart(m, fw)
    load_tolerant(ctx)


@check
def remap_tpdo2(m, fw, ctx):
    d = DRIVE[1]
    m.write(d, 0x1801, 1, 0x80000280 + d, 4)         # invalid while remapping
    m.write(d, 0x1A01, 0, 0, 1)
    assert m.abort_of(m.write, d, 0x1A01, 1, 0x10000020, 4) == 0x06040041   # not mappable
    assert m.abort_of(m.write, d, 0x1A01, 1, 0x2FFF0010, 4) == 0x06020000   # no object
    m.write(d, 0x1A01, 1, 0x60410010, 4)             # statusword
    m.write(d, 0x1A01, 2, 0x60610008, 4)             # mode display
    m.write(d, 0x1A01, 0, 2, 1)
    m.write(d, 0x1801, 2, 1, 1)                      # every SYNC
    m.write(d, 0x1801, 1, 0x00000280 + d, 4)
    assert m.abort_of(m.write, d, 0x1A01, 0, 0, 1) == 0x06090030           # valid: locked
    m.nmt(0x01, d)
    t = time.time()
    m.sync()
    f = m.wait_frame(0x280 + d, t, 3.0)
    assert len(f[2]) == 3 and f[2][2] == 3, f
    m.nmt(0x80, d)
    m.write(d, 0x1801, 1, 0x80000280 + d, 4)


@check
def malformed_frames_are_rejected(m, fw, ctx):
    d = DRIVE[2]
    assert m.abort_of(m.write, d, 0x1000, 0, 1, 4) == 0x06010002          # read only
    assert m.abort_of(m.write, d, 0x1017, 0, 1, 4) == 0x06070012          # too long
    assert m.abort_of(m.write, d, 0x1017, 0, 1, 1) == 0x06070013          # too short
    assert m.abort_of(m.write, d, 0x6007, 0, 9, 2) == 0x06090031          # too high
    assert m.abort_of(m.write, d, 0x6060, 0, 1, 1) == 0x06090030          # unsupported mode
    assert m.abort_of(m.upload, d, 0x1018, 9) == 0x06090011               # no sub-index
    r = m.sdo(d, [0xC0, 0x17, 0x10, 0, 0, 0, 0, 0])                      # block upload
    assert r[0] == 0x80 and struct.unpack_from("<I", r, 4)[0] == 0x05040001, r.hex()
    t = time.time()
    m.send(0x600 + d, [0x2B, 0x17, 0x10, 0x00, 0x05])                     # 5 bytes
    f = m.wait_frame(0x580 + d, t, 3.0)
    assert f[2][0] == 0x80 and struct.unpack_from("<I", f[2], 4)[0] == 0x05040001
    assert m.read(d, 0x1017) == 1000, "a malformed write was applied"
    # PDO of the wrong length: EMCY 0x8210, never applied.
    m.nmt(0x01, d)
    t = time.time()
    m.send(0x200 + d, [0x06, 0x00, 0x10, 0x27, 0x00])                     # 5 of 6 bytes
    m.sync()
    f = m.wait_frame(0x80 + d, t, 3.0, "EMCY 0x8210")
    assert f[2][0] | f[2][1] << 8 == 0x8210, f
    assert m.read(d, 0x60FF, signed=True) == 0 and m.read(d, 0x6040) == 0
    t = time.time()
    m.send(0x080, [1, 2, 3])                                              # SYNC of 3 bytes
    f = m.wait_frame(0x80 + d, t, 3.0, "EMCY 0x8240")
    assert any(fr[2][0] | fr[2][1] << 8 == 0x8240 for fr in m.frames(0x80 + d, t))
    m.send(0x200 + d, [0x00, 0x00, 0, 0, 0, 0])                           # good again
    m.sync()
    m.nmt(0x80, d)


def enable_all_by_pdo(m):
    zero = [0, 0, 0, 0]
    m.nmt(0x01)
    for cw in (0x0080, 0x0000, 0x0006, 0x0007, 0x000F):
        m.stream(cw, zero, 0.05)
    for w in range(1, 5):
        assert m.state(w) == "operation enabled", (w, m.state(w))


@check
def quick_stop(m, fw, ctx):
    enable_all_by_pdo(m)
    targets = [round(x * 1000) for x in wheel_speeds(0.3, 0.0, 0.0)]
    m.stream(0x000F, targets, 1.0)
    assert abs(m.read(DRIVE[1], 0x606C, signed=True) - targets[0]) < 0.05 * abs(targets[0]) + 50
    cw = [0x000F, 0x000B, 0x000F, 0x000F]                 # W2: quick stop
    t_stop = time.time()
    end = t_stop + 0.6
    while time.time() < end:
        for w in range(1, 5):
            m.rpdo1(w, cw[w - 1], targets[w - 1])
        m.sync()
        time.sleep(0.01)
    assert m.state(2) == "switch on disabled"             # option code 2: ramp, then disabled
    assert abs(m.read(DRIVE[1], 0x606C, signed=True)) < 60, "the base did not stop"
    assert m.read(VEHICLE, 0x2005, 1) == 1                # the node gave the base up
    # The ramp took time: the first TPDOs after the stop still moved.
    moving = [struct.unpack("<Hi", d)[1] for t, _, d in m.frames(0x180 + DRIVE[1], t_stop)
              if t < t_stop + 0.05]
    assert moving and max(abs(v) for v in moving) > 0.3 * abs(targets[0]), moving
    m.nmt(0x80)


def fault_reset(m, wheel):
    m.controlword(wheel, 0x0000)
    m.controlword(wheel, 0x0080)
    assert m.state(wheel) == "switch on disabled", m.state(wheel)


@check
def rpdo_deadline(m, fw, ctx):
    for w in range(1, 5):
        m.write(DRIVE[w], 0x1400, 5, 300, 2)             # RPDO1 deadline 300 ms
    enable_all_by_pdo(m)
    targets = [round(x * 1000) for x in wheel_speeds(0.2, 0.0, 0.0)]
    m.stream(0x000F, targets, 0.8)
    t = time.time()
    end = t + 0.8
    while time.time() < end:                         # SYNC goes on, W3's RPDO stops
        for w in (1, 2, 4):
            m.rpdo1(w, 0x000F, targets[w - 1])
        m.sync()
        time.sleep(0.01)
    f = m.wait_frame(0x80 + DRIVE[3], t, 3.0, "EMCY 0x8250")
    assert f[2][0] | f[2][1] << 8 == 0x8250 and f[2][2] & 0x10, f.hex() if hasattr(f, "hex") else f
    assert m.state(3) == "fault"
    assert m.read(DRIVE[3], 0x603F) == 0x8250
    assert abs(m.read(DRIVE[1], 0x606C, signed=True)) < 60
    m.nmt(0x80)
    for w in range(1, 5):
        m.write(DRIVE[w], 0x1400, 5, 0, 2)
    fault_reset(m, 3)
    for w in (1, 2, 4):
        m.controlword(w, 0x0000)


@check
def heartbeat_loss(m, fw, ctx):
    for w in range(1, 5):
        m.write(DRIVE[w], 0x1016, 1, MASTER << 16 | 300, 4)
    m.hb_period = 0.05
    time.sleep(0.2)
    enable_all_by_pdo(m)
    targets = [round(x * 1000) for x in wheel_speeds(0.0, 0.2, 0.0)]
    m.stream(0x000F, targets, 0.8)
    t = time.time()
    m.hb_period = None                                    # the master's heartbeat stops
    m.stream(0x000F, targets, 0.8)                        # its PDOs go on
    f = m.wait_frame(0x80 + DRIVE[1], t, 3.0, "EMCY 0x8130")
    assert f[2][0] | f[2][1] << 8 == 0x8130, f
    for w in range(1, 5):
        assert m.state(w) == "fault", (w, m.state(w))
        assert m.read(DRIVE[w], 0x603F) == 0x8130
    assert abs(m.read(DRIVE[2], 0x606C, signed=True)) < 60
    assert m.read(DRIVE[1], 0x1001) & 0x11 == 0x11       # generic + communication
    m.hb_period = 0.05
    time.sleep(0.2)
    for w in range(1, 5):
        fault_reset(m, w)
        m.write(DRIVE[w], 0x1016, 1, 0, 4)
    m.hb_period = None


@check
def device_fault_and_fault_reset(m, fw, ctx):
    t = time.time()
    rc = subprocess.run([ctx["agvctl"], "estop"], capture_output=True, text=True).returncode
    assert rc == 0
    f = m.wait_frame(0x80 + DRIVE[4], t, 3.0, "EMCY of the e-stop")
    assert f[2][0] | f[2][1] << 8 == 0xFF01, f
    f = m.wait_frame(0x80 + VEHICLE, t, 3.0, "the vehicle node's EMCY")
    assert f[2][0] | f[2][1] << 8 == 0xFF01, f
    for w in range(1, 5):
        assert m.state(w) == "fault"
    assert m.read(VEHICLE, 0x2005, 2) & 1                 # ESTOP_CMD
    t = time.time()
    fault_reset(m, 1)                                     # clears the node's latch
    assert m.read(VEHICLE, 0x2005, 1) == 1                # IDLE
    assert m.state(2) == "fault"                          # each drive resets on its own
    for w in (2, 3, 4):
        fault_reset(m, w)
    f = m.wait_frame(0x80 + VEHICLE, t, 3.0, "EMCY error reset")
    assert any(fr[2][:3] == b"\x00\x00\x00" for fr in m.frames(0x80 + VEHICLE, t))


def v1_mode(m, ctx, verb, state, label):
    """agvctl VERB from a new process until 0x2005 sub1 reads state. Its
    alive counter restarts, which the node accepts only after a silence of
    the command timeout since the last command (agvctl.h): hence the pause
    before each try."""
    for attempt in range(3):
        time.sleep(0.6)
        rc = subprocess.run([ctx["agvctl"], verb], capture_output=True, text=True).returncode
        assert rc == 0
        try:
            m.wait(lambda: m.read(VEHICLE, 0x2005, 1) == state, 1.0, label)
            return
        except AssertionError:
            if attempt == 2:
                raise


@check
def protocol_v1_and_canopen_arbitration(m, fw, ctx):
    v1_mode(m, ctx, "enable", 2, "v1 ENABLED")
    assert m.read(VEHICLE, 0x2005, 5) == 1                # owner: protocol v1
    for cw in (0x0006, 0x0007, 0x000F):
        m.controlword(1, cw)
    sw = m.statusword(1)
    assert state_of(sw) == "switched on" and sw & 0x0080, hex(sw)   # refused, warning
    assert m.abort_of(m.write, VEHICLE, 0x1010, 1, 0x65766173, 4) == 0x08000022
    v1_mode(m, ctx, "disable", 1, "IDLE")
    m.controlword(1, 0x0000)


@check
def store_and_restore_across_restart(m, fw, ctx):
    m.write(DRIVE[2], 0x1017, 0, 250, 2)
    m.write(DRIVE[2], 0x6083, 0, 5000, 4)
    m.write(VEHICLE, 0x1801, 1, 0x80000280 + VEHICLE, 4)   # TPDO2 of the vehicle off
    m.write(VEHICLE, 0x1010, 1, 0x65766173, 4)            # "save"
    restart(m, fw)
    assert m.read(DRIVE[2], 0x1017) == 250
    assert m.read(DRIVE[2], 0x6083) == 5000
    assert m.read(VEHICLE, 0x1801, 1) == 0xC0000280 + VEHICLE
    assert m.read(DRIVE[3], 0x1017) == 1000
    # Reset node brings the stored values back, not the defaults.
    m.write(DRIVE[2], 0x1017, 0, 100, 2)
    t = time.time()
    m.nmt(0x81, DRIVE[2])
    m.wait_frame(0x700 + DRIVE[2], t, 3.0, "boot-up")
    assert m.read(DRIVE[2], 0x1017) == 250
    m.write(VEHICLE, 0x1011, 1, 0x64616F6C, 4)            # "load": defaults after a reset
    assert m.read(DRIVE[2], 0x1017) == 250                # not before
    restart(m, fw)
    assert m.read(DRIVE[2], 0x1017) == 1000
    assert m.read(DRIVE[2], 0x6083) == 0
    assert m.read(VEHICLE, 0x1801, 1) == 0x40000280 + VEHICLE


@check
def agvctl_sdo(m, fw, ctx):
    run = lambda *a: subprocess.run([ctx["agvctl"], "sdo"] + list(a), capture_output=True, text=True)
    r = run("read", "0x21", "0x1000", "0")
    assert r.returncode == 0 and "0x1000.00 = 0x00000192" in r.stdout, (r.stdout, r.stderr)
    r = run("read", "0x20", "0x1008", "0")
    assert r.returncode == 0 and '"MHeLFAGV vehicle"' in r.stdout, r.stdout
    r = run("write", "0x22", "0x1017", "0", "300")
    assert r.returncode == 0, r.stderr
    assert m.read(DRIVE[2], 0x1017) == 300
    r = run("write", "0x22", "0x1000", "0", "1")
    assert r.returncode == 1 and "0x06010002" in r.stderr, (r.returncode, r.stderr)


def drive_only(args):
    """docs/canopen.md, bus load: both protocols at their defaults, the
    four wheels driven by PDOs on a 100 Hz SYNC."""
    with tempfile.TemporaryDirectory() as tmp:
        fw = Firmware(args.sim, args.channel, os.path.join(tmp, "nv.bin"))
        m = Master(args.channel)
        try:
            restart(m, fw)
            m.hb_period = 0.1
            enable_all_by_pdo(m)
            targets = [round(x * 1000) for x in wheel_speeds(0.3, 0.1, 0.2)]
            n = m.stream(0x000F, targets, args.drive)
            print("drive: %d SYNC cycles in %.1f s" % (n, args.drive))
        finally:
            m.hb_period = None
            m.close()
            print(fw.stop()[-300:])
    return 0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sim", default="build/host/agv_sim")
    ap.add_argument("--agvctl", default="build/host/agvctl")
    ap.add_argument("--eds-dir", default="docs/canopen")
    ap.add_argument("--channel", default="vcan0")
    ap.add_argument("--only", default=None, help="comma-separated checks (and the first)")
    ap.add_argument("--drive", type=float, default=None, metavar="S",
                    help="no checks: a cyclic master for S seconds (SYNC and four RPDOs every "
                         "10 ms, heartbeat 100 ms), the workload of the bus-load figure")
    args = ap.parse_args()
    if args.drive is not None:
        return drive_only(args)
    passed = failed = 0
    with tempfile.TemporaryDirectory() as tmp:
        fw = Firmware(args.sim, args.channel, os.path.join(tmp, "nv.bin"))
        m = Master(args.channel)
        ctx = {"tmp": tmp, "agvctl": args.agvctl, "eds_dir": args.eds_dir}
        try:
            for fn in CHECKS:
                if args.only and fn.__name__ not in args.only.split(",") and fn is not CHECKS[0]:
                    continue
                t0 = time.time()
                try:
                    if fw.proc is None:
                        restart(m, fw)
                    fn(m, fw, ctx)
                    passed += 1
                    print("PASS %s (%.1f s)" % (fn.__name__, time.time() - t0), flush=True)
                except (AssertionError, SdoAbort) as e:
                    failed += 1
                    print("FAIL %s: %s" % (fn.__name__, e), flush=True)
                    m.hb_period = None
                    print(fw.stop()[-2000:])
        finally:
            m.close()
            fw.stop()
    print("canopen vcan: %d passed, %d failed" % (passed, failed))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
