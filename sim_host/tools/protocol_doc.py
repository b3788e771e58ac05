#!/usr/bin/python3
"""docs/can-protocol.md, rendered from docs/templates/can-protocol.md
(sim_host/tools/docgen.py) with what the program and the DBC say:

  - the HEARTBEAT faults, warnings and limited_by bits, the controller
    states and the bus states, from `codec_cli facts` (the X-macro tables of
    include/agv/status_bits.h through agv_status_name/agv_status_text);
  - the bus-load figures the schedule implies: frames per second from the
    DBC's cycle times, bits per frame from busload.py's bit-stuffing model,
    the worked-example TWIST_CMD from `codec_cli encode`.

  protocol_doc.py --cli build/host/codec_cli [--dbc docs/agv_can.dbc]
                  [--doc docs/can-protocol.md] [--check]

--check writes nothing and exits 1 when the doc differs from what would be
written (tests/dbc/test_dbc_agree.py runs the same comparison in
`make test-dbc`).
"""
import argparse
import json
import logging
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import busload  # noqa: E402
import docgen  # noqa: E402

COMMAND = "make docs"
BITRATE = 500000
HOST_TWIST_HZ = 50
# (facts key, placeholder prefix, header of the meaning column)
BIT_FIELDS = (("faults", "fault", "condition"), ("warnings", "warning", "meaning"),
              ("limited_by", "limit", "meaning"))


def facts(cli):
    """`codec_cli facts` as a dict (see tests/dbc/codec_cli.c)."""
    out = subprocess.run([cli, "facts"], stdout=subprocess.PIPE, check=True, text=True).stdout
    return json.loads(out)


def table(head, rows):
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def status_values(f):
    """Tables and bit numbers of the status fields."""
    v = {}
    for key, prefix, what in BIT_FIELDS:
        entries = f[key]["entries"]
        v["status." + key] = table(("bit", "name", what),
                                   [(e["index"], e["name"], e["text"]) for e in entries])
        v.update({"bit.%s.%s" % (prefix, e["name"]): str(e["index"]) for e in entries})
    states = f["states"]["entries"]
    v["status.states"] = table(("value", "state", "meaning"),
                               [(e["index"], e["name"], e["text"]) for e in states])
    v.update({"state." + e["name"]: str(e["index"]) for e in states})
    for key in ("states", "bus_states"):
        # the DBC's value tables name each code with the lower-case NAME
        v["status.%s_values" % key[:-1]] = ", ".join(
            "%d %s" % (e["index"], e["name"].lower()) for e in f[key]["entries"])
    return v


def pct(bits_s):
    return "%.1f" % (100.0 * bits_s / BITRATE)


def busload_values(cli, dbc_path):
    """Frames per second at the DBC's cycle times, the range of bits they
    can take, and the host's TWIST_CMD stream."""
    logging.getLogger("canmatrix").setLevel(logging.ERROR)
    import canmatrix.formats
    db = canmatrix.formats.loadp_flat(dbc_path)
    periodic = [(f, int(f.attributes.get("GenMsgCycleTime", 0))) for f in db.frames
                if "CTRL" in f.transmitters]
    periodic = [(f, ms) for f, ms in periodic if ms > 0]
    fps = sum(1000.0 / ms for _, ms in periodic)
    lo = sum(1000.0 / ms * busload.frame_bits_bounds(f.size)[0] for f, ms in periodic)
    hi = sum(1000.0 / ms * busload.frame_bits_bounds(f.size)[1] for f, ms in periodic)
    fast = sorted(f.name for f, ms in periodic if ms == 10)
    slow = [f.name for f, ms in periodic if ms == 100]   # in the DBC's order (by code)
    example = subprocess.run([cli, "encode", "TWIST_CMD", "vx=0.5", "counter=1"],
                             stdout=subprocess.PIPE, check=True, text=True).stdout.strip()
    can_id, data = busload.parse_frame(example)
    tw = busload.frame_bits(can_id, data) * HOST_TWIST_HZ
    tw_lo, tw_hi = (b * HOST_TWIST_HZ for b in busload.frame_bits_bounds(len(data)))
    return {"bus.n_10ms": str(len(fast)), "bus.names_100ms": ", ".join(slow[:-1]) + " and " +
            slow[-1], "bus.frames_s": "%.0f" % fps,
            "bus.kbit_lo": "%.1f" % (lo / 1e3), "bus.kbit_hi": "%.1f" % (hi / 1e3),
            "bus.pct_lo": pct(lo), "bus.pct_hi": pct(hi),
            "bus.four_pct_lo": pct(4 * lo), "bus.four_pct_hi": pct(4 * hi),
            "bus.twist_hz": str(HOST_TWIST_HZ), "bus.twist_frame": example,
            "bus.twist_bits": "%d" % (tw / HOST_TWIST_HZ), "bus.twist_kbit": "%.2f" % (tw / 1e3),
            "bus.twist_pct": "%.2f" % (100.0 * tw / BITRATE),
            "bus.twist_pct_lo": "%.2f" % (100.0 * tw_lo / BITRATE),
            "bus.twist_pct_hi": "%.2f" % (100.0 * tw_hi / BITRATE)}


def render(cli, dbc_path):
    v = status_values(facts(cli))
    v.update(busload_values(cli, dbc_path))
    return docgen.page("can-protocol", v, COMMAND)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cli", default=os.path.join("build", "host", "codec_cli"))
    ap.add_argument("--dbc", default=os.path.join("docs", "agv_can.dbc"))
    ap.add_argument("--doc", default=os.path.join("docs", "can-protocol.md"))
    ap.add_argument("--check", action="store_true")
    a = ap.parse_args()
    text = render(a.cli, a.dbc)
    if a.check:
        diff = docgen.differences(a.doc, text)
        if diff:
            print(diff)
            sys.exit("protocol_doc: %s is out of date: run `%s`" % (a.doc, COMMAND))
        return
    docgen.write(a.doc, text)


if __name__ == "__main__":
    main()
