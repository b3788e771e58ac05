#!/usr/bin/python3
"""Robustness sweeps: many lock-step runs of agv_sim's turning scenario under
randomised conditions, on every core, judged against stated criteria
(docs/simulation.md, "Robustness sweeps").

  sweep.py --sim build/host/agv_sim --runs 1000 --profile wide --out out/sweep
  sweep.py --sim build/host/agv_sim --runs 50 --profile envelope --check

Each run is one agv_sim process with --summary (its metrics are computed
in the process: sim_host/sweep/metrics.h); the command line printed for a
case is exactly the one that ran, so it reproduces the case bit for bit.
The conditions of run i come from a generator seeded by (--seed, i): the
same seed gives the same sweep.

Profiles: `envelope` is the range the firmware is meant to handle (every
run must meet every criterion: --check fails otherwise); `wide` goes beyond
it (larger mismatch, heavier, less grip, worse links), where failures are
findings to report, not errors.
"""
import argparse
import concurrent.futures
import csv
import os
import re
import shlex
import subprocess
import sys
import time

import numpy as np

# HEARTBEAT fault bits (include/agv/status_bits.h)
F_ESTOP_INPUT, F_UNDERVOLTAGE, F_OVERCURRENT, F_STALL, F_TRACKING = 1 << 1, 1 << 3, 1 << 5, 1 << 6, 1 << 11

SCENARIO = "turning:left"
MOTOR_KEYS = ["R", "L", "Kt", "Ke", "J", "b"]

# The criteria (docs/simulation.md states them with their reasons).
CRIT = {
    "tracking": "RMS wheel-speed tracking error (true speed - firmware reference) <= 2 % of the peak reference",
    "settling": "path speed within 2.5 mm/s (0.5 %) of the command from <= 3.0 s on, to 10 s (the start ramp ends at 2 s)",
    "path": "final position within 0.10 m of the commanded path's end (a 14.5 m path)",
    "odometry": "final odometry within 0.05 m and 0.02 rad of the plant's true pose",
    "no_false_fault": "no fault latched that neither the injected fault nor the plant's truth explains",
    "detected": "an injected tripping fault latched a fault (its own bit, or one the truth explains) "
                "within its latency",
    "no_motion": "no motion before the enable; after a FAULT (or the final disable) no bridge driven "
                 "and the kinetic energy never rises (1 mJ)",
}
LIM = {"wheel_rms_pct": 2.0, "settle_s": 3.0, "path_err_m": 0.10, "odom_err_m": 0.05,
       "odom_err_rad": 0.02, "ke_rise_j": 1e-3, "pre_motion_m_s": 1e-6}

# Injected faults: spec template, the fault bits that must latch (0: none may)
# and within how long (s, from the injection; heartbeat every 100 ms
# included), and which criteria still apply.
ALL_CRIT = ("tracking", "settling", "path", "odometry", "no_false_fault", "no_motion")
FAULT_KINDS = {
    "encoder-dead":   (F_STALL | F_TRACKING, 0.81, ("detected", "no_motion")),
    "stall":          (F_STALL | F_TRACKING, 0.81, ("detected", "no_motion")),
    "current-spike":  (F_OVERCURRENT, 0.13, ("detected", "no_motion")),
    "supply-sag":     (F_UNDERVOLTAGE, 0.13, ("detected", "no_motion")),
    "estop":          (F_ESTOP_INPUT, 0.13, ("detected", "no_motion")),
    "spike-1ms":      (0, 0, ALL_CRIT),
    "encoder-glitch": (0, 0, ALL_CRIT),
    "encoder-jitter": (0, 0, ALL_CRIT),
    "load":           (0, 0, ALL_CRIT),
    "can-corrupt":    (0, 0, ("tracking", "odometry", "no_false_fault", "no_motion")),
    "can-drop":       (0, 0, ("tracking", "odometry", "no_false_fault", "no_motion")),
    "bus-off":        (0, 0, ("odometry", "no_false_fault", "no_motion")),
    "sag-mild":       (0, 0, ALL_CRIT),
}

PROFILES = {
    # ranges of: body-mass scale, payload kg, rolling-mu scale, grip scale,
    # motor mismatch (+-), current noise A, ADC step A, supply V, supply R ohm,
    # command rate Hz, period jitter (fraction, agv_sim --cmd-jitter), loss,
    # and the probability of an injected fault
    "envelope": dict(mass=(0.85, 1.2), payload=(0, 20), mu=(0.7, 1.5), grip=(0.8, 1.2),
                     motor=0.10, noise=(0, 0.2), lsb=(0, 0.02), supply=(22.0, 26.0),
                     supply_r=(0, 0.05), rate=(40, 100), jitter=0.3, loss=(0, 0.02),
                     fault_p=0.4),
    "wide": dict(mass=(0.7, 1.6), payload=(0, 60), mu=(0.5, 2.5), grip=(0.4, 1.4),
                 motor=0.30, noise=(0, 0.5), lsb=(0, 0.05), supply=(20.0, 28.0),
                 supply_r=(0, 0.15), rate=(5, 100), jitter=0.45, loss=(0, 0.3),
                 fault_p=0.4),
}


def case(profile, seed, i):
    """The conditions of run i: (agv_sim arguments, parameters, fault kind,
    fault time)."""
    rng = np.random.default_rng([seed, i])
    P = PROFILES[profile]
    u = lambda lo_hi: float(rng.uniform(*lo_hi))
    par = {}
    args = ["--scenario", SCENARIO, "--lockstep", "--summary", "--seed", str(1000 * seed + i)]
    if i == 0:  # the nominal run
        par.update(mass=1.0, payload=0.0, mu=1.0, grip=1.0, rate=50.0, loss=0.0, jitter=0.0,
                   noise=0.0, supply_noise=0.0, lsb=0.0, supply=24.0, supply_r=0.0, motor_dev=0.0,
                   fault="none")
        return args, par, "none", None
    par["mass"] = u(P["mass"])
    par["payload"] = u(P["payload"])
    par["mu"] = u(P["mu"])
    par["grip"] = u(P["grip"])
    args += ["--mismatch", "mass=%.4f" % par["mass"], "--payload", "%.2f" % par["payload"],
             "--mismatch", "mu=%.4f" % par["mu"], "--mismatch", "grip=%.4f" % par["grip"]]
    devs = []
    for key in MOTOR_KEYS:
        for w in range(1, 5):
            f = 1.0 + float(rng.uniform(-P["motor"], P["motor"]))
            devs.append(abs(f - 1.0))
            par["%s%d" % (key, w)] = f
            args += ["--mismatch", "%s:%d=%.4f" % (key, w, f)]
    par["motor_dev"] = float(np.sqrt(np.mean(np.square(devs))))
    par["noise"] = u(P["noise"])
    par["supply_noise"] = 0.5 * par["noise"]
    par["lsb"] = u(P["lsb"])
    par["supply"] = u(P["supply"])
    par["supply_r"] = u(P["supply_r"])
    args += ["--current-noise", "%.4f" % par["noise"], "--current-lsb", "%.4f" % par["lsb"],
             "--supply-noise", "%.4f" % par["supply_noise"], "--supply", "%.3f" % par["supply"],
             "--supply-r", "%.4f" % par["supply_r"]]
    par["rate"] = u(P["rate"])
    par["jitter"] = float(rng.uniform(0.0, P["jitter"]))  # fraction of the period
    par["loss"] = u(P["loss"])
    args += ["--cmd-rate", "%.3f" % par["rate"], "--cmd-jitter", "%.4f" % par["jitter"],
             "--cmd-loss", "%.4f" % par["loss"]]
    kind, t_f = "none", None
    if rng.uniform() < P["fault_p"]:
        kind = str(rng.choice(sorted(FAULT_KINDS)))
        t_f = round(float(rng.uniform(3.0, 27.0)), 3)
        w = int(rng.integers(1, 5))
        if kind in ("stall", "encoder-dead"):
            # A locked rotor or a dead encoder shows only on a wheel that is
            # asked to turn: one commanded at >= 3 rad/s then.
            w = int(rng.choice(moving_wheels(t_f)))
        spec = {
            "encoder-dead": "encoder-dead:%d@%.3f" % (w, t_f),
            "stall": "stall:%d@%.3f" % (w, t_f),
            "current-spike": "current-spike:%d:200@%.3f+0.005" % (w, t_f),
            "supply-sag": "supply-sag:%.1f@%.3f+0.5" % (rng.uniform(8.0, 17.0), t_f),
            "estop": "estop@%.3f+0.2" % t_f,
            "spike-1ms": "current-spike:%d:200@%.3f+0.001" % (w, t_f),
            "encoder-glitch": "encoder-glitch:%d:%d@%.3f" % (
                w, int(rng.choice([-1, 1]) * rng.integers(20, 200)), t_f),
            "encoder-jitter": "encoder-jitter:%d:%d@%.3f" % (w, rng.integers(1, 3), t_f),
            "load": "load:%d:%.2f@%.3f" % (w, rng.uniform(-5.0, 5.0), t_f),
            "can-corrupt": "can-corrupt:%.3f@1" % rng.uniform(0.0, 0.3),
            "can-drop": "can-drop:%.3f@1" % rng.uniform(0.0, 0.2),
            "bus-off": "bus-off@%.3f+%.3f" % (t_f, rng.uniform(0.1, 0.5)),
            "sag-mild": "supply-sag:%.1f@%.3f+0.5" % (rng.uniform(19.0, 21.0), t_f),
        }[kind]
        if kind in ("can-corrupt", "can-drop"):
            t_f = None
        args += ["--fault", spec]
    par["fault"] = kind
    return args, par, kind, t_f


# The paper layout's roller signs h (src/kinematics.c), radius, turning
# profile (sim_host/scenario/scenario.h): the commanded forward wheel speed
# r w_i = vx + h_i vy (heading fixed at 0).
ROLLER_H = (1, -1, 1, -1)
SETTLE_END_S = 10.0  # settling is judged over the first straight (scenario time)
SCENARIO_START_S = 0.07  # board time of the scenario's start (agv_sim's commander)
WHEEL_R_M = 0.0762
V0, T_TURN, TURN_LEN, PSI_F = 0.5, 10.0, 10.0, np.radians(45.0)


def moving_wheels(t):
    u = min(max((t - T_TURN) / TURN_LEN, 0.0), 1.0)
    psi = PSI_F * (u - np.sin(2 * np.pi * u) / (2 * np.pi))
    w = [abs(V0 * (np.cos(psi) + h * np.sin(psi))) / WHEEL_R_M for h in ROLLER_H]
    return [i + 1 for i in range(4) if w[i] >= 3.0]


SUMMARY = re.compile(r"^summary (.*)$", re.M)


def run_one(sim, args):
    t0 = time.monotonic()
    proc = subprocess.run([sim] + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True, timeout=300)
    wall = time.monotonic() - t0
    m = SUMMARY.search(proc.stdout)
    if proc.returncode != 0 or m is None:
        return None, wall, proc.stderr[-500:]
    vals = {}
    for kv in m.group(1).split():
        k, v = kv.split("=")
        vals[k] = float(v)
    return vals, wall, ""


# The firmware's fault thresholds, read from agv_sim --dump-params (main()).
THRESH = {"undervoltage_v": 18.0, "overcurrent_a": 120.0}
TRACKING_TRIP_S = 0.45  # the TRACKING fault needs 0.5 s (10 ms samples)


def justified_bits(m):
    """Fault bits the plant's truth explains: the bus really fell below the
    undervoltage threshold, a current really exceeded the overcurrent
    threshold, a wheel really was off its reference for the fault's time."""
    bits = 0
    if m["min_bus_v"] < THRESH["undervoltage_v"]:
        bits |= F_UNDERVOLTAGE
    if m["max_current_a"] > THRESH["overcurrent_a"]:
        bits |= F_OVERCURRENT
    if m["track_excess_s"] >= TRACKING_TRIP_S:
        bits |= F_TRACKING
    return bits


def judge(kind, t_f, m):
    """Per criterion: True (met), False (not met) or None (does not apply);
    and whether the run ended in a protective trip (a fault the truth
    explains, not injected)."""
    expect, within, applies = FAULT_KINDS.get(kind, (0, 0, ALL_CRIT))
    bits = int(m["fault_bits"])
    explained = justified_bits(m) | expect
    trip = bits != 0 and expect == 0 and (bits & ~explained) == 0
    v = {}
    v["tracking"] = m["wheel_rms_pct"] <= LIM["wheel_rms_pct"]
    v["settling"] = m["settle_s"] <= LIM["settle_s"]
    v["path"] = m["path_err_m"] <= LIM["path_err_m"]
    v["odometry"] = m["odom_err_m"] <= LIM["odom_err_m"] and m["odom_err_rad"] <= LIM["odom_err_rad"]
    v["no_false_fault"] = (bits & ~explained) == 0
    v["detected"] = (expect != 0 and bits != 0 and (bits & ~explained) == 0 and m["fault_t"] >= 0
                     and t_f is not None and t_f <= m["fault_t"] <= t_f + within)
    # An external load torque may drive the wheel after the bridges open
    # (a negative one aids the motion): then only the bridges are judged.
    ke_ok = kind == "load" or m["ke_rise_j"] <= LIM["ke_rise_j"]
    v["no_motion"] = (m["pre_motion_m_s"] <= LIM["pre_motion_m_s"] and ke_ok
                      and int(m["driven_ticks"]) == 0)
    verdict = {k: (v[k] if k in applies else None) for k in CRIT}
    if kind != "none" and (t_f is None or t_f < SETTLE_END_S + SCENARIO_START_S):
        verdict["settling"] = None  # a disturbance inside the settling window
    if bits != 0:
        # The run ended in FAULT: its fault criterion judges it (detected,
        # no_false_fault); the motion criteria do not apply.
        for k in ("tracking", "settling", "path", "odometry"):
            verdict[k] = None
    return verdict, trip


def command_line(sim, args):
    return " ".join(shlex.quote(a) for a in [sim] + args)


def severity(crit, m):
    """How badly a run misses a criterion (for the worst-case lists)."""
    return {
        "tracking": m["wheel_rms_pct"] / LIM["wheel_rms_pct"],
        "settling": min(m["settle_s"], 99.0) / LIM["settle_s"],
        "path": m["path_err_m"] / LIM["path_err_m"],
        "odometry": max(m["odom_err_m"] / LIM["odom_err_m"], m["odom_err_rad"] / LIM["odom_err_rad"]),
        "no_false_fault": float(int(m["fault_bits"]) != 0),
        "detected": 1.0,
        "no_motion": max(m["ke_rise_j"] / LIM["ke_rise_j"], float(m["driven_ticks"])),
    }[crit]


LABELS = {"rate": "TWIST_CMD rate [Hz]", "loss": "TWIST_CMD loss probability",
          "mass_total": "body mass incl. payload [kg] (controller: 100)",
          "grip": "traction mu / nominal", "motor_dev": "RMS motor-parameter mismatch",
          "supply_noise": "sigma of the supply measurement noise [V]"}


def plots(rows, out, maps):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    track = np.array([r["m"]["wheel_rms_pct"] for r in rows if r["v"]["tracking"] is not None])
    settle = np.array([min(r["m"]["settle_s"], 10.0) for r in rows if r["v"]["settling"] is not None])
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    ax[0].hist(track, bins=40, color="tab:blue")
    ax[0].axvline(LIM["wheel_rms_pct"], color="r", ls="--", label="criterion")
    ax[0].set_xlabel("RMS wheel tracking error [% of peak reference]")
    ax[0].set_ylabel("runs")
    ax[0].legend()
    ax[1].hist(settle, bins=40, color="tab:green")
    ax[1].axvline(LIM["settle_s"], color="r", ls="--", label="criterion")
    ax[1].set_xlabel("settling time of the path speed [s] (10 = never)")
    ax[1].legend()
    fig.suptitle("%d runs of %s" % (len(rows), SCENARIO))
    fig.tight_layout()
    fig.savefig(os.path.join(out, "distributions.png"), dpi=110)
    plt.close(fig)

    for n, (map_x, map_y) in enumerate(maps):
        fig, ax = plt.subplots(figsize=(6.5, 5))
        for ok, colour, label in ((True, "tab:green", "pass"), (False, "tab:red", "fail")):
            pts = [(r["p"].get(map_x, np.nan), r["p"].get(map_y, np.nan)) for r in rows
                   if r["ok"] == ok and r["p"]["fault"] == "none"]
            if pts:
                x, y = zip(*pts)
                ax.scatter(x, y, s=14, c=colour, label="%s (%d)" % (label, len(pts)), alpha=0.8)
        ax.set_xlabel(LABELS.get(map_x, map_x))
        ax.set_ylabel(LABELS.get(map_y, map_y))
        ax.set_title("every criterion met, over %s and %s\n(runs without injected faults)"
                     % (map_x, map_y), fontsize=9)
        ax.legend()
        fig.tight_layout()
        fig.savefig(os.path.join(out, "pass_fail_map%s.png" % ("" if n == 0 else "_%d" % (n + 1))),
                    dpi=110)
        plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sim", default="build/host/agv_sim")
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--profile", choices=sorted(PROFILES), default="wide")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", default=None, help="folder for results.csv, report.txt, plots")
    ap.add_argument("--worst", type=int, default=5, help="worst cases listed per criterion")
    ap.add_argument("--map", action="append", default=None,
                    help="X,Y: a pass/fail map over two parameters (repeatable; default "
                         "rate,loss and supply_noise,mass_total)")
    ap.add_argument("--check", action="store_true", help="exit 1 unless every run meets every criterion")
    ap.add_argument("--figdir", default=None,
                    help="also copy the plots there as sweep_*.png (make sweep: docs/figures)")
    a = ap.parse_args()

    dump = subprocess.run([a.sim, "--dump-params", "--json"], stdout=subprocess.PIPE, text=True,
                          check=True)
    import json
    for prm in json.loads(dump.stdout)["params"]:
        if prm["name"] in THRESH:
            THRESH[prm["name"]] = float(prm["value"])
    cases = [case(a.profile, a.seed, i) for i in range(a.runs)]
    t0 = time.monotonic()
    rows = []
    with concurrent.futures.ThreadPoolExecutor(max_workers=a.jobs) as ex:
        futs = [ex.submit(run_one, a.sim, c[0]) for c in cases]
        for i, (fut, (args, par, kind, t_f)) in enumerate(zip(futs, cases)):
            m, wall, err = fut.result()
            if m is None:
                print("sweep: run %d failed to run: %s\n  %s" % (i, err, command_line(a.sim, args)))
                sys.exit(2)
            par = dict(par)
            par["mass_total"] = par["mass"] * 100.0 + par["payload"]  # body kg (nominal 100)
            v, trip = judge(kind, t_f, m)
            ok = all(x is not False for x in v.values())
            rows.append(dict(i=i, args=args, p=par, kind=kind, t_f=t_f, m=m, v=v, ok=ok, trip=trip,
                             wall=wall))
    elapsed = time.monotonic() - t0

    lines = []
    say = lambda s="": lines.append(s)
    sim_s = 31.0 * len(rows)
    say("sweep: %d runs of %s (profile %s, seed %d) in %.1f s wall on %d jobs (%.0f s simulated, "
        "%.0f x real time overall)" % (len(rows), SCENARIO, a.profile, a.seed, elapsed, a.jobs,
                                      sim_s, sim_s / elapsed))
    say("sweep: pass rates against the criteria:")
    for k, text in CRIT.items():
        app = [r for r in rows if r["v"][k] is not None]
        good = sum(1 for r in app if r["v"][k])
        say("  %-15s %4d / %4d  %6.1f %%   %s" % (k, good, len(app), 100.0 * good / max(1, len(app)), text))
    n_ok = sum(r["ok"] for r in rows)
    say("  %-15s %4d / %4d  %6.1f %%   every applicable criterion" % ("all", n_ok, len(rows),
                                                                      100.0 * n_ok / len(rows)))
    trips = [r for r in rows if r["trip"]]
    if trips:
        names = {F_UNDERVOLTAGE: "UNDERVOLTAGE", F_OVERCURRENT: "OVERCURRENT", F_TRACKING: "TRACKING"}
        by = {n: sum(1 for r in trips if int(r["m"]["fault_bits"]) & b) for b, n in names.items()}
        say("sweep: %d protective trips (a fault the plant's truth explains, no fault injected): %s"
            % (len(trips), ", ".join("%s %d" % (n, c) for n, c in by.items() if c)))
        for r in sorted(trips, key=lambda r: r["m"]["fault_t"])[:a.worst]:
            say("  run %d: faults 0x%x at %.3f s, true bus min %.1f V, current max %.0f A, "
                "tracking excess %.2f s, mass %.0f kg, supply %.1f V / %.3f ohm, grip x%.2f" % (
                    r["i"], int(r["m"]["fault_bits"]), r["m"]["fault_t"], r["m"]["min_bus_v"],
                    r["m"]["max_current_a"], r["m"]["track_excess_s"], r["p"]["mass_total"],
                    r["p"]["supply"], r["p"]["supply_r"], r["p"]["grip"]))
            say("    " + command_line(a.sim, r["args"]))
    kinds = sorted({r["kind"] for r in rows})
    say("sweep: by injected fault (runs, all criteria met):")
    say("  " + ", ".join("%s %d/%d" % (k, sum(r["ok"] for r in rows if r["kind"] == k),
                                         sum(1 for r in rows if r["kind"] == k)) for k in kinds))
    nominal = rows[0]["m"]
    say("sweep: nominal run: tracking %.3f %%, settling %.2f s, path %.4f m, odometry %.4f m" % (
        nominal["wheel_rms_pct"], nominal["settle_s"], nominal["path_err_m"], nominal["odom_err_m"]))
    for k in CRIT:
        bad = [r for r in rows if r["v"][k] is False]
        if not bad:
            continue
        bad.sort(key=lambda r: -severity(k, r["m"]))
        say("sweep: worst cases for '%s' (%d failing):" % (k, len(bad)))
        for r in bad[:a.worst]:
            m = r["m"]
            say("  run %d: tracking %.2f %%, settle %.2f s, path %.3f m, odometry %.3f m / %.4f rad, "
                "faults 0x%x at %.3f s, fault %s, mass %.0f kg, grip x%.2f, motor dev %.0f %%, "
                "cmd %.0f Hz loss %.0f %%" % (
                    r["i"], m["wheel_rms_pct"], m["settle_s"], m["path_err_m"], m["odom_err_m"],
                    m["odom_err_rad"], int(m["fault_bits"]), m["fault_t"], r["kind"],
                    r["p"]["mass_total"], r["p"]["grip"], 100 * r["p"]["motor_dev"], r["p"]["rate"],
                    100 * r["p"]["loss"]))
            say("    " + command_line(a.sim, r["args"]))
    print("\n".join(lines))

    if a.out:
        os.makedirs(a.out, exist_ok=True)
        with open(os.path.join(a.out, "report.txt"), "w") as f:
            f.write("\n".join(lines) + "\n")
        keys_p = sorted({k for r in rows for k in r["p"]})
        keys_m = sorted(rows[0]["m"])
        with open(os.path.join(a.out, "results.csv"), "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["run"] + keys_p + keys_m + ["crit_" + k for k in CRIT] + ["ok", "wall_s", "command"])
            for r in rows:
                w.writerow([r["i"]] + [r["p"].get(k, "") for k in keys_p] + [r["m"][k] for k in keys_m]
                           + ["" if r["v"][k] is None else int(r["v"][k]) for k in CRIT]
                           + [int(r["ok"]), "%.3f" % r["wall"], command_line(a.sim, r["args"])])
        maps = [tuple(m.split(",")) for m in (a.map or ["rate,loss", "supply_noise,mass_total"])]
        plots(rows, a.out, maps)
        print("sweep: results in %s: report.txt, results.csv, distributions.png, pass_fail_map*.png"
              % a.out)
        if a.figdir:
            import shutil
            for name in sorted(os.listdir(a.out)):
                if name.endswith(".png"):
                    shutil.copy(os.path.join(a.out, name), os.path.join(a.figdir, "sweep_" + name))
            print("sweep: plots copied to %s/sweep_*.png" % a.figdir)
    if a.check and n_ok != len(rows):
        print("sweep: FAILED: %d of %d runs miss a criterion" % (len(rows) - n_ok, len(rows)))
        sys.exit(1)


main()
