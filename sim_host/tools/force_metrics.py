#!/usr/bin/python3
"""How closely a turning run's reported forces match the plant's truth, from an
agv_sim CSV log (agv_sim --log; 10 ms rows, telemetry as received).

  body wrench  per phase: RMS of BODY_FORCE (fx, fy, mz) minus the plant's true
               net force on the body (world frame), against the limit
               max(0.25 N, TOL x the phase's peak true |F| over both
               components) for fx, fy and 0.1 N m for mz; in the cruise also
               the largest reported |mz| (limit 0.1 N m). The truth is the
               mean net force over the interval the BODY_FORCE frame covers
               (fx_true_mean..: the body's momentum change between two frames
               over their time; BODY_FORCE is a period mean too), or with
               --instant the plant's force at the row's instant (fx_true..)
  traction     per wheel over the whole run: RMS of TRACTION (ft1..ft4) minus
               the plant's contact force in the same sign (ft_true1..4), as %
               of its peak (limit 5 %); only when the log has the columns
  payload      the PAYLOAD estimate (mass) against the plant's moving mass
               (mass_true) at the end of each phase, when the log has them

Phases: accel 0.5-3 s, turn 10-20 s, cruise 21-29.5 s. TOL is 5 % (issue 10)
or what --tol says (10 % for the mismatch runs).

  force_metrics.py out/run.csv [--tol 0.10] [--instant] [--json] [--check]"""
import argparse
import json
import sys

import numpy as np

PHASES = {"accel": (0.5, 3.0), "turn": (10.0, 20.0), "cruise": (21.0, 29.5)}
FLOOR_N = 0.25
MZ_LIMIT_NM = 0.1
TRACTION_PCT = 5.0


def load(path):
    return np.genfromtxt(path, delimiter=",", names=True)


def rms(x):
    return float(np.sqrt(np.mean(np.asarray(x) ** 2)))


def truth_columns(d, instant):
    if not instant and "fx_true_mean" in d.dtype.names:
        return "fx_true_mean", "fy_true_mean", "mz_true_mean"
    return "fx_true", "fy_true", "mz_true"


def wrench(d, tol, instant=False):
    out = {}
    tx, ty, tz = truth_columns(d, instant)
    for name, (t0, t1) in PHASES.items():
        sel = (d["t"] >= t0) & (d["t"] < t1)
        peak = float(max(np.abs(d[tx][sel]).max(), np.abs(d[ty][sel]).max()))
        row = {
            "truth": tx,
            "fx_rms_n": rms(d["fx"][sel] - d[tx][sel]),
            "fy_rms_n": rms(d["fy"][sel] - d[ty][sel]),
            "mz_rms_nm": rms(d["mz"][sel] - d[tz][sel]),
            "peak_true_n": peak,
            "limit_n": max(FLOOR_N, tol * peak),
        }
        if name == "cruise":
            row["mz_max_abs_nm"] = float(np.abs(d["mz"][sel]).max())
        row["ok"] = bool(row["fx_rms_n"] <= row["limit_n"] and row["fy_rms_n"] <= row["limit_n"]
                         and row["mz_rms_nm"] <= MZ_LIMIT_NM
                         and row.get("mz_max_abs_nm", 0.0) <= MZ_LIMIT_NM + 1e-9)
        out[name] = row
    return out


def traction(d):
    names = d.dtype.names
    if not all(("ft%d" % i) in names and ("ft_true%d" % i) in names for i in range(1, 5)):
        return None
    out = {}
    # rows from the first TRACTION frame on (before it both columns are 0)
    first = np.nonzero(np.any([d["ft_true%d" % i] != 0.0 for i in range(1, 5)], axis=0))[0]
    if len(first) == 0:
        return None
    d = d[first[0]:]
    for i in range(1, 5):
        truth = d["ft_true%d" % i]
        peak = float(np.abs(truth).max())
        err = rms(d["ft%d" % i] - truth)
        out["W%d" % i] = {"rms_n": err, "peak_n": peak,
                          "pct": 100.0 * err / peak if peak > 0.0 else float("inf")}
    return out


def payload(d):
    names = d.dtype.names
    if "mass" not in names or "mass_true" not in names:
        return None
    out = {}
    for name, (t0, t1) in PHASES.items():
        sel = (d["t"] >= t0) & (d["t"] < t1)
        if not np.any(sel):
            continue
        k = np.nonzero(sel)[0][-1]
        out[name] = {"mass_kg": float(d["mass"][k]), "mass_true_kg": float(d["mass_true"][k])}
    return out


def metrics(path, tol=0.05, instant=False):
    d = load(path)
    return {"tol": tol, "wrench": wrench(d, tol, instant), "traction": traction(d),
            "payload": payload(d)}


def ok(m):
    good = all(r["ok"] for r in m["wrench"].values())
    if m["traction"] is not None:
        good = good and all(r["pct"] <= TRACTION_PCT for r in m["traction"].values())
    return good


def print_table(m):
    truth = next(iter(m["wrench"].values()))["truth"]
    print("truth: %s" % ("mean net force over each BODY_FORCE frame's interval"
                         if truth.endswith("_mean") else "net force at the row's instant"))
    print("| phase | F_X RMS error | F_Y RMS error | F_theta RMS error | peak true abs(F) "
          "| limit (F_X, F_Y) |")
    print("|---|---|---|---|---|---|")
    for name, r in m["wrench"].items():
        t0, t1 = PHASES[name]
        extra = ""
        if "mz_max_abs_nm" in r:
            extra = " (max abs %.2f)" % r["mz_max_abs_nm"]
        print("| %s %g-%g s | %.2f N | %.2f N | %.3f N m%s | %.2f N | %.2f N |"
              % (name, t0, t1, r["fx_rms_n"], r["fy_rms_n"], r["mz_rms_nm"], extra,
                 r["peak_true_n"], r["limit_n"]))
    if m["traction"] is not None:
        print("traction force per wheel (RMS error, %% of peak): %s" % "  ".join(
            "%s %.2f N %.2f %%" % (k, v["rms_n"], v["pct"]) for k, v in m["traction"].items()))
    if m["payload"] is not None:
        print("payload (end of phase): %s" % "  ".join(
            "%s %.1f kg (true %.1f)" % (k, v["mass_kg"], v["mass_true_kg"])
            for k, v in m["payload"].items()))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv")
    ap.add_argument("--tol", type=float, default=0.05, help="share of the peak (default 0.05)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--check", action="store_true", help="exit 1 when a limit is exceeded")
    ap.add_argument("--instant", action="store_true",
                    help="truth at the row's instant instead of the frame interval's mean")
    a = ap.parse_args()
    m = metrics(a.csv, a.tol, a.instant)
    if a.json:
        print(json.dumps(m, indent=1))
    else:
        print_table(m)
    return 1 if a.check and not ok(m) else 0


if __name__ == "__main__":
    sys.exit(main())
