#!/usr/bin/python3
"""DBC agreement: docs/agv_can.dbc (loaded with Debian's canmatrix) against the
C codec (through tests/dbc/codec_cli, which uses only the core library).

1. Layout: the messages (name, id, dlc, sender, receiver) and signals (name,
   start, length, sign, float, factor, unit, min/max, value tables) of the DBC
   equal what `codec_cli list` reports, in both directions, so that drift on
   either side fails. Cycle times equal the spec's default periods.
2. canmatrix -> C: for every message and many value sets (edges of each
   range, random values), canmatrix packs the raw values (Frame.encode) and
   codec_cli decodes; physical values agree within half an LSB.
3. C -> canmatrix: codec_cli encodes (including out-of-range and non-finite
   inputs), canmatrix decodes; values agree within half an LSB after the
   spec's saturation, and the CRC of E2E messages equals the CRC-8/SAE-J1850
   written below (not the C one).
4. Status facts: `codec_cli facts` (the X-macro tables of
   include/agv/status_bits.h) is consistent with itself and the codec, and
   the DBC's comments of HEARTBEAT faults/warnings/limited_by/state and
   BUS_STATUS bus_state list exactly its bits ("0 ESTOP_CMD, 1 ..."), its
   value tables name exactly its codes (lower-case NAME), in both directions.
5. Reserved bits: each message comment's "Bits X..Y reserved" equals the
   bits no signal of the DBC covers (and a message with such bits says so).
6. docs/can-protocol.md is what `make docs` (sim_host/tools/protocol_doc.py)
   writes from its template, the facts and the DBC.

Run with /usr/bin/python3 (Debian's canmatrix). The last line is
"N passed, M failed"; the exit status is 1 on any failure.
"""
import argparse
import decimal
import json
import logging
import math
import os
import random
import re
import struct
import subprocess
import sys
import traceback

logging.getLogger("canmatrix").setLevel(logging.ERROR)  # silence "ldf is not supported"
import canmatrix.formats  # noqa: E402
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from crc8_j1850 import crc8_j1850  # noqa: E402  (independent of the C codec)
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                                "sim_host", "tools"))
import protocol_doc  # noqa: E402  (the generator of docs/can-protocol.md)

D = decimal.Decimal

# Default periods of the spec table [ms]; 0 = event / reply.
SPEC_PERIOD_MS = {
    "MODE_CMD": 0, "TWIST_CMD": 20, "WHEEL_CMD": 20, "HEARTBEAT": 100, "PARAM_REQ": 0,
    "PARAM_RSP": 0, "WHEEL_REF": 10, "WHEEL_SPEED": 10, "WHEEL_TORQUE": 10,
    "MOTOR_VOLTAGE": 10, "MOTOR_CURRENT": 10, "BODY_TWIST": 10, "BODY_FORCE": 10,
    "ODOM_POSE": 10, "BUS_STATUS": 100, "DIAG": 100, "IDENT_STATUS": 0, "IDENT_RESULT": 0,
    "TRACTION": 100, "TRACTION_MARGIN": 100, "PAYLOAD": 100,
}
# Signals whose DBC comment lists the bits or codes of a status table
# (codec_cli facts key), and those whose value table names them.
STATUS_SIGNALS = {("HEARTBEAT", "faults"): "faults", ("HEARTBEAT", "warnings"): "warnings",
                  ("HEARTBEAT", "limited_by"): "limited_by", ("HEARTBEAT", "state"): "states",
                  ("BUS_STATUS", "bus_state"): "bus_states"}
STATUS_ENUMS = {("HEARTBEAT", "state"): "states", ("BUS_STATUS", "bus_state"): "bus_states"}
COMMENT_ENTRY = re.compile(r"\b(\d+) ([A-Z][A-Z0-9_]*)\b")
RESERVED = re.compile(r"\bBits? (\d+)(?:\.\.(\d+))? reserved")
# Signals that carry a value table in the DBC (the spec's enumerations).
SPEC_ENUMS = {("MODE_CMD", "mode"), ("TWIST_CMD", "frame"), ("HEARTBEAT", "state"),
              ("PARAM_REQ", "op"), ("PARAM_RSP", "op"), ("PARAM_RSP", "status"),
              ("BUS_STATUS", "bus_state"), ("IDENT_STATUS", "status"),
              ("IDENT_STATUS", "phase"), ("IDENT_STATUS", "abort"),
              ("IDENT_STATUS", "applied"), ("IDENT_RESULT", "item"), ("IDENT_RESULT", "valid")}


def f32(x):
    """x rounded to IEEE single (as the C side holds it)."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def same_float32(a, b):
    return struct.pack("<f", a) == struct.pack("<f", b)


class Cli:
    def __init__(self, path):
        self.path = path

    def run(self, *args):
        p = subprocess.run([self.path, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True, timeout=60)
        return p.returncode, p.stdout.strip(), p.stderr.strip()

    def batch(self, lines):
        p = subprocess.run([self.path, "batch"], input="".join(l + "\n" for l in lines),
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=300)
        out = p.stdout.splitlines()
        assert len(out) == len(lines), "codec_cli batch answered %d of %d lines" % (len(out), len(lines))
        return out

    def list(self):
        rc, out, _ = self.run("list")
        assert rc == 0
        msgs = {}
        for line in out.splitlines():
            kind, *rest = line.split()
            if kind == "MSG":
                name, kv = rest[0], dict(t.split("=", 1) for t in rest[1:])
                msgs[name] = {"id": int(kv["id"], 16), "code": int(kv["code"], 16),
                              "dlc": int(kv["dlc"]), "from_host": kv["from_host"] == "1",
                              "e2e": kv["e2e"] == "1", "signals": {}}
            else:
                msg, name, kv = rest[0], rest[1], dict(t.split("=", 1) for t in rest[2:])
                field = re.fullmatch(r"([a-z]+)(\d+)", kv["field"])
                msgs[msg]["signals"][name] = {
                    "start": int(kv["start"]), "len": int(kv["len"]), "enc": kv["enc"],
                    "factor": D(kv["factor"]), "role": kv["role"], "values": int(kv["values"]),
                    "field": field.group(1), "field_bytes": int(field.group(2)),
                    "unit": kv["unit"]}
        return msgs


def parse_decode(line):
    """'MSG node=N a=1 b=2' -> (MSG, node, {a: '1', b: '2'})."""
    assert not line.startswith("error"), line
    name, *toks = line.split()
    kv = dict(t.split("=", 1) for t in toks)
    return name, int(kv.pop("node")), kv


def raw_range(sig):
    """Raw range of a canmatrix signal."""
    if sig.is_signed:
        return -(1 << (sig.size - 1)), (1 << (sig.size - 1)) - 1
    return 0, (1 << sig.size) - 1


def tol(factor, v):
    """Half an LSB (the encoder's rounding), plus 2^-22 relative: float's own
    resolution of the value, of the product value * (1/factor) and of the
    decoded quotient (each at most 2^-24 relative)."""
    return float(factor) / 2.0 + abs(v) * 2.0 ** -22


def round_half_away(x):
    return int(D(x).to_integral_value(rounding=decimal.ROUND_HALF_UP))


def runs(bits):
    """{56, 57, ..., 63} -> '56..63' (comma-separated runs)."""
    out, bits = [], sorted(bits)
    while bits:
        lo = hi = bits.pop(0)
        while bits and bits[0] == hi + 1:
            hi = bits.pop(0)
        out.append("%d..%d" % (lo, hi) if hi > lo else "%d" % lo)
    return ", ".join(out)


class Suite:
    def __init__(self, db, cli, seed, vectors, dbc_path, doc):
        self.db, self.cli, self.rng, self.vectors = db, cli, random.Random(seed), vectors
        self.dbc_path, self.doc = dbc_path, doc
        self.c = cli.list()
        rc, out, err = cli.run("facts")
        assert rc == 0, err
        self.facts = json.loads(out)
        self.passed = self.failed = 0

    def check(self, name, fn):
        try:
            fn()
            self.passed += 1
            print("ok    %s" % name)
        except Exception:  # report and go on: the summary line counts it
            self.failed += 1
            print("FAIL  %s" % name)
            traceback.print_exc(file=sys.stdout)

    # ---- layout -----------------------------------------------------------
    def test_nodes(self):
        assert sorted(e.name for e in self.db.ecus) == ["CTRL", "HOST"]

    def test_messages(self):
        dbc = {f.name: (f.arbitration_id.id, f.size, tuple(f.transmitters)) for f in self.db.frames}
        c = {n: (m["id"], m["dlc"], ("HOST",) if m["from_host"] else ("CTRL",))
             for n, m in self.c.items()}
        assert dbc == c, "DBC %s\n C  %s" % (sorted(set(dbc.items()) - set(c.items())),
                                            sorted(set(c.items()) - set(dbc.items())))
        for f in self.db.frames:
            assert not f.arbitration_id.extended, f.name
            assert f.comment, "%s has no comment" % f.name

    def dbc_signal(self, sig, receiver):
        enc = "float32" if sig.is_float else ("signed" if sig.is_signed else "unsigned")
        assert sig.is_little_endian and sig.offset == 0, sig.name
        assert sig.receivers == [receiver], (sig.name, sig.receivers)
        return (sig.name, sig.start_bit, sig.size, enc, D(sig.factor), sig.unit)

    def test_signals(self):
        for f in self.db.frames:
            m = self.c[f.name]
            rx = "CTRL" if m["from_host"] else "HOST"
            dbc = {self.dbc_signal(s, rx) for s in f.signals}
            c = {(n, s["start"], s["len"], s["enc"], s["factor"], s["unit"])
                 for n, s in m["signals"].items()}
            assert dbc == c, "%s: only DBC %s; only C %s" % (f.name, sorted(dbc - c), sorted(c - dbc))

    def test_ranges(self):
        """DBC min/max = what the C decoder accepts: the enumeration's values,
        else the raw range times the factor."""
        for f in self.db.frames:
            for s in f.signals:
                cs = self.c[f.name]["signals"][s.name]
                if s.is_float:
                    assert (D(s.min), D(s.max)) == (D("-3.4E+38"), D("3.4E+38")), s.name
                    continue
                lo, hi = raw_range(s)
                if cs["values"]:
                    lo, hi = 0, cs["values"] - 1
                want = (lo * D(s.factor), hi * D(s.factor))
                assert (D(s.min), D(s.max)) == want, (f.name, s.name, s.min, s.max, want)

    def test_value_tables(self):
        have = {(f.name, s.name) for f in self.db.frames for s in f.signals if s.values}
        assert have == SPEC_ENUMS, (have ^ SPEC_ENUMS)
        for f in self.db.frames:
            for s in f.signals:
                n = self.c[f.name]["signals"][s.name]["values"]
                if n:  # the C enumeration and the value table list the same codes
                    assert sorted(s.values) == list(range(n)), (f.name, s.name, s.values)
                elif s.values:  # op: carried verbatim by C, table names 0..3
                    assert sorted(s.values) == [0, 1, 2, 3], (f.name, s.name)

    def test_cycle_times(self):
        got = {f.name: int(f.attributes.get("GenMsgCycleTime", -1)) for f in self.db.frames}
        assert got == SPEC_PERIOD_MS, got

    def test_e2e_layout(self):
        for f in self.db.frames:
            m = self.c[f.name]
            names = {s.name for s in f.signals}
            assert m["e2e"] == ("crc" in names), f.name
            if m["e2e"]:
                crc = f.signal_by_name("crc")
                assert crc.size == 8 and crc.start_bit % 8 == 0 and "counter" in names

    def test_cli_examples(self):
        """The worked example of docs/can-protocol.md, through argv."""
        rc, out, _ = self.cli.run("encode", "TWIST_CMD", "vx=0.5", "counter=1")
        assert rc == 0 and out == "0F1#8813000000000103", out
        assert crc8_j1850([0xF1, 0x00, 0x88, 0x13, 0, 0, 0, 0, 0x01]) == 0x03
        rc, out, _ = self.cli.run("decode", "0F1#8813000000000103")
        assert out == "TWIST_CMD node=1 vx=0.5 vy=0 wz=0 counter=1 frame=0 crc=3", out
        rc, out, _ = self.cli.run("decode", "0F1#88130000000001")  # dlc 7
        assert rc == 1 and out == "error EBADMSG", out
        rc, out, err = self.cli.run("encode", "node=2", "BODY_TWIST", "vx=99")
        assert out == "5F2#FF7F000000000000" and "BODY_TWIST.vx saturated" in err, (out, err)
        rc, out, _ = self.cli.run("encode", "TWIST_CMD", "vx=nan")
        assert rc == 1 and out == "error ERANGE", out
        assert crc8_j1850(b"123456789") == 0x4B

    # ---- status facts (agv/status_bits.h) ------------------------------------
    def entries(self, key):
        return {e["index"]: e["name"] for e in self.facts[key]["entries"]}

    def test_facts_consistent(self):
        """The dump agrees with itself (names vs masks and counts) and fits
        the signals that carry it."""
        for (msg, sig), key in STATUS_SIGNALS.items():
            ent = self.entries(key)
            assert ent, key
            total = self.facts[key]
            if "all" in total:
                mask = 0
                for bit in ent:
                    mask |= 1 << bit
                assert mask == total["all"], (key, hex(mask), hex(total["all"]))
                assert max(ent) < self.c[msg]["signals"][sig]["len"], (key, max(ent))
            else:  # an enumeration: codes 0..count-1, as the codec accepts
                assert sorted(ent) == list(range(total["count"])), (key, sorted(ent))
                assert self.c[msg]["signals"][sig]["values"] == total["count"], (msg, sig)

    def test_status_comments(self):
        bad = []
        for (msg, sig), key in STATUS_SIGNALS.items():
            s = self.db.frame_by_name(msg).signal_by_name(sig)
            got = [(int(b), n) for b, n in COMMENT_ENTRY.findall(s.comment or "")]
            want = sorted(self.entries(key).items())
            if sorted(got) != want or len(set(got)) != len(got):
                bad.append("%s.%s: the comment lists %s; status_bits.h has: %s" % (
                    msg, sig, got, ", ".join("%d %s" % e for e in want)))
        assert not bad, "\n".join(bad)

    def test_status_value_tables(self):
        bad = []
        for (msg, sig), key in STATUS_ENUMS.items():
            s = self.db.frame_by_name(msg).signal_by_name(sig)
            got = {int(k): v for k, v in s.values.items()}
            want = {i: n.lower() for i, n in self.entries(key).items()}
            if got != want:
                bad.append("%s.%s: VAL_ %s; status_bits.h: %s" % (msg, sig, got, want))
        assert not bad, "\n".join(bad)

    # ---- reserved bits --------------------------------------------------------
    def test_reserved_bits(self):
        """Each message comment states exactly the bits no signal covers."""
        bad = []
        for f in self.db.frames:
            covered = set()
            for s in f.signals:
                bits = set(range(s.start_bit, s.start_bit + s.size))
                if bits & covered or max(bits) >= 8 * f.size:
                    bad.append("%s: signal %s overlaps or leaves the frame" % (f.name, s.name))
                covered |= bits
            free = set(range(8 * f.size)) - covered
            stated = set()
            for lo, hi in RESERVED.findall(f.comment or ""):
                stated |= set(range(int(lo), int(hi or lo) + 1))
            if stated != free:
                bad.append("%s: the comment says bits %s reserved, the signals leave %s free"
                           % (f.name, runs(stated) or "none", runs(free) or "none"))
        assert not bad, "\n".join(bad)

    def test_protocol_doc(self):
        diff = protocol_doc.docgen.differences(self.doc, protocol_doc.render(self.cli.path,
                                                                             self.dbc_path))
        assert not diff, "%s\n%s is out of date: run `%s`" % (diff, self.doc,
                                                              protocol_doc.COMMAND)

    # ---- value sets -----------------------------------------------------------
    def edge_and_random_raw(self, sig, cs, k):
        """Raw value for canmatrix: vector k < 8 takes edges, later ones random."""
        lo, hi = raw_range(sig)
        if cs["values"]:
            hi = cs["values"] - 1
        edges = [lo, hi, 0, min(1, hi), max(-1, lo), lo + 1, hi - 1, (lo + hi) // 2]
        if k < len(edges):
            return edges[k]
        return self.rng.randint(lo, hi)

    def random_float32(self, k):
        special = [0.0, -0.0, 1.5, -2.0, math.inf, -math.inf, math.nan, 3.4e38, 1e-45, -1e-40]
        if k < len(special):
            return special[k]
        return f32(self.rng.uniform(-1e6, 1e6) * 10.0 ** self.rng.randint(-20, 20))

    def test_canmatrix_to_c(self, frame):
        m = self.c[frame.name]
        lines, expect = [], []
        for k in range(self.vectors):
            raw, phys = {}, {}
            for s in frame.signals:
                cs = m["signals"][s.name]
                if cs["role"] == "crc":
                    raw[s.name] = 0
                elif s.is_float:
                    raw[s.name] = phys[s.name] = self.random_float32(k)
                elif cs["field"] == "float":
                    # a physical value anywhere in the range (not an LSB multiple),
                    # to raw by round-half-away with the DBC's factor
                    lo, hi = raw_range(s)
                    r = self.edge_and_random_raw(s, cs, k)
                    v = float(r * D(s.factor))
                    if k >= 8:
                        v = self.rng.uniform(float(lo * D(s.factor)), float(hi * D(s.factor)))
                    phys[s.name] = v
                    raw[s.name] = max(lo, min(hi, round_half_away(D(v) / D(s.factor))))
                else:
                    raw[s.name] = phys[s.name] = self.edge_and_random_raw(s, cs, k)
            data = bytearray(frame.encode(raw))
            if m["e2e"]:
                crc = frame.signal_by_name("crc")
                i = crc.start_bit // 8
                data[i] = crc8_j1850([frame.arbitration_id.id & 0xFF, frame.arbitration_id.id >> 8]
                                     + [b for j, b in enumerate(data) if j != i])
                phys["crc"] = data[i]
            lines.append("decode %03X#%s" % (frame.arbitration_id.id, data.hex().upper()))
            expect.append(phys)
        for line, out, phys in zip(lines, self.cli.batch(lines), expect):
            name, node, got = parse_decode(out)
            assert name == frame.name and node == 1, (line, out)
            assert set(got) == {s.name for s in frame.signals}, (line, out)
            for s in frame.signals:
                g, w = got[s.name], phys[s.name]
                cs = m["signals"][s.name]
                if s.is_float:
                    assert same_float32(float(g), w), (line, s.name, g, w)
                elif cs["field"] == "float":
                    assert abs(float(g) - w) <= tol(s.factor, w), (line, s.name, g, w)
                else:
                    assert int(g) == w, (line, s.name, g, w)

    def c_inputs(self, frame, k):
        """Inputs for codec_cli encode: edges, out of range, non-finite, random."""
        m = self.c[frame.name]
        vals = {}
        for s in frame.signals:
            cs = m["signals"][s.name]
            lo, hi = raw_range(s)
            if cs["role"] == "crc":
                continue
            if s.is_float:
                vals[s.name] = self.random_float32(k)
            elif cs["field"] == "float":
                f = float(D(s.factor))
                lo_v, hi_v = lo * f, hi * f
                edges = [lo_v, hi_v, 0.0, f / 2 * 0.999, -f / 2 * 0.999, 0.7 * f, -1.3 * f,
                         lo_v - f, hi_v + f, 1e9, -1e9, math.inf, -math.inf, math.nan]
                if k < len(edges):
                    vals[s.name] = edges[k]
                else:
                    span = hi_v - lo_v
                    vals[s.name] = self.rng.uniform(lo_v - 0.1 * span, hi_v + 0.1 * span)
            else:
                cap = (1 << (8 * cs["field_bytes"])) - 1
                if cs["values"]:
                    vals[s.name] = self.rng.randrange(cs["values"])
                elif cs["role"] == "counter":
                    vals[s.name] = self.rng.randint(0, cap)
                else:  # commands refuse integers wider than the signal
                    top = hi if m["from_host"] else min(cap, 4 * hi + 3)
                    edges = [0, hi, top]
                    vals[s.name] = edges[k] if k < len(edges) else self.rng.randint(0, top)
        return vals

    def test_c_to_canmatrix(self, frame):
        m = self.c[frame.name]
        lines, inputs = [], []
        for k in range(self.vectors):
            vals = self.c_inputs(frame, k)
            lines.append("encode %s %s" % (frame.name, " ".join(
                "%s=%r" % (n, v) for n, v in vals.items())))
            inputs.append(vals)
        for line, out, vals in zip(lines, self.cli.batch(lines), inputs):
            nonfinite = [n for n, v in vals.items() if m["signals"][n]["field"] == "float"
                         and m["signals"][n]["enc"] != "float32" and not math.isfinite(v)]
            if m["from_host"] and nonfinite:
                assert out == "error ERANGE", (line, out)
                continue
            assert not out.startswith("error"), (line, out)
            id_text, hex_text = out.split("#")
            assert int(id_text, 16) == frame.arbitration_id.id, (line, out)
            data = bytes.fromhex(hex_text)
            assert len(data) == frame.size, (line, out)
            dec = frame.decode(data)
            for s in frame.signals:
                cs = m["signals"][s.name]
                got = dec[s.name].phys_value
                if cs["role"] == "crc":
                    i = s.start_bit // 8
                    want = crc8_j1850([frame.arbitration_id.id & 0xFF, frame.arbitration_id.id >> 8]
                                      + [b for j, b in enumerate(data) if j != i])
                    assert int(got) == want, (line, out, "crc", got, want)
                    continue
                v = vals[s.name]
                if s.is_float:  # raw: canmatrix's scaling (x * 1 + 0) drops the sign of -0
                    got = dec[s.name].raw_value
                    assert same_float32(got, f32(v)), (line, s.name, got, v)
                elif cs["field"] == "float":
                    lo, hi = raw_range(s)
                    f = D(s.factor)
                    want = 0.0 if math.isnan(v) else min(max(v, float(lo * f)), float(hi * f))
                    assert abs(float(got) - want) <= tol(f, want), (line, s.name, got, want)
                else:
                    lo, hi = raw_range(s)
                    want = v % 16 if cs["role"] == "counter" else min(v, hi)
                    assert int(got) == want, (line, s.name, got, want)

    def run(self):
        for name in ("nodes", "messages", "signals", "ranges", "value_tables", "cycle_times",
                     "e2e_layout", "cli_examples"):
            self.check("layout: " + name, getattr(self, "test_" + name))
        for name in ("facts_consistent", "status_comments", "status_value_tables"):
            self.check("status bits: " + name, getattr(self, "test_" + name))
        self.check("layout: reserved bits stated in the message comments", self.test_reserved_bits)
        self.check("docs: %s is what `%s` writes" % (self.doc, protocol_doc.COMMAND),
                   self.test_protocol_doc)
        for f in sorted(self.db.frames, key=lambda f: self.c[f.name]["code"]):
            self.check("%s canmatrix -> C (%d vectors)" % (f.name, self.vectors),
                       lambda f=f: self.test_canmatrix_to_c(f))
            self.check("%s C -> canmatrix (%d vectors)" % (f.name, self.vectors),
                       lambda f=f: self.test_c_to_canmatrix(f))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cli", default="build/host/codec_cli")
    ap.add_argument("--dbc", default="docs/agv_can.dbc")
    ap.add_argument("--seed", type=int, default=20240601)
    ap.add_argument("--vectors", type=int, default=300)
    ap.add_argument("--doc", default="docs/can-protocol.md")
    args = ap.parse_args()
    db = canmatrix.formats.loadp_flat(args.dbc)
    suite = Suite(db, Cli(args.cli), args.seed, args.vectors, args.dbc, args.doc)
    suite.run()
    print("dbc: %d passed, %d failed" % (suite.passed, suite.failed))
    return 1 if suite.failed else 0


if __name__ == "__main__":
    sys.exit(main())
