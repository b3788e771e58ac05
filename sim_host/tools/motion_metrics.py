#!/usr/bin/python3
"""Figures of a turning run's motion from an agv_sim CSV log (agv_sim --log):
how closely the wheels follow their references, and how smooth the reported
wheel torques are.

  tracking     RMS over the four wheels and every 10 ms row of the turn (10-20 s)
               of W_true - W_ref: the WHEEL_REF telemetry against the plant's true
               speed at the instant that frame was sent (w_true_at_ref), as % of the
               turn's peak |W_ref|
  smoothness   per wheel and phase: RMS of (WHEEL_TORQUE 10 ms sample - its
               0.2 s centred mean), as % of the phase's peak |0.2 s mean|
  stops        watchdog stops (rising edges of the CMD_TIMEOUT warning)

Used by tests/motion/ and the speed-loop report; run by hand as
  motion_metrics.py out/run.csv"""
import argparse
import json
import sys

import numpy as np

PHASES = {"accel": (0.5, 3.0), "turn": (10.0, 20.0)}
WINDOW_S = 0.2
ROW_S = 0.01
W_CMD_TIMEOUT = 1 << 0
ENABLED = 2


def load(path):
    return np.genfromtxt(path, delimiter=",", names=True)


def centred_mean(x, n):
    """Mean over n samples centred on each sample (n odd; edges: shorter)."""
    k = n // 2
    c = np.cumsum(np.concatenate(([0.0], x)))
    out = np.empty_like(x)
    for i in range(len(x)):
        lo, hi = max(0, i - k), min(len(x), i + k + 1)
        out[i] = (c[hi] - c[lo]) / (hi - lo)
    return out


def tracking_pct(d, t0=10.0, t1=20.0):
    sel = (d["t"] >= t0) & (d["t"] < t1)
    err = np.concatenate([d["w_true_at_ref%d" % i][sel] - d["w_ref%d" % i][sel]
                          for i in range(1, 5)])
    peak = max(np.abs(d["w_ref%d" % i][sel]).max() for i in range(1, 5))
    return 100.0 * np.sqrt(np.mean(err ** 2)) / peak


def smoothness_pct(d, phase):
    t0, t1 = PHASES[phase]
    n = int(round(WINDOW_S / ROW_S)) + 1  # 21 rows: 0.2 s centred
    out = {}
    for i in range(1, 5):
        tau = d["tau%d" % i]
        mean = centred_mean(tau, n)
        sel = (d["t"] >= t0) & (d["t"] < t1)
        resid = tau[sel] - mean[sel]
        out["W%d" % i] = 100.0 * np.sqrt(np.mean(resid ** 2)) / np.abs(mean[sel]).max()
    return out


def watchdog_stops(d):
    on = ((d["warnings"].astype(int) & W_CMD_TIMEOUT) != 0) & (d["state"] == ENABLED)
    return int(np.sum(np.diff(on.astype(int)) > 0))


def metrics(path):
    d = load(path)
    return {"tracking_pct": tracking_pct(d),
            "smoothness_pct": {p: smoothness_pct(d, p) for p in PHASES},
            "watchdog_stops": watchdog_stops(d)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    m = metrics(a.csv)
    if a.json:
        print(json.dumps(m, indent=1))
        return 0
    print("tracking over the turn: %.4f %% of peak" % m["tracking_pct"])
    for p, v in m["smoothness_pct"].items():
        print("torque smoothness, %-5s: %s" % (p, "  ".join("%s %.2f %%" % kv for kv in v.items())))
    print("watchdog stops: %d" % m["watchdog_stops"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
