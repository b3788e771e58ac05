#!/usr/bin/python3
"""The supply sample's low-pass (parameter supply_filter_ms): what it buys
against supply measurement noise, and what it costs when the bus really
sags. Lock-step agv_sim runs of the turning scenario for each time
constant (docs/simulation.md, Robustness sweeps, Findings 2):

  noise  --supply-noise SIGMA over --seeds seeds: settling, tracking RMS,
         the true wheel current's ripple (RMS of i_true about its 110 ms
         moving mean over 3-9 s of the first straight, mean of the four
         wheels), path error, faults
  sag    no measurement noise; a source with internal resistance
         (--supply-r) and supply-sag steps during the turn: the largest
         wheel speed error |w_ref - w_true| from 20 ms before the edge to
         300 ms after it (both edges), the peak true current, faults

Prints one Markdown table per part. Needs build/host/agv_sim (make).

  supply_filter_study.py [--sim build/host/agv_sim] [--taus 0,1,2,5,10]
                         [--sigmas 0.1,0.25,0.5] [--seeds 8] [--jobs 2]
"""
import argparse
import csv
import io
import math
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor

SCENARIO = "turning:left"
SAG_T, SAG_D = 15.0, 0.5  # mid-turn, 0.5 s


def run(sim, args, want_log):
    """One lock-step run: (summary dict, log rows or None)."""
    with tempfile.TemporaryDirectory() as d:
        log = os.path.join(d, "run.csv")
        cmd = [sim, "--scenario", SCENARIO, "--lockstep", "--summary"] + args
        if want_log:
            cmd += ["--log", log]
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           timeout=300, check=False)
        line = next((l for l in p.stdout.splitlines() if l.startswith("summary ")), None)
        if p.returncode != 0 or line is None:
            sys.exit("agv_sim failed: %s\n%s" % (" ".join(cmd), p.stderr[-400:]))
        m = {k: float(v) for k, v in (kv.split("=") for kv in line.split()[1:])}
        rows = None
        if want_log:
            with open(log, newline="") as f:
                rows = list(csv.DictReader(f))
        return m, rows


def col(rows, name):
    return [float(r[name]) for r in rows]


def current_ripple(rows, t0=3.0, t1=9.0, half=5):
    t = col(rows, "t")
    out = []
    for w in range(1, 5):
        i = col(rows, "i_true%d" % w)
        acc, n = 0.0, 0
        for k in range(half, len(t) - half):
            if t0 <= t[k] <= t1:
                mean = sum(i[k - half:k + half + 1]) / (2 * half + 1)
                acc += (i[k] - mean) ** 2
                n += 1
        out.append(math.sqrt(acc / n) if n else float("nan"))
    return sum(out) / len(out)


def edge_error(rows, edges, before=0.02, after=0.3):
    t = col(rows, "t")
    worst = 0.0
    for w in range(1, 5):
        ref = col(rows, "w_ref%d" % w)
        tru = col(rows, "w_true_at_ref%d" % w)
        for k, tk in enumerate(t):
            if any(e - before <= tk <= e + after for e in edges):
                worst = max(worst, abs(ref[k] - tru[k]))
    return worst


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim", default="build/host/agv_sim")
    ap.add_argument("--taus", default="0,1,2,5,10")
    ap.add_argument("--sigmas", default="0.1,0.25,0.5")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    taus = [float(x) for x in a.taus.split(",")]
    sigmas = [float(x) for x in a.sigmas.split(",")]
    pool = ThreadPoolExecutor(max_workers=a.jobs)

    def filt(tau):
        return ["--set", "supply_filter_ms=%g" % tau]

    # Noise.
    jobs = {}
    for tau in taus:
        for sg in [0.0] + sigmas:
            for seed in range(1, (a.seeds if sg > 0 else 1) + 1):
                args = filt(tau) + ["--supply-noise", "%g" % sg, "--seed", str(seed)]
                jobs[(tau, sg, seed)] = pool.submit(run, a.sim, args, True)
    print("### Supply measurement noise (%s, %d seeds)\n" % (SCENARIO, a.seeds))
    print("| tau ms | sigma V | settled (of seeds) | settle s median / max | tracking RMS % "
          "| current ripple A | path err m (max) | faults |")
    print("|---|---|---|---|---|---|---|---|")
    for tau in taus:
        for sg in [0.0] + sigmas:
            res = [f.result() for k, f in jobs.items() if k[0] == tau and k[1] == sg]
            st = sorted(m["settle_s"] for m, _ in res)
            ok = sum(1 for s in st if math.isfinite(s) and s <= 3.0)
            med = st[len(st) // 2]
            rms = sum(m["wheel_rms_pct"] for m, _ in res) / len(res)
            rip = sum(current_ripple(r) for _, r in res) / len(res)
            path = max(m["path_err_m"] for m, _ in res)
            faults = sorted({int(m["fault_bits"]) for m, _ in res})
            print("| %g | %g | %d/%d | %.2f / %.2f | %.3f | %.3f | %.4f | %s |" % (
                tau, sg, ok, len(res), med, st[-1], rms, rip, path,
                ",".join("0x%x" % f for f in faults)))
    print("\n(settled: settle_s <= 3 s; the clean run settles at 1.8 s)\n")

    # Sag.
    cases = [("--supply-r 0.1", ["--supply-r", "0.1"], []),
             ("--supply-r 0.3", ["--supply-r", "0.3"], []),
             ("--supply-r 0.3 --payload 150", ["--supply-r", "0.3", "--payload", "150"], []),
             ("supply-sag:20@15+0.5", ["--fault", "supply-sag:20@%g+%g" % (SAG_T, SAG_D)],
              [SAG_T, SAG_T + SAG_D]),
             ("supply-sag:12@15+0.5", ["--fault", "supply-sag:12@%g+%g" % (SAG_T, SAG_D)],
              [SAG_T]),
             ("--supply-r 0.2, supply-sag:20@15+0.5",
              ["--supply-r", "0.2", "--fault", "supply-sag:20@%g+%g" % (SAG_T, SAG_D)],
              [SAG_T, SAG_T + SAG_D])]
    sj = {(tau, c[0]): pool.submit(run, a.sim, filt(tau) + c[1], True)
          for tau in taus for c in cases}
    print("### Supply sag (no measurement noise)\n")
    print("| case | tau ms | settle s | tracking RMS % | edge speed err rad/s | peak current A "
          "| min bus V | faults (t s) |")
    print("|---|---|---|---|---|---|---|---|")
    for c in cases:
        for tau in taus:
            m, rows = sj[(tau, c[0])].result()
            edge = edge_error(rows, c[2]) if c[2] else float("nan")
            print("| %s | %g | %.2f | %.3f | %s | %.2f | %.2f | 0x%x (%g) |" % (
                c[0], tau, m["settle_s"], m["wheel_rms_pct"],
                "-" if math.isnan(edge) else "%.4f" % edge, m["max_current_a"],
                m["min_bus_v"], int(m["fault_bits"]), m["fault_t"]))
    pool.shutdown()


if __name__ == "__main__":
    main()
