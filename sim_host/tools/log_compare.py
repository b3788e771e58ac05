#!/usr/bin/python3
"""Are two agv_sim CSV logs (agv_sim --log) the same run to within rounding?

For a change that is meant to keep the firmware's behaviour but not its
last bits (a division turned into a multiplication by a reciprocal, a sum
taken in another order), a byte comparison of the logs is too strict and
"the tests pass" too loose. This compares every column of two logs of the
same scenario, row by row:

  physical columns   max |a - b| over the run, against the column's peak |a|:
                     at most --rel of it (default 0.1 %, the bound the plant's
                     fast mode is held to against its reference mode)
  pose columns       x, y (m) within --pose-m (1 mm), theta within --pose-rad
                     (1 mrad), at every row
  discrete columns   the state, fault and warning words, the counters and the
                     payload flags: equal at every row, except limited_by and
                     payload_flags, whose bits can flip on the tick a value
                     sits on a threshold; they are reported, and fail only
                     when they differ on more than --flip rows

Prints one line per column that differs, the worst first, and a verdict;
exit status 0 when the logs agree, 1 when not, 2 on unusable input.

  log_compare.py before.csv after.csv
"""
import argparse
import csv
import sys

POSE_M = ("x", "y", "x_true", "y_true")
POSE_RAD = ("theta", "theta_true")
DISCRETE = ("state", "faults", "warnings", "hb_counter", "bus_state", "tec", "rec",
            "bus_off_count", "rej_crc", "rej_unknown", "rej_state", "cmd_timeouts",
            "tx_dropped", "rx_overflow", "cmd_world")
FLIPPABLE = ("limited_by", "payload_flags")


def load(path):
    try:
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
    except OSError as e:
        sys.exit(f"log_compare: {path}: {e.strerror}")
    if len(rows) < 2:
        sys.exit(f"log_compare: {path}: no data rows")
    head = rows[0]
    cols = {name: [] for name in head}
    for n, row in enumerate(rows[1:], start=2):
        if len(row) != len(head):
            sys.exit(f"log_compare: {path}:{n}: {len(row)} fields, the header has {len(head)}")
        for name, v in zip(head, row):
            cols[name].append(float(v))
    return head, cols


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before")
    ap.add_argument("after")
    ap.add_argument("--rel", type=float, default=1e-3,
                    help="physical columns: max difference / peak (default 1e-3)")
    ap.add_argument("--pose-m", type=float, default=1e-3)
    ap.add_argument("--pose-rad", type=float, default=1e-3)
    ap.add_argument("--flip", type=int, default=2,
                    help="rows on which limited_by / payload_flags may differ (default 2)")
    args = ap.parse_args()
    head_a, a = load(args.before)
    head_b, b = load(args.after)
    if head_a != head_b:
        print("log_compare: the logs have different columns", file=sys.stderr)
        return 2
    if len(a["t"]) != len(b["t"]) or a["t"] != b["t"]:
        print("log_compare: the logs have different rows (times)", file=sys.stderr)
        return 2
    failed, lines = [], []
    identical = 0
    for name in head_a[1:]:
        xa, xb = a[name], b[name]
        diff = [abs(p - q) for p, q in zip(xa, xb)]
        worst = max(diff)
        if worst == 0.0:
            identical += 1
            continue
        if name in DISCRETE or name in FLIPPABLE:
            rows = sum(1 for d in diff if d != 0.0)
            first = next(i for i, d in enumerate(diff) if d != 0.0)
            bad = name in DISCRETE or rows > args.flip
            lines.append((float("inf") if bad else 0.0,
                          f"{name:<16} differs on {rows} rows (first at t = {a['t'][first]:.2f} s)"))
            if bad:
                failed.append(name)
            continue
        if name in POSE_M or name in POSE_RAD:
            bound = args.pose_m if name in POSE_M else args.pose_rad
            unit = "m" if name in POSE_M else "rad"
            lines.append((worst / bound, f"{name:<16} max |diff| {worst:.3g} {unit} "
                                         f"(bound {bound:g} {unit})"))
            if worst > bound:
                failed.append(name)
            continue
        peak = max(abs(v) for v in xa)
        rel = worst / peak if peak > 0.0 else float("inf")
        lines.append((rel / args.rel, f"{name:<16} max |diff| {worst:.3g}, {100.0 * rel:.4f} % "
                                      f"of its peak {peak:.4g}"))
        if rel > args.rel:
            failed.append(name)
    for _, text in sorted(lines, key=lambda kv: -kv[0]):
        print(f"log_compare: {text}")
    n = len(head_a) - 1
    print(f"log_compare: {identical} of {n} columns identical, {n - identical - len(failed)} "
          f"within bounds, {len(failed)} outside" + (f": {', '.join(failed)}" if failed else ""))
    print("log_compare: " + ("AGREE" if not failed else "DIFFER"))
    return 0 if not failed else 1


if __name__ == "__main__":
    sys.exit(main())
