#!/usr/bin/env python3
"""Writes the seed corpora of the fuzz harnesses (tests/fuzz/corpus/NAME/).

The seeds are small scripts that take each harness to the places a random
start reaches slowly: for fuzz_node an enabled base with command streams of
both kinds, timeouts, re-enables, parameter writes at range edges, long
silences, clock offsets near both wraps, 10 ms ticks; for the others valid
specs and frames. The byte layout of a fuzz_node script is the one
tests/fuzz/fuzz_node.c reads (setup() and run_script()).

Usage: tests/fuzz/make_seeds.py   (rewrites the seed directories)
"""
import os
import re
import struct

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))


def param_index():
    rows = re.findall(r"X\((0x[0-9A-Fa-f]{4}), (\w+),", open(
        os.path.join(ROOT, "include/agv/params.h")).read())
    return {name: i for i, (_, name) in enumerate(rows)}


PIDX = param_index()


class Node:
    """A fuzz_node script."""

    def __init__(self, preset=0, period_idx=0, offset_mode=0, fine=0, node=1, from_storage=True,
                 latches=False, e2e_off=False):
        flags = (preset & 1) | (2 if from_storage else 0) | ((offset_mode & 3) << 4)
        flags |= 0x40 if latches else 0
        flags |= 0x80 if e2e_off else 0
        self.b = bytearray([flags, period_idx]) + struct.pack("<H", fine) + bytes([node])

    def tick(self, n=1):
        while n > 0:
            k = min(n, 256)
            self.b += bytes([2, k - 1]) if k > 1 else bytes([0])
            n -= k
        return self

    def mode(self, m, policy=0, corrupt=0):
        self.b += bytes([3 + 20 * m, policy, corrupt])
        return self

    def enable(self):
        self.b += bytes([19])
        return self

    def twist(self, vx, vy=0, wz=0, world=False, policy=0, corrupt=0):
        self.b += bytes([144 if world else 4]) + struct.pack("<hhh", vx, vy, wz)
        self.b += bytes([policy, corrupt])
        return self

    def wheels(self, w, policy=0, corrupt=0):
        self.b += bytes([6]) + struct.pack("<4H", *[x & 0x1FFF for x in w])
        self.b += bytes([policy, corrupt])
        return self

    def write(self, name, sel, extra=b""):
        """A PARAM_REQ write; sel picks the value (fuzz_node.c pick_value)."""
        self.b += bytes([7, 1, PIDX[name], sel]) + extra + bytes([0])
        return self

    def write_int(self, name, v):
        return self.write(name, 13, struct.pack("<H", v))

    def op(self, op, name=None):
        self.b += bytes([7, op, PIDX[name or "wheel_radius_m"], 0])
        return self

    def stream(self, kind, payload, every, count4):
        k = (kind & 3) | (((every - 1) % 50) << 2)
        self.b += bytes([17, k]) + payload + bytes([count4])
        return self

    def stream_wheels(self, w, every=20, count4=100):
        return self.stream(1, struct.pack("<4H", *[x & 0x1FFF for x in w]), every, count4)

    def stream_twist(self, vx, vy=0, wz=0, world=False, every=20, count4=100):
        return self.stream(2 if world else 0, struct.pack("<hhh", vx, vy, wz), every, count4)

    def silence(self, b):
        self.b += bytes([18, b])
        return self

    def long_silence(self, x):
        self.b += bytes([218]) + struct.pack("<H", x)
        return self

    def current(self, wheel, sel, extra=b""):
        self.b += bytes([11, wheel, sel]) + extra
        return self

    def supply(self, sel, extra=b""):
        self.b += bytes([12, sel]) + extra
        return self

    def bus(self, state, tec=0, rec=0, flags=0):
        self.b += bytes([15, (state & 3) | flags, tec, rec])
        return self


def node_seeds():
    s = {}
    # 1 rad/s = 1000 raw in TWIST (0.001); WHEEL_CMD 0.005 rad/s per raw.
    s["twist-stream-timeout"] = Node().tick(2).enable().tick().stream_twist(300, 0, 0).silence(20)
    s["wheel-stream-nonrigid-timeout"] = (Node().tick(2).enable().tick()
                                          .stream_wheels([2400, -2400, -2400, -2400], 20, 200)
                                          .silence(20))
    s["wheel-then-twist"] = (Node().tick(2).enable().tick()
                             .stream_wheels([2400, -2400, -2400, -2400], 20, 200)
                             .stream_twist(500, 0, 0, False, 20, 20))
    s["reenable-replay"] = (Node().tick(2).enable().tick().twist(200).tick(5)
                            .mode(0).tick(2).enable().tick().twist(200, policy=5).tick(3))
    s["tick-10ms"] = Node(period_idx=7).tick(2).enable().tick(60)
    s["boot-tick-enable"] = Node().enable().tick(3)
    # 6 ms ticks: 2^31 us are 357914 of them (the schedule still fits at 6 ms)
    s["diag-off-long"] = (Node(period_idx=5).tick(2).write_int("period_diag_ms", 0).tick(2)
                          .long_silence(65535).long_silence(23944).tick(40)
                          .write_int("period_diag_ms", 100).tick(30))
    s["absurd-current"] = Node().tick(2).current(0, 2).tick(12)
    s["param-edges"] = (Node().tick(2).write("wheel_limit_rad_s", 0).tick().write(
        "wheel_limit_rad_s", 3).tick().write("cmd_timeout_ms", 2).tick().write(
        "e2e_counter_window", 1).tick().write("node_id", 5).tick().write(
        "enc_counter_bits", 13, struct.pack("<H", 32)).tick().op(0).tick().op(2).tick(2)
        .op(3).tick().write("pid_kp", 1).tick())
    s["offset-2^31"] = (Node(offset_mode=1, fine=300).tick(2).enable().tick()
                        .stream_twist(400, 100, 200, True, 10, 200))
    s["offset-2^32"] = (Node(offset_mode=2, fine=300).tick(2).enable().tick()
                        .stream_twist(-400, 0, 300, False, 10, 200))
    s["estop-clear"] = (Node().tick(2).enable().mode(2).tick().mode(3).mode(2).tick().mode(3)
                        .tick().enable().tick())
    s["bus-states"] = (Node().tick(2).bus(2, 130, 5).tick(150).bus(3, 255, 0, 0x10).tick(150)
                       .bus(0).tick(120))
    s["e2e-corrupt"] = (Node().tick(2).enable().twist(100).twist(100, corrupt=10).twist(
        100, corrupt=11).twist(100, corrupt=12).twist(100, policy=6).twist(100, corrupt=9)
        .wheels([10, 10, 10, 10], corrupt=14).tick(3))
    s["paper-latches"] = Node(preset=1, latches=True).tick(2).enable().tick().twist(100).silence(10)
    s["e2e-off"] = Node(e2e_off=True, from_storage=False).tick(2).enable().twist(100, policy=5).tick(5)
    s["fast-tick-sensors"] = (Node(period_idx=1).tick(2).enable().supply(1).tick().supply(0)
                              .current(1, 1).tick(2).current(1, 0).mode(3).tick(3))
    # Identification (MODE 4): kept alive and ended by disable, by the
    # keep-alive's lapse, by an estop; enable refused in it; a motor mask in
    # bits 12..15 (corrupt 9 sets them under a good CRC); parameter service
    # in IDENTIFY; refused while ENABLED.
    ka = Node().tick(2).mode(4)
    for _ in range(6):
        ka = ka.tick(30).mode(4)
    s["identify-keepalive-disable"] = ka.tick(10).mode(0).tick(256).tick(256).tick(256).tick(256)
    s["identify-watchdog"] = Node().tick(2).mode(4).tick(40).mode(4).tick(200)
    s["identify-estop-clear"] = (Node().tick(2).mode(4).tick(10).mode(2).tick(5).mode(3).tick(3)
                                 .mode(4).tick(20).mode(3).tick(3))
    s["identify-mask-enable-refused"] = (Node().tick(2).mode(4, corrupt=9 | (4 << 4)).tick(5)
                                         .enable().tick(3).mode(4, corrupt=9).tick(60))
    s["identify-params"] = (Node().tick(2).mode(4).tick().op(2).tick().write("pid_kp", 1).tick()
                            .write("ident_current_a", 1).tick().op(3).tick().mode(4).tick(40))
    s["identify-refused-enabled"] = Node().tick(2).enable().tick().mode(4).tick(3).mode(0).tick(2)
    s["identify-10ms"] = Node(period_idx=7).tick(2).mode(4).tick(8).mode(4).tick(8).mode(4).tick(30)
    return {k: bytes(v.b) for k, v in s.items()}


def store_seeds():
    return {
        "saves": bytes([0, 0, 3, 100, 0, 0, 5, 200, 0, 2]),
        "torn-first": bytes([0, 0, 3, 100, 0, 0, 5, 200, 0x01, 40, 0, 2]),
        "torn-erase-second": bytes([0, 0, 3, 100, 0, 0, 5, 200, 0x15, 0, 0, 2]),
        "io-error-power-on": bytes([0, 0, 3, 100, 0, 0, 7, 200, 0x03, 12, 0, 0, 4, 9, 0, 2]),
        "bit-rot": bytes([0, 0, 3, 100, 0, 3, 0, 20, 0, 2, 67, 1, 30, 0, 2]),
        "image": bytes([0x03]) + bytes(15) + bytes([0x01, 0x01, 0, 0, 0, 0, 0x80, 0x3F]) + bytes(4),
    }


def codec_seeds():
    out = {}
    for i in range(16):
        out[f"encode-{i}"] = bytes([i << 1]) + bytes(range(1, 40))
        out[f"decode-{i}"] = bytes([(i << 1) | 1, 4, 1]) + bytes(range(9, 17))
    return out


def text_seeds(items):
    return {f"seed-{i}": s.encode() for i, s in enumerate(items)}


SCENARIOS = ["turning", "turning:right,follow", "turning:left,v0=0.1", "step:vx=0.3,t0=0.5",
             "step:vx=0.3,vy=-0.2,wz=0.5,world,duration=7", "turning:angle=180,duration=3600"]
FAULTS = ["encoder-dead:1@2+3", "stall:2@1", "encoder-glitch:3:500@2", "encoder-jitter:4:3@1+2",
          "current-spike:1:50@2+0.1", "load:2:20@1+5", "supply-sag:15@3+0.5", "can-drop:0.1",
          "can-corrupt:0.05@1+2", "bus-off@2+1", "estop@3+1", "nv-tear:2"]
ARGS = ["twist\x000.3\x000\x000\x00--rate\x0050\x00--duration\x002",
        "wheels\x002\x002\x00-2\x00-2\x00--rate=50", "set\x00cmd_timeout_ms\x00250\x00--node\x003",
        "monitor\x00--duration\x005\x00--csv\x00t.csv\x00--all-nodes", "estop\x00--counter\x007",
        "--iface\x00vcan1\x00wait-rest\x00--timeout\x005000", "drive\x00turning:left\x00--quiet",
        "send-raw\x00--\x00-0F1#00"]


# Too slow for a seed (seconds per run): kept only as a regression input,
# tests/fuzz/regressions/fuzz_node/item4-diag-off-2e31us.
SLOW = {"diag-off-long"}


def main():
    sets = {"fuzz_node": {k: v for k, v in node_seeds().items() if k not in SLOW}, "fuzz_store": store_seeds(), "fuzz_codec": codec_seeds(),
            "fuzz_scenario": text_seeds(SCENARIOS), "fuzz_faults": text_seeds(FAULTS),
            "fuzz_agvctl_args": text_seeds(ARGS)}
    for name, seeds in sets.items():
        d = os.path.join(HERE, "corpus", name)
        os.makedirs(d, exist_ok=True)
        for f in os.listdir(d):
            os.remove(os.path.join(d, f))
        for k, v in seeds.items():
            with open(os.path.join(d, k), "wb") as fh:
                fh.write(v)
        print(f"{name}: {len(seeds)} seeds")


if __name__ == "__main__":
    main()
