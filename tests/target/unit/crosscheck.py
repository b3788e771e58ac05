#!/usr/bin/env python3
"""Compares the host and Cortex-M4F outputs of crosscheck.c bit by bit.

Prints, for the closed-loop control run, how many ticks and values differ,
the first differing tick and the largest difference in ULPs per output; for
the libm sweep, per function, how many results differ and by how many ULPs.
Informational: exits 0 whatever the differences (they are findings to
report, not failures), 1 only when a run fails or the outputs do not pair.

usage: crosscheck.py HOST_BINARY TARGET_IMAGE.elf [--qemu QEMU]
"""
import argparse
import struct
import subprocess
import sys

FIELDS = ["V1", "V2", "V3", "V4", "W1", "W2", "W3", "W4", "x", "y", "theta",
          "tau1", "tau2", "tau3", "tau4", "Fx", "Fy", "Mz", "vx", "vy", "wz", "slip"]


def ordered(bits):
    """Maps float bits to integers whose difference counts ULPs."""
    return bits if bits < 0x80000000 else 0x80000000 - bits


def ulps(a, b):
    return abs(ordered(a) - ordered(b))


def value(bits):
    return struct.unpack("<f", struct.pack("<I", bits))[0]


def run(cmd):
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                       timeout=300)
    if p.returncode != 0 or not p.stdout.rstrip().endswith("END"):
        sys.stdout.write(p.stderr)
        sys.exit(f"crosscheck: {cmd[0]} failed ({p.returncode})")
    return [line.split() for line in p.stdout.splitlines() if line[:2] in ("C ", "L ", "F ")]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("host")
    ap.add_argument("image")
    ap.add_argument("--qemu", default="qemu-system-arm")
    args = ap.parse_args()
    host = run([args.host])
    tgt = run(["timeout", "300", args.qemu, "-M", "netduinoplus2",
               "-semihosting-config", "enable=on,target=native", "-nographic",
               "-monitor", "none", "-serial", "null", "-kernel", args.image])
    if len(host) != len(tgt):
        sys.exit(f"crosscheck: {len(host)} host lines, {len(tgt)} target lines")

    runs = {}
    libm = {}
    for h, t in zip(host, tgt):
        if h[0] != t[0] or h[1] != t[1]:
            sys.exit(f"crosscheck: lines do not pair: {h[:2]} {t[:2]}")
        if h[0] in "CL":
            r = runs.setdefault(h[0], {"ticks": 0, "dticks": 0, "dvalues": 0, "first": None,
                                       "abs": {}, "span": {}})
            r["ticks"] += 1
            hv = [int(x, 16) for x in h[2:]]
            tv = [int(x, 16) for x in t[2:]]
            for i, a in enumerate(hv):
                r["span"][FIELDS[i]] = max(r["span"].get(FIELDS[i], 0.0), abs(value(a)))
            d = [i for i, (a, b) in enumerate(zip(hv, tv)) if a != b]
            if d:
                r["dticks"] += 1
                r["dvalues"] += len(d)
                if r["first"] is None:
                    r["first"] = (h[1], [FIELDS[i] for i in d],
                                  max(ulps(hv[i], tv[i]) for i in d))
                for i in d:
                    e = abs(value(hv[i]) - value(tv[i]))
                    r["abs"][FIELDS[i]] = max(r["abs"].get(FIELDS[i], 0.0), e)
        else:
            name = h[1]
            n, nd, mx = libm.get(name, (0, 0, 0))
            a, b = int(h[3], 16), int(t[3], 16)
            if h[2] != t[2]:
                sys.exit(f"crosscheck: {name} arguments differ: {h[2]} {t[2]}")
            libm[name] = (n + 1, nd + (a != b), max(mx, ulps(a, b)))

    for kind, what in (("C", "open-loop control run"), ("L", "closed-loop control run")):
        r = runs.get(kind)
        if r is None:
            continue
        if r["dticks"] == 0:
            print(f"target-float-crosscheck: {what}: {r['ticks']} ticks x {len(FIELDS)} "
                  "outputs bit-identical on host and target")
            continue
        first = r["first"]
        print(f"target-float-crosscheck: {what}: {r['dticks']} of {r['ticks']} ticks differ "
              f"({r['dvalues']} values); first at tick {first[0]} in {','.join(first[1])} "
              f"({first[2]} ulp)")
        print("target-float-crosscheck:   largest difference per output (absolute; "
              "relative to the output's largest magnitude in the run):")
        for k in FIELDS:
            if k in r["abs"]:
                sp = r["span"][k]
                rel = r["abs"][k] / sp if sp > 0 else float("inf")
                print(f"target-float-crosscheck:     {k:<6} {r['abs'][k]:.3g} "
                      f"(rel {rel:.2g}, max |value| {sp:.3g})")
    for name, (n, nd, mx) in libm.items():
        print(f"target-float-crosscheck: {name:<11} {nd:4d} of {n} results differ, "
              f"max {mx} ulp")
    return 0


if __name__ == "__main__":
    sys.exit(main())
