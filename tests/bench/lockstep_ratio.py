#!/usr/bin/env python3
"""make bench: agv_sim's lock-step turning run with the fast plant and with
the reference plant, alternately and back to back, N times each; prints the
best wall time of each (the least disturbed on a shared machine, from
agv_sim's own summary line), the real-time factors and their ratio."""
import re
import subprocess
import sys

N = 5
SCENARIO = ["--scenario", "turning:left", "--lockstep"]


def wall(sim, integrator):
    proc = subprocess.run([sim, *SCENARIO, "--integrator", integrator],
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                          timeout=120, check=True)
    m = re.search(r"simulated ([0-9.]+) s in ([0-9.]+) s wall", proc.stderr)
    if not m:
        sys.exit("lockstep_ratio: no summary line from agv_sim")
    return float(m.group(1)), float(m.group(2))


def main():
    sim = sys.argv[1]
    best = {"fast": None, "reference": None}
    sim_s = 0.0
    for _ in range(N):
        for integ in best:
            sim_s, w = wall(sim, integ)
            best[integ] = w if best[integ] is None else min(best[integ], w)
    f, r = best["fast"], best["reference"]
    print("bench: agv_sim %s (%.0f s simulated), best of %d: fast plant %.3f s wall "
          "(%.0f x real time), reference plant %.3f s (%.0f x real time): %.1f x faster"
          % (" ".join(SCENARIO), sim_s, N, f, sim_s / f, r, sim_s / r, r / f))


main()
