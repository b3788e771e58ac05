#!/usr/bin/python3
"""The paper's turning-motion analysis (its Figures 7-10, Section IV),
reproduced from the firmware: runs, figures and docs/paper-reproduction.md.

  paper.py runs    --sim build/host/agv_sim --out out/paper
  paper.py figures --data out/paper --figdir docs/figures
  paper.py doc     --data out/paper --doc docs/paper-reproduction.md \
                   --speedloop build/speedloop/values.json
  paper.py all     --sim ... --out ... --figdir ... --doc ... --speedloop ...

Every number the doc shows in a table comes from here, computed from the
CSV logs (agv_sim --log) and the constants the program reports
(agv_sim --dump-params --json, once per preset). The doc is rendered from
docs/templates/paper-reproduction.md (sim_host/tools/docgen.py): the
prose is the template's, the tables fill its placeholders, and the
speed-loop comparison comes from the values file speedloop_report.py
writes. tests/paper/test_paper.py recomputes the tables independently and
checks the data against physics.

Uses Debian's python3-numpy and python3-matplotlib.
"""
import argparse
import json
import os
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, HERE)

# ---- the runs ---------------------------------------------------------------------

# agv_sim's in-process host sends ENABLE at t = 0.05 s and starts the
# scenario one command period (20 ms) later (sim_host/agv_sim/main.c); the
# analysis uses scenario time t - 0.07 s. tests/paper checks it against the
# logged commands.
SCENARIO_START_S = 0.07
WINDOW_S = (10.0, 20.0)       # the paper's turning sample (Fig 7-10)
SMOOTH_S = 0.2                # moving average for the claims and the bold curves
V0 = {"paper": 0.1, "default": 0.5}
NOISE_A = 0.05                # current-measurement noise of the extra default run

RUNS = []
for _preset in ("paper", "default"):
    for _turn in ("left", "right"):
        for _heading in ("fixed", "follow"):
            RUNS.append({"name": "%s_%s_%s" % (_preset, _turn, _heading), "preset": _preset,
                         "turn": _turn, "heading": _heading, "noise": 0.0})
RUNS.append({"name": "default_left_fixed_noise", "preset": "default", "turn": "left",
             "heading": "fixed", "noise": NOISE_A})
MAIN = {"paper": "paper_left_fixed", "default": "default_left_fixed"}


def run_args(run, sim, csv):
    args = [sim, "--scenario", "turning:%s,%s,v0=%g" % (run["turn"], run["heading"],
                                                        V0[run["preset"]]),
            "--preset", run["preset"], "--lockstep", "--log", csv]
    if run["preset"] == "paper":
        args.append("--jack-stand")
    if run["noise"] > 0.0:
        args += ["--current-noise", "%g" % run["noise"]]
    return args


def run_label(run):
    s = "%s, %s turn, heading %s" % (run["preset"], run["turn"],
                                     "fixed" if run["heading"] == "fixed" else "follows path")
    if run["noise"] > 0.0:
        s += ", %g A current noise" % run["noise"]
    return s


def short_label(run):
    s = "%s %s" % (run["turn"], run["heading"])
    if run["noise"] > 0.0:
        s += " +noise"
    return s


def do_runs(sim, out):
    os.makedirs(out, exist_ok=True)
    procs = []
    for run in RUNS:
        csv = os.path.join(out, run["name"] + ".csv")
        log = open(os.path.join(out, run["name"] + ".log"), "w")
        procs.append((run, subprocess.Popen(run_args(run, sim, csv), stdout=log,
                                            stderr=subprocess.STDOUT), log))
    bad = 0
    for run, p, log in procs:
        rc = p.wait()
        log.close()
        if rc != 0:
            print("paper: %s failed (exit %d), see %s.log" % (run["name"], rc, run["name"]))
            bad += 1
    if bad:
        sys.exit(1)
    print("paper: %d runs in %s" % (len(RUNS), out))


# ---- parameters, from the program ------------------------------------------------

def shortest_f32(x):
    """The shortest decimal that rounds to the same float32 as x: the
    literal of the C table for a dumped float parameter (0.0762000009 ->
    0.0762), so that the doc computes with the values as written."""
    return float(repr(np.float32(x)))


def dump_params(sim, preset):
    """agv_sim --dump-params --json for one preset: (params, plant) with
    params name -> dict(unit, value, desc) and plant name -> value."""
    args = [sim, "--dump-params", "--json"] + (["--preset", preset] if preset != "default"
                                                else [])
    try:
        out = subprocess.run(args, stdout=subprocess.PIPE, check=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError) as e:
        raise SystemExit("paper: %s failed (%s); build it with make" % (" ".join(args), e))
    d = json.loads(out)
    if d["preset"] != preset:
        raise SystemExit("paper: %s dumped preset %s" % (" ".join(args), d["preset"]))
    params = {p["name"]: {"unit": p["unit"], "value": shortest_f32(p["value"]),
                          "desc": p["description"]} for p in d["params"]}
    return params, d["plant"]


class Model:
    """The vehicle and controller constants one preset runs with."""

    def __init__(self, preset, params, plant):
        P = lambda k: params[k]["value"]  # noqa: E731
        self.preset = preset
        self.r = P("wheel_radius_m")
        self.a = P("half_wheelbase_m")
        self.b = P("half_track_m")
        self.m_b = P("body_mass_kg")
        self.m_w = P("wheel_mass_kg")
        self.mu = P("rolling_mu")
        self.kt = P("motor_kt_nm_a")
        self.res = P("motor_r_ohm")
        self.vs = P("supply_nominal_v")
        self.j_m = P("motor_j_kg_m2")
        self.wheel_limit = P("wheel_limit_rad_s")
        self.sign_speed = P("est_sign_speed_rad_s")
        self.variant = "paper" if P("est_variant") == 0 else "physical"
        self.g = plant["gravity_m_s2"]
        self.i_b = plant["body_yaw_inertia_kg_m2"]
        self.i_w = plant["wheel_inertia_kg_m2"]
        self.c = -(self.a + self.b)
        self.M = self.m_b + 4.0 * self.m_w
        self.I_z = self.i_b + 4.0 * self.m_w * (self.a ** 2 + self.b ** 2)
        self.J = self.j_m + self.i_w          # plant: rotor + gearbox + wheel
        self.A = np.array([[1, 1, self.c], [1, -1, self.c], [-1, -1, self.c], [-1, 1, self.c]],
                          dtype=float)
        # Eq 7 as printed (paper variant) or the per-wheel share (physical).
        self.f_s = self.mu * self.M * self.g * (1.0 if self.variant == "paper" else 0.25)
        self.roll_nm = self.mu * self.M * self.g / 4.0 * self.r  # plant rolling torque per wheel
        self.stall_nm = self.kt * self.vs / self.res


PRESETS = ("paper", "default")


def models(sim):
    """(params, plant, Model) per preset, from the program."""
    dumps = {p: dump_params(sim, p) for p in PRESETS}
    return ({p: dumps[p][0] for p in PRESETS}, {p: dumps[p][1] for p in PRESETS},
            {p: Model(p, *dumps[p]) for p in PRESETS})


# ---- analysis -----------------------------------------------------------------------

import docgen  # noqa: E402
from plot_run import load, moving_average, smooth_samples  # noqa: E402

SPEED_TIE_ABS = 0.005   # rad/s: 5 LSB of WHEEL_SPEED
TORQUE_TIE_ABS = 0.01   # N m: 1 LSB of WHEEL_TORQUE
TIE_REL = 0.02          # two peaks within 2 % of the larger count as a tie
FORCE_TIE_REL = 0.05    # RMS of F_X and F_Y within 5 %: tie
FTHETA_SMALL = 0.10     # F_theta/(a+b) RMS below 10 % of the largest force RMS
HALF_DIFF_S = 0.1       # central differences over +-0.1 s (the 0.2 s mean)


class Data:
    def __init__(self, run, csv, model):
        self.run = run
        self.m = model
        self.d = load(csv)
        self.ts = self.d["t"] - SCENARIO_START_S
        self.win = (self.ts >= WINDOW_S[0] - 1e-9) & (self.ts <= WINDOW_S[1] + 1e-9)
        n = smooth_samples(SMOOTH_S)
        self.s = {k: moving_average(self.d[k], n)
                  for k in ["tau1", "tau2", "tau3", "tau4", "fx", "fy", "mz"]}
        self.ground = run["preset"] != "paper"
        if self.ground:
            self._plant_forces()

    def col(self, k):
        return self.d[k][self.win]

    def _plant_forces(self):
        """The plant's true net force over the 0.2 s mean, from its velocity
        (impulse = momentum change): what the physical estimator reports
        (its traction torques leave the wheels' own J dW/dt out)."""
        d, m = self.d, self.m
        th = d["theta_true"]
        ct, st = np.cos(th), np.sin(th)
        vX = ct * d["vx_true"] - st * d["vy_true"]
        vY = st * d["vx_true"] + ct * d["vy_true"]
        h = int(round(HALF_DIFF_S / 0.01))

        def ddt(y):
            out = np.full_like(y, np.nan)
            out[h:-h] = (y[2 * h:] - y[:-2 * h]) / (2 * h * 0.01)
            return out
        aX, aY, dwz = ddt(vX), ddt(vY), ddt(d["wz_true"])
        self.ma = {"fx": m.M * aX, "fy": m.M * aY, "mz": m.I_z * dwz}
        # body-frame M a and the predicted traction torques (min-norm split)
        fbx = ct * self.ma["fx"] + st * self.ma["fy"]
        fby = -st * self.ma["fx"] + ct * self.ma["fy"]
        # tau = r A (A^T A)^-1 F_body, (A^T A)^-1 = diag(1/4, 1/4, 1/(4 c^2))
        self.tau_pred = [m.r / 4.0 * (m.A[i, 0] * fbx + m.A[i, 1] * fby +
                                      m.A[i, 2] * self.ma["mz"] / m.c ** 2)
                         for i in range(4)]


def rms(y):
    y = np.asarray(y, dtype=float)
    y = y[np.isfinite(y)]
    return float(np.sqrt(np.mean(y ** 2))) if y.size else float("nan")


def winners(values, largest, abs_tol):
    """Indices within tolerance of the best value (max if largest else min)."""
    v = np.asarray(values, dtype=float)
    best = v.max() if largest else v.min()
    tol = max(abs_tol, TIE_REL * abs(best))
    return [i for i in range(len(v)) if abs(v[i] - best) <= tol]


def verdict_cell(claimed, win, names):
    if win == [claimed]:
        return "holds"
    if claimed in win:
        return "tie: " + ", ".join(names[i] for i in win)
    return "fails: " + ", ".join(names[i] for i in win)


WHEELS = ["W1", "W2", "W3", "W4"]
CLAIMS = [
    ("speed_pos", "W1 highest positive (forward) wheel speed (Fig 8)"),
    ("speed_neg", "W3 highest negative (backward) wheel speed (Fig 8)"),
    ("torque_pos", "W4 highest developed torque (Fig 9)"),
    ("torque_neg", "W3 highest reversed developed torque (Fig 9)"),
    ("fx_largest", "F_X the largest force, estimator (Fig 10)"),
    ("ftheta_small", "F_theta very small, estimator (Fig 10)"),
    ("fx_largest_true", "F_X the largest force, true net force of the coupled plant"),
]


def fmt(x, d=3):
    return ("%%.%df" % d) % x


def claims(D):
    """claim id -> (cell, condition text) for one run."""
    W = [D.col("w%d" % i) for i in range(1, 5)]
    out = claims_speed(D, W)
    out.update(claims_torque(D, W))
    out.update(claims_force(D, W))
    return out


def claims_speed(D, W):
    """Fig 8: the fastest forward and backward wheel."""
    m, out = D.m, {}
    vx, vy = D.col("vx"), D.col("vy")
    cond_v = ("body vx %s..%s, vy %s..%s m/s: W1-W2 = 2vy/r = %s..%s, W1-W4 = 2vx/r = %s..%s rad/s"
              % (fmt(vx.min()), fmt(vx.max()), fmt(vy.min()), fmt(vy.max()),
                 fmt(2 * vy.min() / m.r, 2), fmt(2 * vy.max() / m.r, 2),
                 fmt(2 * vx.min() / m.r, 2), fmt(2 * vx.max() / m.r, 2)))
    wp = winners([w.max() for w in W], True, SPEED_TIE_ABS)
    wn = winners([w.min() for w in W], False, SPEED_TIE_ABS)
    out["speed_pos"] = (verdict_cell(0, wp, WHEELS), cond_v)
    out["speed_neg"] = (verdict_cell(2, wn, WHEELS), cond_v)
    return out


def claims_torque(D, W):
    """Fig 9: the highest and the most reversed developed torque."""
    m, out = D.m, {}
    T = [D.s["tau%d" % i][D.win] for i in range(1, 5)]
    tp = winners([t.max() for t in T], True, TORQUE_TIE_ABS)
    tn = winners([t.min() for t in T], False, TORQUE_TIE_ABS)
    if m.variant == "paper":
        pos_max = max((w[w > 0].max() for w in W if (w > 0).any()), default=0.0)
        neg_min = min((-w[w < 0].max() for w in W if (w < 0).any()), default=0.0)
        neg_max = max((-w[w < 0].min() for w in W if (w < 0).any()), default=0.0)
        pos_min = min((w[w > 0].min() for w in W if (w > 0).any()), default=0.0)
        mu_hi = m.m_w * (pos_max + neg_min) / (2.0 * m.M * m.g)
        mu_lo = m.m_w * (neg_max + pos_min) / (2.0 * m.M * m.g)
        cond_tp = ("mu = %.3f vs mu* = m_w (max W+ + min abs W-) / (2 (m_b + 4 m_w) g) = %.5f: %s"
                   % (m.mu, mu_hi, "friction dominates, the highest torque is f_s r - m_w r abs(W) "
                      "at the wheel spinning backward slowest" if m.mu > mu_hi else
                      "Eq 5 dominates, the highest torque is at the fastest forward wheel"))
        cond_tn = ("mu = %.3f vs mu* = m_w (max abs W- + min W+) / (2 (m_b + 4 m_w) g) = %.5f: %s"
                   % (m.mu, mu_lo, "friction dominates, the most reversed torque is at the wheel "
                      "spinning forward slowest" if m.mu > mu_lo else
                      "Eq 5 dominates, the most reversed torque is at the fastest backward wheel"))
    else:
        P = [tp_[D.win] for tp_ in D.tau_pred]
        pp = winners([np.nanmax(p) for p in P], True, TORQUE_TIE_ABS)
        pn = winners([np.nanmin(p) for p in P], False, TORQUE_TIE_ABS)
        base = ("plant: tau_i = (r/4) A_i [M a_x, M a_y, I_z dwz/c]_body (0.2 s mean) "
                "predicts ")
        cond_tp = base + "the highest at %s (%s N m)" % (
            ", ".join(WHEELS[i] for i in pp), fmt(max(np.nanmax(P[i]) for i in pp), 2))
        cond_tn = base + "the most reversed at %s (%s N m)" % (
            ", ".join(WHEELS[i] for i in pn), fmt(min(np.nanmin(P[i]) for i in pn), 2))
    out["torque_pos"] = (verdict_cell(3, tp, WHEELS) + " (%s N m)" %
                         ", ".join(fmt(T[i].max(), 2) for i in tp), cond_tp)
    out["torque_neg"] = (verdict_cell(2, tn, WHEELS) + " (%s N m)" %
                         ", ".join(fmt(T[i].min(), 2) for i in tn), cond_tn)
    return out


def claims_force(D, W):
    """Fig 10: F_X the largest force, F_theta small (estimator; plant truth)."""
    m, out = D.m, {}
    fx, fy, mz = (D.s[k][D.win] for k in ("fx", "fy", "mz"))
    r_x, r_y, r_t = rms(fx), rms(fy), rms(mz) / (m.a + m.b)
    fw = winners([r_x, r_y], True, 0.0) if abs(r_x - r_y) > FORCE_TIE_REL * max(r_x, r_y) \
        else [0, 1]
    if m.variant == "paper":
        th = D.col("theta")
        sg = np.sign(np.array(W))
        fb = -m.f_s * (m.A.T @ sg)
        fX = np.cos(th) * fb[0] - np.sin(th) * fb[1]
        fY = np.sin(th) * fb[0] + np.cos(th) * fb[1]
        cond_fx = ("friction part -f_s R(theta)^T A^T sgn(W), f_s = mu (m_b + 4 m_w) g = %.1f N: "
                   "RMS X %.1f N, Y %.1f N" % (m.f_s, rms(fX), rms(fY)))
        zero = np.mean(np.abs(sg.sum(axis=0)) == 0) * 100.0
        cond_ft = ("F_theta = c (m_w sum W - f_s sum sgn W): sum sgn W = 0 in %.0f %% of the "
                   "samples, RMS of c m_w sum W = %.2f N m"
                   % (zero, rms(m.c * m.m_w * np.sum(np.array(W), axis=0))))
    else:
        mx, my = (D.ma[k][D.win] for k in ("fx", "fy"))
        cond_fx = ("estimator = the net force M a; plant: RMS X %.2f N, Y %.2f N"
                   % (rms(mx), rms(my)))
        pt = D.ma["mz"][D.win]
        cond_ft = ("plant: I_z dwz/dt, RMS %.3f N m (I_z = %.2f kg m^2)" % (rms(pt), m.I_z))
    out["fx_largest"] = (verdict_cell(0, fw, ["F_X", "F_Y"]) +
                         " (RMS %.1f vs %.1f N)" % (r_x, r_y), cond_fx)
    ratio = r_t / max(r_x, r_y)
    out["ftheta_small"] = (("holds" if ratio < FTHETA_SMALL else "fails") +
                           " (%.1f %%)" % (100.0 * ratio), cond_ft)
    if D.ground:
        mx, my = D.ma["fx"][D.win], D.ma["fy"][D.win]
        t_x, t_y = rms(mx), rms(my)
        tw = winners([t_x, t_y], True, 0.0) if abs(t_x - t_y) > FORCE_TIE_REL * max(t_x, t_y) \
            else [0, 1]
        v0 = V0[D.run["preset"]]
        psi_dot = 2.0 * np.radians(45.0) / (WINDOW_S[1] - WINDOW_S[0])
        out["fx_largest_true"] = (verdict_cell(0, tw, ["F_X", "F_Y"]) +
                                  " (RMS %.2f vs %.2f N)" % (t_x, t_y),
                                  "centripetal: M v0 psi_dot peaks at %.2f N, normal to the path "
                                  "(mostly +-Y)" % (m.M * v0 * psi_dot))
    else:
        out["fx_largest_true"] = ("n/a", "jack stand: the body does not move")
    return out


STAT_SIGNALS = ([("w_ref%d" % i, "W%d reference" % i, "rad/s") for i in range(1, 5)] +
                [("w%d" % i, "W%d measured" % i, "rad/s") for i in range(1, 5)] +
                [("tau%d" % i, "tau_d W%d" % i, "N m") for i in range(1, 5)] +
                [("fx", "F_X estimator", "N"), ("fy", "F_Y estimator", "N"),
                 ("mz", "F_theta estimator", "N m"), ("x", "odometry X", "m"),
                 ("y", "odometry Y", "m")])
TRUE_SIGNALS = [("ma_fx", "F_X plant M a", "N"), ("ma_fy", "F_Y plant M a", "N"),
                ("ma_mz", "F_theta plant I_z dwz/dt", "N m"),
                ("x_true", "true X", "m"), ("y_true", "true Y", "m")]


def stat_series(D, key):
    if key.startswith("ma_"):
        return D.ma[key[3:]][D.win]
    return D.col(key)


def stats_cell(y):
    return "%.4g / %.4g / %.4g" % (np.nanmin(y), np.nanmax(y), rms(y))


def force_balance_rows(D):
    """1 s means of the estimator against the plant's impulse."""
    m, d, rows = D.m, D.d, []
    th = d["theta_true"]
    vX = np.cos(th) * d["vx_true"] - np.sin(th) * d["vy_true"]
    vY = np.sin(th) * d["vx_true"] + np.cos(th) * d["vy_true"]
    for t1 in np.arange(WINDOW_S[0], WINDOW_S[1], 1.0):
        i1 = int(np.argmin(np.abs(D.ts - t1)))
        i2 = int(np.argmin(np.abs(D.ts - (t1 + 1.0))))
        dt = d["t"][i2] - d["t"][i1]
        sl = slice(i1 + 1, i2 + 1)
        max_ = (m.M * (vX[i2] - vX[i1]) / dt, m.M * (vY[i2] - vY[i1]) / dt)
        est = (float(np.mean(d["fx"][sl])), float(np.mean(d["fy"][sl])))
        rows.append((t1, est, max_))
    return rows


# ---- figures ------------------------------------------------------------------------

def commanded_path(D):
    """Integral of the logged world command q (zero-order hold per row)."""
    d = D.d
    dt = np.diff(d["t"], prepend=0.0)
    world = d["cmd_world"] > 0
    return (np.cumsum(np.where(world, d["vx_cmd"], 0.0) * dt),
            np.cumsum(np.where(world, d["vy_cmd"], 0.0) * dt))


def figures(data, figdir):
    import matplotlib.pyplot as plt
    import plot_run as pr
    os.makedirs(figdir, exist_ok=True)
    written = []
    for preset in ("paper", "default"):
        D = data[MAIN[preset]]
        w = D.d[D.win]
        title = "%s preset, %s: " % (preset, short_label(D.run))
        sm = {k: D.s[k][D.win] for k in D.s}
        pre = preset + "_"
        written.append(pr.plot_path(D.d, w, figdir, pre, title, truth=D.ground,
                                    cmd_path=commanded_path(D), t_offset=SCENARIO_START_S))
        written.append(pr.plot_wheels(w, figdir, pre, title, t_offset=SCENARIO_START_S))
        written.append(pr.plot_torques(w, figdir, pre, title, t_offset=SCENARIO_START_S,
                                       smoothed=sm, smooth_s=SMOOTH_S))
        extra = None
        if D.ground:
            extra = [({k: D.ma[k][D.win] for k in D.ma},
                      "plant: true net force M a, I_z dwz/dt (0.2 s)",
                      {"color": "k", "lw": 1.2, "ls": "--"})]
        written.append(pr.plot_forces(w, figdir, pre, title, truth=D.ground,
                                      t_offset=SCENARIO_START_S, smoothed=sm, smooth_s=SMOOTH_S,
                                      extra=extra))
        # comparison of every run of the preset
        runs = [r for r in RUNS if r["preset"] == preset]
        fig, axes = plt.subplots(len(runs), 3, figsize=(13.5, 2.6 * len(runs) + 0.6),
                                 sharex=True, squeeze=False)
        for row, run in enumerate(runs):
            E = data[run["name"]]
            t = E.ts[E.win]
            ax = axes[row]
            for i in range(4):
                ax[0].plot(t, E.col("w%d" % (i + 1)), color=pr.COLORS[i], lw=1.4,
                           label="W%d" % (i + 1))
                ax[1].plot(t, E.s["tau%d" % (i + 1)][E.win], color=pr.COLORS[i], lw=1.4,
                           label="W%d" % (i + 1))
            ax[2].plot(t, E.s["fx"][E.win], color="tab:blue", lw=1.4, label="F_X [N]")
            ax[2].plot(t, E.s["fy"][E.win], color="tab:purple", lw=1.4, label="F_Y [N]")
            ax[2].plot(t, E.s["mz"][E.win], color="tab:gray", lw=1.4, ls="--",
                       label="F_theta [N m]")
            ax[0].set_ylabel("%s\nW [rad/s]" % short_label(run), fontsize=9)
            ax[1].set_ylabel("tau_d [N m]", fontsize=9)
            ax[2].set_ylabel("force [N], [N m]", fontsize=9)
            for a_ in ax:
                a_.grid(True, alpha=0.3)
                a_.tick_params(labelsize=8)
            if row == 0:
                ax[0].set_title("wheel speeds (measured)", fontsize=10)
                ax[1].set_title("developed torque (%.1f s mean)" % SMOOTH_S, fontsize=10)
                ax[2].set_title("estimator forces (%.1f s mean, world frame)" % SMOOTH_S,
                                fontsize=10)
                for a_ in ax:
                    a_.legend(fontsize=7, ncol=4 if a_ is not ax[2] else 1, loc="best")
        for a_ in axes[-1]:
            a_.set_xlabel("scenario time [s]")
        fig.suptitle("%s preset: every case, turning window %g-%g s" % (preset, *WINDOW_S),
                     fontsize=11)
        written.append(pr.save(fig, figdir, pre + "cases.png", rect=(0, 0, 1, 0.975)))
    for p in written:
        print(p)


# ---- the doc --------------------------------------------------------------------------

MODEL_PARAMS = "[model.md](model.md#parameters)"   # where the assumed values are argued
PARAM_ROWS = [
    # (params.h name, symbol, source for paper, source for default)
    ("wheel_radius_m", "r", "assumption (6-inch wheel; %s)" % MODEL_PARAMS, None),
    ("half_wheelbase_m", "a", "assumption (%s)" % MODEL_PARAMS, None),
    ("half_track_m", "b", "assumption (%s)" % MODEL_PARAMS, None),
    ("body_mass_kg", "m_b", "assumption (platform + nominal payload; %s)" % MODEL_PARAMS, None),
    ("wheel_mass_kg", "m_w", "assumption (%s)" % MODEL_PARAMS, None),
    ("rolling_mu", "mu", "assumption (rolling-resistance sense; %s)" % MODEL_PARAMS, None),
    ("motor_r_ohm", "R", "Table 1", "datasheet-derived: Vs / I_stall = 24/136.6"),
    ("motor_l_h", "L", "Table 1", "assumption (not on the datasheet)"),
    ("motor_kt_nm_a", "Kt", "Table 1 (K)", "datasheet-derived: T_stall / I_stall = 174.3/136.6"),
    ("motor_ke_v_s_rad", "Ke", "Table 1 (K)",
     "datasheet-derived: (Vs - R I_noload) / W_max"),
    ("motor_j_kg_m2", "J_m", "Table 1", "assumption (reflected rotor)"),
    ("motor_b_nm_s_rad", "b_m", "Table 1", "datasheet-derived: Kt I_noload / W_max"),
    ("supply_nominal_v", "Vs", "Table 1", "Table 1"),
    ("wheel_no_load_rad_s", "W_max", "Table 1 (datasheet row)", "Table 1 (datasheet row)"),
    ("pid_kp", "Kp", "textbook PID (%s)" % MODEL_PARAMS, "project speed controller"),
    ("pid_ki", "Ki", "textbook PID (%s)" % MODEL_PARAMS, "project speed controller"),
    ("pid_kd", "Kd", "textbook PID (%s)" % MODEL_PARAMS, "project speed controller"),
    ("pid_feedforward", "feed-forward", "textbook loop", "project speed controller"),
    ("wheel_limit_rad_s", "wheel limit", "below the Table 1 motor's 2.3976 rad/s at 24 V",
     "below W_max = 13.09 rad/s"),
    ("accel_x_m_s2", "ramp vx", "none", "project limit"),
    ("est_variant", "estimator", "the paper's Eq 4-8", "physical variant"),
    ("est_sign_speed_rad_s", "w_rest", "(unused by Eq 8's sgn)",
     "physical: below, a wheel is held by static friction"),
    ("est_observer_bw_rad_s", "observer", "(unused)", "physical: traction observer bandwidth"),
    ("est_adapt", "payload", "off", "physical: payload and friction estimated online"),
]
PLANT_ROWS = [
    ("body_yaw_inertia_kg_m2", "I_b", "kg m^2",
     "assumption: a 0.8 x 0.7 m plate, m_b (0.8^2 + 0.7^2) / 12 (%s)" % MODEL_PARAMS),
    ("wheel_inertia_kg_m2", "I_w", "kg m^2",
     "0.5 m_w r^2, a uniform disc (added to J_m in the plant)"),
    ("gravity_m_s2", "g", "m/s^2", "standard gravity"),
    ("traction_mu", "mu_t", "1", "plant assumption: grip along the roller axis"),
    ("slip_speed_m_s", "s0", "m/s", "plant assumption: slip scale of tanh(s/s0)"),
    ("rolling_sign_speed_rad_s", "w_s (plant)", "rad/s",
     "plant assumption: the rolling friction's smooth sign tanh(W/w_s)"),
    ("static_ratio", "s (plant)", "1",
     "plant assumption: break-away / Coulomb level of the rolling friction (1: pure Coulomb)"),
    ("stribeck_speed_rad_s", "W_s (plant)", "rad/s",
     "plant assumption: Stribeck speed (unused at s = 1)"),
]


def g4(x):
    return "%.6g" % x


def enum_text(p):
    """The value; for an enum also its meaning from the description
    ("0 none, 1 Eq 22, ...")."""
    v = p["value"]
    if p["unit"] == "enum":
        for part in p["desc"].split(", "):
            code, _, text = part.partition(" ")
            if code.isdigit() and int(code) == int(v):
                return "%d (%s)" % (v, text)
    return g4(v)


def section_params(params, plant):
    pp, pd = params["paper"], params["default"]
    out = ["| parameter | symbol | unit | `paper` preset | source | `default` preset | source |",
           "|---|---|---|---|---|---|---|"]
    for name, sym, src_p, src_d in PARAM_ROWS:
        out.append("| `%s` | %s | %s | %s | %s | %s | %s |" % (
            name, sym, pd[name]["unit"], enum_text(pp[name]), src_p, enum_text(pd[name]),
            src_d if src_d is not None else src_p))
    out.append("")
    out.append("Plant-only values (`sim_host/plant/params.c`; the default preset's floor has "
               "stiction, `sim_host/plant/friction.c`):")
    out.append("")
    out.append("| value | symbol | unit | `paper` preset | `default` preset | source |")
    out.append("|---|---|---|---|---|---|")
    for name, sym, unit, src in PLANT_ROWS:
        out.append("| `%s` | %s | %s | %s | %s | %s |" % (
            name, sym, unit, g4(plant["paper"][name]), g4(plant["default"][name]), src))
    return "\n".join(out)


def section_derived(M):
    p, d = M["paper"], M["default"]
    rows = [
        ("total mass M = m_b + 4 m_w", "kg", p.M, d.M),
        ("yaw inertia I_z = I_b + 4 m_w (a^2 + b^2)", "kg m^2", p.I_z, d.I_z),
        ("lever arm abs(c) = a + b", "m", -p.c, -d.c),
        ("motor stall torque Kt Vs / R (at the wheel)", "N m", p.stall_nm, d.stall_nm),
        ("rolling-resistance torque per wheel mu (M g / 4) r", "N m", p.roll_nm, d.roll_nm),
        ("estimator friction torque f_s r (Eq 7: paper whole weight, physical M g / 4)", "N m",
         p.f_s * p.r, d.f_s * d.r),
        ("plant wheel inertia J = J_m + I_w", "kg m^2", p.J, d.J),
        ("wheel-inertia mass equivalent 4 J / r^2", "kg", 4 * p.J / p.r ** 2,
         4 * d.J / d.r ** 2),
        ("estimator/true force ratio in translation 1 + 4 J / (M r^2)", "1",
         1 + 4 * p.J / (p.M * p.r ** 2), 1 + 4 * d.J / (d.M * d.r ** 2)),
    ]
    out = ["| quantity | unit | `paper` | `default` |", "|---|---|---|---|"]
    for name, unit, a, b in rows:
        out.append("| %s | %s | %s | %s |" % (name, unit, "%.4g" % a, "%.4g" % b))
    return "\n".join(out)


def section_runs():
    out = ["| run | case | command line |", "|---|---|---|"]
    for run in RUNS:
        args = run_args(run, "build/host/agv_sim", "out/paper/%s.csv" % run["name"])
        out.append("| `%s` | %s | `%s` |" % (run["name"], run_label(run), " ".join(args)))
    return "\n".join(out)


def section_claims(data):
    C = {r["name"]: claims(data[r["name"]]) for r in RUNS}
    out = ["Overview (cells: `holds`, `tie: ...` = the claimed wheel ties with others, "
           "`fails: ...` = who wins instead):", "",
           "| claim | " + " | ".join("`%s`" % r["name"] for r in RUNS) + " |",
           "|---|" + "---|" * len(RUNS)]
    for cid, text in CLAIMS:
        out.append("| %s | " % text + " | ".join(C[r["name"]][cid][0].split(" (")[0]
                                                 for r in RUNS) + " |")
    for cid, text in CLAIMS:
        out += ["", "**%s**" % text, "", "| run | verdict | what decides it (from the data) |",
                "|---|---|---|"]
        for r in RUNS:
            cell, cond = C[r["name"]][cid]
            out.append("| `%s` | %s | %s |" % (r["name"], cell, cond))
    return "\n".join(out)


def section_stats(data):
    out = []
    for preset in ("paper", "default"):
        runs = [r for r in RUNS if r["preset"] == preset]
        sigs = STAT_SIGNALS + (TRUE_SIGNALS if preset == "default" else [])
        out += ["", "`%s` preset, window %g-%g s (min / max / RMS of the 10 ms samples):"
                % (preset, *WINDOW_S), "",
                "| signal | unit | " + " | ".join("`%s`" % r["name"] for r in runs) + " |",
                "|---|---|" + "---|" * len(runs)]
        for key, label, unit in sigs:
            out.append("| %s (`%s`) | %s | " % (label, key, unit) +
                       " | ".join(stats_cell(stat_series(data[r["name"]], key)) for r in runs) +
                       " |")
    return "\n".join(out[1:])


def section_force_balance(data):
    out = []
    for r in RUNS:
        if r["preset"] != "default":
            continue
        out += ["", "`%s`:" % r["name"], "",
                "| window [s] | estimator mean F_X, F_Y [N] | plant M dv/dt [N] | "
                "estimator - plant [N] |",
                "|---|---|---|---|"]
        for t1, est, ma in force_balance_rows(data[r["name"]]):
            out.append("| %g-%g | %.2f, %.2f | %.2f, %.2f | %.2f, %.2f |" % (
                t1, t1 + 1, est[0], est[1], ma[0], ma[1], est[0] - ma[0], est[1] - ma[1]))
    return "\n".join(out[1:])


def doc_values(data, params, plant, M, speedloop_values):
    """The placeholders of docs/templates/paper-reproduction.md."""
    values = {"params": section_params(params, plant), "derived": section_derived(M),
              "runs": section_runs(), "claims": section_claims(data),
              "force_balance": section_force_balance(data), "stats": section_stats(data)}
    try:
        values.update(docgen.load_values(speedloop_values))
    except OSError as e:
        raise SystemExit("paper: %s (`make speedloop-report` writes it)" % e)
    return values


def write_doc(data, doc, sim, speedloop_values):
    params, plant, M = models(sim)
    values = doc_values(data, params, plant, M, speedloop_values)
    docgen.write(doc, docgen.page("paper-reproduction", values, "make paper"))


def load_all(datadir, sim):
    _, _, M = models(sim)
    return {r["name"]: Data(r, os.path.join(datadir, r["name"] + ".csv"), M[r["preset"]])
            for r in RUNS}


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=["runs", "figures", "doc", "all"])
    ap.add_argument("--sim", default=os.path.join("build", "host", "agv_sim"))
    ap.add_argument("--out", "--data", dest="data", default=os.path.join("out", "paper"))
    ap.add_argument("--figdir", default=os.path.join("docs", "figures"))
    ap.add_argument("--doc", default=os.path.join("docs", "paper-reproduction.md"))
    ap.add_argument("--speedloop", default=os.path.join("build", "speedloop", "values.json"),
                    help="values file of speedloop_report.py (the comparison section)")
    a = ap.parse_args()
    if a.what in ("runs", "all"):
        do_runs(a.sim, a.data)
    if a.what in ("figures", "doc", "all"):
        data = load_all(a.data, a.sim)
        if a.what in ("figures", "all"):
            figures(data, a.figdir)
        if a.what in ("doc", "all"):
            write_doc(data, a.doc, a.sim, a.speedloop)


if __name__ == "__main__":
    main()
