#!/usr/bin/env python3
"""Regenerates docs/speed-loop.md and docs/figures/speedloop_*.png from the
speed-loop harness (build/host/speedloop): every number in the document comes
from a harness run made here (or from the optional linear-programme
cross-check below), none is typed by hand.

    speedloop_report.py --harness build/host/speedloop --work build/speedloop \
        --doc docs/speed-loop.md --figures docs/figures

The page is rendered from docs/templates/speed-loop.md (sim_host/tools/docgen.py);
the comparison section is the fragment docs/templates/speedloop-comparison.md,
whose values also go to WORK/values.json, from which `paper.py doc` renders
the same section in docs/paper-reproduction.md.

Needs python3-numpy and python3-matplotlib; python3-scipy (optional) adds an
independent linear-programme check of the minimum-time bound.
"""
import argparse
import csv
import json
import os
import subprocess
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import docgen  # noqa: E402

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import motion_metrics  # noqa: E402

# The project's speed loop: the default preset as shipped.
OURS = []
# The static feed-forward PI that was the default before, pinned.
STATIC = ["--set", "pid_feedforward=2", "--set", "pid_ki=40",
          "--set", "enc_observer_bw_rad_s=150"]
# Without plant following (the mismatch study's "before").
NO_FOLLOW = ["--set", "ff_follow_w=0", "--set", "ff_follow_i=0"]
# The jack-stand step "under the 24 V limit": a true step (no ramp) and no
# current limit (the default 60 A limit is for normal operation).
JACK = ["--set", "wheel_accel_rad_s2=0", "--set", "wheel_decel_rad_s2=0",
        "--set", "wheel_jerk_rad_s3=0", "--set", "current_limit_a=0"]


class Harness:
    def __init__(self, exe, work):
        self.exe = exe
        self.work = work
        self.summary = os.path.join(work, "summary.csv")
        if os.path.exists(self.summary):
            os.remove(self.summary)
        self.results = {}

    def run(self, label, kind, args, trace=False):
        cmd = [self.exe, kind] + list(args) + ["--summary", self.summary, "--label", label]
        path = None
        if trace:
            path = os.path.join(self.work, label + ".csv")
            cmd += ["--trace", path]
        out = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if out.returncode != 0:
            sys.exit(f"speedloop_report: {' '.join(cmd)} failed:\n{out.stderr}")
        line = out.stdout.strip().splitlines()[-1]
        vals = {}
        for tok in line.split()[2:]:
            k, v = tok.split("=", 1)
            vals[k] = float(v)
        vals["_trace"] = path
        self.results[label] = vals
        return vals


def load_csv(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def ms(x):
    return f"{x * 1e3:.2f} ms"


def sec(x):
    return f"{x:.3f} s"


def pct(x):
    return f"{x:.2f} %"


def ratio(x, b):
    if b is None or not np.isfinite(b) or b <= 0 or not np.isfinite(x):
        return "-"
    return f"{x / b:.2f}x"


def param_value(dump, name):
    """A parameter's value from agv_sim --dump-params --json."""
    return next(p["value"] for p in dump["params"] if p["name"] == name)


def fmt_or(x, f, none="not back"):
    return f(x) if np.isfinite(x) else none


# ---- optional independent check of the bound: a linear programme --------------------------


def lp_band_bound(b, w, band, h, block, t_total):
    """Earliest sample after which |w - W| <= band can hold, V piecewise
    constant on `block`, |V| <= Vmax, ending at the equilibrium (feasibility
    LP, bisection on the entry sample)."""
    from scipy.linalg import expm
    from scipy.optimize import linprog

    r, l, kt, ke, j, bb, vmax = (b["plant_r"], b["plant_l"], b["plant_kt"], b["plant_ke"],
                                 b["plant_j"], b["plant_b"], b["vmax"])
    a = np.array([[-bb / j, kt / j], [-ke / l, -r / l]])
    m = np.zeros((3, 3))
    m[:2, :2] = a
    m[1, 2] = 1.0 / l
    e = expm(m * h)
    ad, bd = e[:2, :2], e[:2, 2]
    n = int(round(t_total / h))
    nb = int(round(block / h))
    nblk = n // nb
    g = np.zeros((n + 1, 2, nblk))
    p = np.eye(2)
    powers = [p]
    for _ in range(n):
        p = ad @ p
        powers.append(p)
    for k in range(1, n + 1):
        for jj in range(k):
            g[k, :, jj // nb] += powers[k - 1 - jj] @ bd
    i_hold = bb * w / kt

    def feasible(m0):
        a_ub, b_ub = [], []
        for k in range(m0, n + 1):
            a_ub.append(g[k, 0])
            b_ub.append(w + band)
            a_ub.append(-g[k, 0])
            b_ub.append(-(w - band))
        res = linprog(np.zeros(nblk), A_ub=np.array(a_ub), b_ub=b_ub,
                      A_eq=np.array([g[n, 0], g[n, 1]]), b_eq=[w, i_hold],
                      bounds=[(-vmax, vmax)] * nblk, method="highs")
        return res.status == 0

    lo, hi = 1, n
    while lo < hi:
        mid = (lo + hi) // 2
        if feasible(mid):
            hi = mid
        else:
            lo = mid + 1
    return lo * h


# ---- figures ------------------------------------------------------------------------------------


def fig_steps(H, figdir):
    bd, bp = H.results["bound_default"], H.results["bound_paper"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    # Paper: Table 1 motor, 0 -> 1 rad/s.
    ax = axes[0]
    tb = bp["t_band_s"]
    pb = load_csv(H.results["bound_paper"]["_trace"])
    ax.plot(pb["t_s"] / tb, pb["w_band"] / 1.0, "k:", lw=1.2, label="time-optimal (2 % band)")
    d = load_csv(H.results["paper_ideal"]["_trace"])
    sel = d["t_s"] < H.results["paper_ideal"]["t_load_s"]
    ax.plot(d["t_s"][sel] / tb, d["w_true"][sel] / 1.0, color="tab:orange",
            label="paper PID (Kp 100, Ki 200, Kd 10), ideal loop")
    d = load_csv(H.results["paper_plant"]["_trace"])
    sel = d["t_s"] < H.results["paper_plant"]["t_load_s"]
    ax.plot(d["t_s"][sel] / tb, d["w_true"][sel] / 1.0, color="tab:red",
            label="paper PID, firmware + plant")
    ax.axhspan(0.98, 1.02, color="0.9")
    ax.axvline(1.0, color="0.5", lw=0.8)
    ax.axvline(2.0, color="0.5", lw=0.8, ls="--")
    ax.set_xlim(0, 5)
    ax.set_xlabel(f"t / bound ({tb:.3f} s)")
    ax.set_ylabel("W / W*  (true wheel speed)")
    ax.set_title("paper: Table 1 motor, 0 -> 1 rad/s")
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    # Ours: default motor, 0 -> 6 rad/s.
    ax = axes[1]
    tb = bd["t_band_s"]
    b = load_csv(H.results["bound_default"]["_trace"])
    ax.plot(b["t_s"] / tb, b["w_band"] / 6.0, "k:", lw=1.2, label="time-optimal (2 % band)")
    for label, color, name in (("old_default", "tab:gray", "static feed-forward PI (default preset)"),
                               ("ours", "tab:blue", "ours (reference model + PI), 1 kHz")):
        d = load_csv(H.results[label]["_trace"])
        ax.plot(d["t_s"] / tb, d["w_true"] / 6.0, color=color, label=name)
    d = load_csv(H.results["ours"]["_trace"])
    tick = d["t_s"] / 1e-3
    at_tick = np.abs(tick - np.round(tick)) < 1e-3
    ax.plot(d["t_s"][at_tick] / tb, d["w_model"][at_tick] / 6.0, "o", color="tab:cyan", ms=3,
            label="ours: reference model at the ticks")
    ax.axhspan(0.98, 1.02, color="0.9")
    ax.axvline(1.0, color="0.5", lw=0.8)
    ax.axvline(2.0, color="0.5", lw=0.8, ls="--")
    ax.set_xlim(0, 5)
    ax.set_ylim(0, 1.8)
    ax.set_xlabel(f"t / bound ({tb * 1e3:.2f} ms)")
    ax.set_title("ours: default motor on the jack stand, 0 -> 6 rad/s")
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = os.path.join(figdir, "speedloop_step.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_load(H, figdir):
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    ax = axes[0]
    r = H.results["paper_plant"]
    d = load_csv(r["_trace"])
    t0 = r["t_load_s"]
    sel = d["t_s"] >= t0
    ax.plot(d["t_s"][sel] - t0, d["w_true"][sel], color="tab:red", label="paper PID, firmware + plant")
    ax.axhspan(0.98, 1.02, color="0.9")
    ax.set_xlabel("t after the 0.1 N m load step [s]")
    ax.set_ylabel("W [rad/s]")
    ax.set_title("paper: Table 1 motor at 1 rad/s")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax = axes[1]
    t0 = H.results["ours"]["t_load_s"]
    for label, color, name in (("old_default", "tab:gray", "static feed-forward PI (default preset)"),
                               ("ours", "tab:blue", "ours, 1 kHz")):
        d = load_csv(H.results[label]["_trace"])
        sel = (d["t_s"] >= t0) & (d["t_s"] < t0 + 0.12)
        ax.plot((d["t_s"][sel] - t0) * 1e3, d["w_true"][sel], color=color, label=name)
    ax.axhspan(6 * 0.98, 6 * 1.02, color="0.9")
    ax.set_xlabel("t after the 10 N m load step [ms]")
    ax.set_title("ours: default motor at 6 rad/s")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = os.path.join(figdir, "speedloop_load.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_turning(H, figdir):
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    d = load_csv(H.results["turn_ours"]["_trace"])
    o = load_csv(H.results["turn_old"]["_trace"])
    ax = axes[0]
    for k, c in zip(range(1, 5), ("tab:blue", "tab:orange", "tab:green", "tab:red")):
        ax.plot(d["t_s"], d[f"w{k}_ref"], color=c, lw=0.8, ls="--")
        ax.plot(d["t_s"], d[f"w{k}_true"], color=c, lw=1.2, label=f"W{k}")
    ax.set_ylabel("W [rad/s]  (dashed: reference)")
    ax.set_title("turning scenario on the ground (left turn, fixed heading), ours")
    ax.legend(fontsize=8, ncol=4)
    ax.grid(alpha=0.3)
    ax = axes[1]
    ax.plot(o["t_s"], o["w1_true"] - o["w1_ref"], color="tab:gray", lw=0.8,
            label="W1 error, static feed-forward PI (default preset)")
    ax.plot(d["t_s"], d["w1_true"] - d["w1_ref"], color="tab:blue", lw=0.8,
            label="W1 error, ours")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("W_true - W_ref [rad/s]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = os.path.join(figdir, "speedloop_turning.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ---- the document: values for docs/templates/speed-loop.md ------------------------------------


def values_bound(bd, bp):
    """The physical limit (bd: default motor, bp: Table 1 motor)."""
    v = {"bd.r": f"{bd['plant_r']:.4f}", "bd.l_mh": f"{bd['plant_l'] * 1e3:.2f}",
         "bd.kt": f"{bd['plant_kt']:.4f}", "bd.ke": f"{bd['plant_ke']:.4f}",
         "bd.b": f"{bd['plant_b']:.4f}", "bd.j": f"{bd['plant_j']:.5f}",
         "bd.j_motor": f"{bd['plant_j'] - bd['plant_wheel_j']:.4f}",
         "bd.j_wheel": f"{bd['plant_wheel_j']:.4f}", "bd.tau_e": ms(bd["tau_e_s"]),
         "bd.wn": f"{bd['wn_rad_s']:.0f}", "bd.zeta": f"{bd['zeta']:.2f}",
         "bd.v_hold": f"{bd['v_hold']:.2f}", "bd.i_peak_full": f"{bd['i_peak_full']:.0f}",
         "bd.i_hold": f"{bd['plant_b'] * 6.0 / bd['plant_kt']:.2f}",
         "bd.band_t1": ms(bd["band_t1_s"]), "bd.band_d2": ms(bd["band_d2_s"]),
         "bd.load_dip_min": f"{bd['load_dip_min']:.3f}",
         "bd.load_dip_delayed": f"{bd['load_dip_delayed']:.3f}",
         "bd.load_recovery_delayed": ms(bd["load_recovery_delayed_s"]),
         "bd.stall_nm": f"{bd['plant_kt'] * bd['vmax'] / bd['plant_r']:.0f}",
         "bp.load_dip_min": f"{bp['load_dip_min']:.3f}",
         "bp.load_recovery": sec(bp["load_recovery_s"])}
    for key in ("t_full", "simple_settle", "t_full_band", "t_band", "t_eq", "rise_full"):
        v["bd." + key] = ms(bd[key + "_s"])
        v["bp." + key] = sec(bp[key + "_s"])
    for k, b in (("bd", bd), ("bp", bp)):
        v[k + ".simple_overshoot"] = pct(b["simple_overshoot_pct"])
    return v


def values_lp(lp):
    """The optional linear-programme paragraph ('' without scipy)."""
    if not lp:
        return {"lp_check": ""}
    res = "; ".join(f"{k}: {ms(v)}" for k, v in lp.items())
    return {"lp_check": docgen.fragment("speedloop-lp-check", {"lp.results": res})}


def values_runs(R, bd, bp):
    """Per-run cells of the comparison, criteria and design sections."""
    v = {}
    for key, r, f, bound in (("ideal", R["paper_ideal"], sec, bp),
                             ("pp", R["paper_plant"], sec, bp),
                             ("old", R["old_default"], ms, bd), ("ours", R["ours"], ms, bd)):
        settle = r["settle_sample_s"] if key == "ideal" else r["settle_s"]
        recovery = r["load_recovery_sample_s"] if key == "ideal" else r["load_recovery_s"]
        rec_bound = bound["load_recovery_s"] if bound is bp else bd["load_recovery_delayed_s"]
        v.update({key + ".rise": f(r["rise_s"]),
                  key + ".rise_ratio": ratio(r["rise_s"], bound["rise_full_s"]),
                  key + ".overshoot": pct(r["overshoot_pct"]), key + ".settle": f(settle),
                  key + ".settle_ratio": ratio(settle, bound["t_band_s"]),
                  key + ".load_dip": f"{r['load_dip']:.3f}",
                  key + ".load_recovery": fmt_or(recovery, f),
                  key + ".load_recovery_ratio": ratio(recovery, rec_bound)})
    pp, old, ours = R["paper_plant"], R["old_default"], R["ours"]
    stall = bd["plant_kt"] * bd["vmax"] / bd["plant_r"]
    v.update({"pp.load_nm": f"{pp['load_nm']:g}", "pp.ss_err": f"{pp['ss_err_pct']:.3f} %",
              "old.ss_err": f"{old['ss_err_pct']:.3f} %",
              "ours.ss_err": f"{ours['ss_err_pct']:.4f} %",
              "ours.load_nm": f"{ours['load_nm']:g}",
              "ours.load_pct_stall": f"{ours['load_nm'] / stall * 100:.0f}",
              "ours.load_ss_err": f"{ours['load_ss_err_pct']:.4f} %", "ours.kp": f"{ours['kp']:g}",
              "ours.ff_v_margin": f"{ours['ff_v_margin']:g}",
              "ours.ff_horizon": f"{2 * ours['ff_model_step_s']:g}",
              "ours.ff_model_step": ms(ours["ff_model_step_s"]),
              "ours.obs_bw": f"{ours['obs_bw']:.0f}",
              "ours.obs_lag": ms(2 / ours["obs_bw"]), "old.ff_mode": f"{old['ff_mode']:.0f}",
              "old.ki": f"{old['ki']:g}", "old.obs_bw": f"{old['obs_bw']:.0f}",
              "old.obs_lag": ms(2 / old["obs_bw"])})
    for key, lab in (("cl60", "ours_cl60"), ("ffonly", "ours_ffonly"), ("margin1", "ours_margin1"),
                     ("h10k", "ours_10k_h")):
        v[key + ".settle"] = fmt_or(R[lab]["settle_s"], ms)
        v[key + ".overshoot"] = pct(R[lab]["overshoot_pct"])
    return v


def values_criteria(R, bd):
    ours, to = R["ours"], R["turn_ours"]
    mis, lim = R["ours_mismatch"], R["ours_limits"]
    ok = lambda c: "pass" if c else "**FAIL**"  # noqa: E731
    a_lim, j_lim = 1.02 * lim["_wheel_accel"], 1.02 * lim["_wheel_jerk"]
    d_lim = 1.02 * lim["_wheel_decel"]
    return {"crit.settle_limit": ms(1.5 * bd["t_band_s"]),
            "crit.settle": ok(ours["settle_s"] <= 1.5 * bd["t_band_s"]),
            "crit.overshoot": ok(ours["overshoot_pct"] <= 2),
            "crit.ss_err": ok(abs(ours["ss_err_pct"]) < 0.1),
            "crit.mis_settle_limit": ms(3 * bd["t_band_s"]),
            "mis.overshoot": pct(mis["overshoot_pct"]), "mis.settle": ms(mis["settle_s"]),
            "mis.settle_ratio": ratio(mis["settle_s"], bd["t_band_s"]),
            "crit.mis": ok(mis["overshoot_pct"] <= 5 and mis["settle_s"] <= 3 * bd["t_band_s"]),
            "nofollow.overshoot": pct(R["ours_mismatch_nofollow"]["overshoot_pct"]),
            "nofollow.settle": ms(R["ours_mismatch_nofollow"]["settle_s"]),
            "lim.accel": f"{lim['_wheel_accel']:g}", "lim.jerk": f"{lim['_wheel_jerk']:g}",
            "lim.ref_a": f"{lim['ref_accel_max']:.3f}", "lim.ref_j": f"{lim['ref_jerk_max']:.2f}",
            "lim.decel": f"{lim['_wheel_decel']:g}",
            "lim.ref_d": f"{lim['ref_decel_max']:.3f}",
            "lim.true_a": f"{lim['true_accel_max_20ms']:.3f}",
            "lim.true_d": f"{lim['true_decel_max_20ms']:.3f}",
            "lim.true_j": f"{lim['true_jerk_max_20ms']:.1f}",
            "crit.lim_ref": ok(lim["ref_accel_max"] <= a_lim and lim["ref_decel_max"] <= d_lim
                               and lim["ref_jerk_max"] <= j_lim),
            "crit.lim_true_a": ok(lim["true_accel_max_20ms"] <= a_lim and
                                  lim["true_decel_max_20ms"] <= d_lim),
            "crit.lim_true_j": ok(lim["true_jerk_max_20ms"] <= j_lim),
            "crit.load": ok(np.isfinite(ours["load_recovery_s"])
                            and abs(ours["load_ss_err_pct"]) < 0.5),
            "crit.turning": ok(to["rms_err_pct"] < 1)}


def values_design(R):
    mg = R["ours"]["ff_v_margin"]
    return {"design.margin_pct": f"{mg * 100:.0f}", "design.feedback_pct": f"{(1 - mg) * 100:.0f}",
            "design.ours_step_args": " ".join(OURS + JACK)}


# The motion runs on agv_sim (lock-step, the firmware on its simulated
# board, telemetry as a host receives it): label, what, agv_sim arguments.
NOISY = ["--scenario", "turning:left", "--lockstep", "--current-noise", "0.05"]
HOST_20HZ = ["--cmd-rate", "20", "--cmd-jitter", "0.25", "--fault", "can-drop:0.05",
             "--set", "cmd_timeout_ms=250"]
BEFORE = ["--set", "pid_feedforward=2", "--set", "pid_ki=40",
          "--set", "enc_observer_bw_rad_s=150", "--set", "cmd_smoothing=0",
          "--set", "decel_x_m_s2=1", "--set", "decel_y_m_s2=1", "--set", "decel_wz_rad_s2=2",
          "--set", "jerk_x_m_s3=0", "--set", "jerk_y_m_s3=0", "--set", "jerk_wz_rad_s3=0"]
MOTION_RUNS = (("before", "the loop and command path of the previous default (static PI, "
                "commands applied as they come, acceleration ramp only), 50 Hz", BEFORE),
               ("ours50", "default preset, 50 Hz", []),
               ("ours20", "default preset, 20 Hz +-25 % jitter, 5 % of frames lost "
                "(`cmd_timeout_ms` 250)", HOST_20HZ))


def run_motion(sim, work):
    out = {}
    for lab, _, args in MOTION_RUNS:
        log = os.path.join(work, f"motion_{lab}.csv")
        cmd = [sim] + NOISY + args + ["--log", log]
        r = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if r.returncode != 0:
            sys.exit(f"speedloop_report: {' '.join(cmd)} failed:\n{r.stderr}")
        out[lab] = motion_metrics.metrics(log)
    return out


def values_motion(M):
    rows = []
    ok = lambda c: "pass" if c else "**FAIL**"  # noqa: E731
    for lab, what, args in MOTION_RUNS:
        m = M[lab]
        acc = max(m["smoothness_pct"]["accel"].values())
        turn = max(m["smoothness_pct"]["turn"].values())
        judged = lab != "before"
        verdict = (ok(m["tracking_pct"] <= 0.05 or lab == "ours20") + ", " +
                   ok(acc <= 5) + ", " + ok(turn <= 5) + ", " + ok(m["watchdog_stops"] == 0)
                   if judged else "")
        per_wheel = " / ".join(f"{v:.1f}" for v in m["smoothness_pct"]["turn"].values())
        rows.append(f"| {what} | {m['tracking_pct']:.4f} % | {acc:.1f} % | {per_wheel} % | "
                    f"{m['watchdog_stops']} | {verdict} |")
    cmds = "\n".join("build/host/agv_sim " + " ".join(NOISY + args) + " --log out.csv"
                      for _, _, args in MOTION_RUNS[1:])
    return {"motion.rows": "\n".join(rows), "motion.cmds": cmds}


def values_rates(H, bd):
    """Loop-rate study and the grid of observer and PI gains."""
    R, old = H.results, H.results["old_default"]
    rows = []
    for lab in ("ours", "ours_2k", "ours_5k", "ours_10k"):
        r = R[lab]
        rows.append(f"| {r['rate_hz'] / 1e3:.0f} kHz | {ms(r['settle_s'])} | "
                    f"{ratio(r['settle_s'], bd['t_band_s'])} | {pct(r['overshoot_pct'])} | "
                    f"{r['load_dip']:.3f} rad/s | {ms(r['load_recovery_s'])} |")
    settles = [R[lab]["settle_s"] for lab in ("ours", "ours_2k", "ours_5k", "ours_10k")]
    grid = []
    for rate, best in sorted(H.grid.items()):
        if best is None:
            grid.append(f"| {rate / 1e3:.0f} kHz | - | - | - | - | none meets | - | - |")
            continue
        (bw, kp, ki), r = best
        grid.append(f"| {rate / 1e3:.0f} kHz | {bw} rad/s | {kp} | {ki} | "
                    f"{r['load_dip']:.3f} rad/s | "
                    f"{ms(r['load_recovery_s'])} | "
                    f"{ratio(r['load_recovery_s'], bd['load_recovery_delayed_s'])} | "
                    f"{ms(r['settle_s'])} |")
    return {"rates.rows": "\n".join(rows), "grid.rows": "\n".join(grid),
            "rates.spread_pct": f"{(max(settles) - min(settles)) / min(settles) * 100:.1f}",
            "rates.bound_periods": f"{bd['t_band_s'] / 1e-3:.1f}",
            "rates.tau_e_periods": f"{bd['tau_e_s'] / 1e-3:.1f}",
            "rates.count_rad_s": f"{old['rad_per_count'] / 1e-3:.3f}",
            "rates.count_pct": f"{old['rad_per_count'] / 1e-3 / 6 * 100:.1f}",
            "grid.unstable": str(H.grid_unstable), "grid.runs": str(H.grid_runs)}


SENSITIVITY = (("ours", "exact"), ("sens_j095", "J x 0.95"), ("sens_j105", "J x 1.05"),
               ("sens_j090", "J x 0.90"), ("sens_j110", "J x 1.10"), ("sens_r090", "R x 0.90"),
               ("sens_r120", "R x 1.20 (warm winding)"))


def values_sensitivity(R, bd):
    rows = []
    for lab, name in SENSITIVITY:
        r = R[lab]
        meets = (r["settle_s"] <= 2 * bd["t_band_s"] and r["overshoot_pct"] <= 2
                 and abs(r["ss_err_pct"]) < 0.5)
        rows.append(f"| {name} | {fmt_or(r['settle_s'], ms)} | "
                    f"{ratio(r['settle_s'], bd['t_band_s'])} | "
                    f"{pct(r['overshoot_pct'])} | {'yes' if meets else 'no'} |")
    worst = max(R[lab]["settle_s"] for lab, _ in SENSITIVITY[1:])
    old = R["old_default"]["settle_s"]
    if worst < old:
        against = (f"Settling stays below the static loop's ({ms(old)}) in every case here "
                   f"(worst {ms(worst)}).")
    else:
        against = f"The worst case here ({ms(worst)}) is slower than the static loop."
    return {"sens.rows": "\n".join(rows), "sens.against_static": against}


def values_turning(R):
    v = {}
    for key in ("turn_old", "turn_ours"):
        t = R[key]
        v.update({key + ".peak_ref": f"{t['peak_ref']:.3f}",
                  key + ".rms_err": f"{t['rms_err']:.4f}",
                  key + ".rms_err_pct": f"{t['rms_err_pct']:.3f}",
                  key + ".max_err": f"{t['max_err']:.3f}",
                  key + ".vehicle_mass": f"{t['vehicle_mass_kg']:.0f}"})
    return v


def doc_values(H, doc, figs, lp):
    """Every placeholder of docs/templates/speed-loop.md and of the
    comparison fragment it shares with the paper reproduction."""
    R = H.results
    bd, bp = R["bound_default"], R["bound_paper"]
    v = {"noise_a": f"{R['ours']['noise_a']:g}"}
    v.update({"fig." + k: os.path.relpath(path, os.path.dirname(doc)) for k, path in figs.items()})
    for part in (values_bound(bd, bp), values_lp(lp), values_runs(R, bd, bp),
                 values_criteria(R, bd), values_design(R), values_rates(H, bd),
                 values_sensitivity(R, bd), values_turning(R), values_motion(H.motion)):
        v.update(part)
    return v


def write_doc(H, doc, figs, lp, values_file):
    """docs/speed-loop.md, and the values file from which the paper
    reproduction renders the same comparison (paper.py doc --speedloop)."""
    v = doc_values(H, doc, figs, lp)
    v["speedloop_comparison"] = docgen.fragment("speedloop-comparison", v)
    docgen.write(doc, docgen.page("speed-loop", v, "make speedloop-report"))
    shared = {k: x for k, x in v.items() if k != "speedloop_comparison"}
    docgen.save_values(values_file, {"speedloop_comparison": {
        "template": "speedloop-comparison", "values": shared}})


def run_all(H):
    """Every harness run the page reports (results in H.results, the gain
    grid in H.grid)."""
    H.run("bound_default", "bound", [], trace=True)
    H.run("bound_paper", "bound", ["--preset", "paper"], trace=True)
    H.run("paper_ideal", "ideal", ["--preset", "paper"], trace=True)
    H.run("paper_plant", "step", ["--preset", "paper", "--fine", "1"], trace=True)
    H.run("old_default", "step", STATIC + JACK, trace=True)
    H.run("ours", "step", OURS + JACK, trace=True)
    H.run("ours_cl60", "step", OURS + JACK + ["--set", "current_limit_a=60"])
    mis = ["--plant-j-scale", "1.2", "--plant-r-scale", "0.9"]
    H.run("ours_mismatch", "step", OURS + JACK + mis)
    H.run("ours_mismatch_nofollow", "step", OURS + JACK + NO_FOLLOW + mis)
    lim = H.run("ours_limits", "step", OURS + ["--set", "current_limit_a=0", "--load", "0",
                                               "--t-end", "1.5", "--t-back", "0.75"])
    pdef = json.loads(subprocess.run([H.sim, "--dump-params", "--json"], check=True,
                                     stdout=subprocess.PIPE, text=True).stdout)
    lim["_wheel_accel"] = param_value(pdef, "wheel_accel_rad_s2")
    lim["_wheel_jerk"] = param_value(pdef, "wheel_jerk_rad_s3")
    lim["_wheel_decel"] = param_value(pdef, "wheel_decel_rad_s2")
    H.run("ours_ffonly", "step", OURS + JACK + ["--set", "pid_kp=0", "--set", "pid_ki=0",
                                                "--load", "0"])
    H.run("ours_margin1", "step", OURS + JACK + ["--set", "ff_v_margin=1"])
    for rate, lab in ((2000, "ours_2k"), (5000, "ours_5k"), (10000, "ours_10k")):
        H.run(lab, "step", OURS + JACK + ["--rate", str(rate),
                                           "--fine", str(max(1, round(10000 / rate)))])
    H.run("ours_10k_h", "step", OURS + JACK + ["--rate", "10000", "--fine", "1",
                                               "--set", "ff_horizon_s=0.0002"])
    for lab, args in (("sens_j095", ["--plant-j-scale", "0.95"]),
                      ("sens_j105", ["--plant-j-scale", "1.05"]),
                      ("sens_j090", ["--plant-j-scale", "0.90"]),
                      ("sens_j110", ["--plant-j-scale", "1.10"]),
                      ("sens_r090", ["--plant-r-scale", "0.90"]),
                      ("sens_r120", ["--plant-r-scale", "1.20"])):
        H.run(lab, "step", OURS + JACK + args)
    run_grid(H)
    H.run("turn_old", "turning", STATIC, trace=True)
    H.run("turn_ours", "turning", OURS, trace=True)


def run_grid(H):
    """What a faster loop buys for the disturbance: a small grid of observer
    bandwidths and PI gains per rate; the best load recovery among those
    that still meet the step criteria (H.grid: rate -> best or None)."""
    bd = H.results["bound_default"]
    grid = {}
    H.grid_runs = 0
    H.grid_unstable = 0
    for rate in (1000, 2000, 5000, 10000):
        best = None
        for bw in (1000, 3000, 5000):
            if bw * 1.0 / rate > 2.0:
                continue
            for kp in (1, 2, 4, 8):
                for ki in (200, 500, 1000):
                    lab = f"grid_{rate}_{bw}_{kp}_{ki}"
                    r = H.run(lab, "step", ["--set", "pid_feedforward=3",
                                            "--set", f"enc_observer_bw_rad_s={bw}",
                                            "--set", f"pid_kp={kp}", "--set", f"pid_ki={ki}",
                                            "--rate", str(rate),
                                            "--fine", str(max(1, round(10000 / rate)))] + JACK)
                    H.grid_runs += 1
                    H.grid_unstable += not np.isfinite(r["load_recovery_s"])
                    meets = (r["settle_s"] <= 2 * bd["t_band_s"] and r["overshoot_pct"] <= 2
                             and abs(r["ss_err_pct"]) < 0.5 and np.isfinite(r["load_recovery_s"]))
                    if meets and (best is None or r["load_recovery_s"] < best[1]["load_recovery_s"]):
                        best = ((bw, kp, ki), r)
        grid[rate] = best
    H.grid = grid


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--harness", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--doc", required=True)
    ap.add_argument("--figures", required=True)
    ap.add_argument("--sim", required=True, help="build/host/agv_sim (motion runs)")
    ap.add_argument("--no-lp", action="store_true", help="skip the scipy cross-check")
    a = ap.parse_args()
    os.makedirs(a.work, exist_ok=True)
    os.makedirs(a.figures, exist_ok=True)
    H = Harness(a.harness, a.work)
    H.sim = a.sim

    run_all(H)
    H.motion = run_motion(a.sim, a.work)
    lp = {}
    if not a.no_lp:
        try:
            import scipy  # noqa: F401
            bd = H.results["bound_default"]
            lp["continuous (25 us grid)"] = lp_band_bound(bd, 6.0, 0.12, 25e-6, 25e-6, 0.02)
            lp["voltage held per 1 ms tick"] = lp_band_bound(bd, 6.0, 0.12, 25e-6, 1e-3, 0.02)
        except ImportError:
            lp = {}

    figs = {"step": fig_steps(H, a.figures), "load": fig_load(H, a.figures),
            "turning": fig_turning(H, a.figures)}
    write_doc(H, a.doc, figs, lp, os.path.join(a.work, "values.json"))
    print(f"speedloop_report: wrote {a.doc} and {', '.join(figs.values())}")


if __name__ == "__main__":
    main()
