#!/usr/bin/python3
"""Checks of the paper reproduction (docs/paper-reproduction.md).

  test_paper.py --data out/paper --doc docs/paper-reproduction.md [--figdir docs/figures]

The logs come from `make paper` (sim_host/tools/paper.py runs). This file
does not import paper.py: it has its own scenario formula, kinematics,
claim rules and statistics, written from docs/model.md and the rules the
doc states, and checks
  - the logged data against independent truth (the scenario formula, the
    kinematics from r, a, b, the Jacobian transpose, the plant's momentum),
  - the doc's generated tables against what it recomputes from the logs,
  - that each check rejects a deliberately wrong model (negative controls).
Prints one line per check and closes with 'paper: N passed, M failed'.
"""
import argparse
import math
import os
import re
import sys

import numpy as np

# ---- the specification (docs/model.md, Parameters; params.h where said) -----------
R_W = 0.0762           # wheel radius [m]
A_HALF = 0.30          # half wheelbase [m]
B_HALF = 0.25          # half track [m]
M_B = 100.0            # body mass [kg]
M_W = 2.0              # wheel mass [kg]
MU = 0.05              # rolling-resistance coefficient
G = 9.81
I_B = 9.417            # body yaw inertia [kg m^2]
I_W = 0.5 * M_W * R_W ** 2
J_MOTOR = {"paper": 0.01, "default": 0.0576}   # Table 1 J; assumed reflected rotor
WHEEL_LIMIT = {"paper": 2.3, "default": 12.5}  # params.h wheel_limit_rad_s
V0 = {"paper": 0.1, "default": 0.5}
PSI_F = math.radians(45.0)
START_S = 0.07         # agv_sim enables at 0.05 s, scenario one 20 ms command later
CMD_PERIOD_S = 0.02
WIN = (10.0, 20.0)

M_TOT = M_B + 4 * M_W
I_Z = I_B + 4 * M_W * (A_HALF ** 2 + B_HALF ** 2)
C_ROT = -(A_HALF + B_HALF)

# telemetry resolutions (docs/agv_can.dbc)
LSB_CMD = 0.001        # TWIST_CMD m/s, rad/s
LSB_W = 0.001          # WHEEL_REF / WHEEL_SPEED rad/s
LSB_TAU = 0.01         # WHEEL_TORQUE N m
LSB_F = 0.1            # BODY_FORCE N, N m
LSB_TH = 0.0001        # ODOM_POSE theta rad

RUNS = []
for preset in ("paper", "default"):
    for turn in ("left", "right"):
        for heading in ("fixed", "follow"):
            RUNS.append(("%s_%s_%s" % (preset, turn, heading), preset, turn, heading, 0.0))
RUNS.append(("default_left_fixed_noise", "default", "left", "fixed", 0.05))

# ---- harness -------------------------------------------------------------------------
RESULTS = []


def check(name, ok, detail=""):
    RESULTS.append(bool(ok))
    print("%s %s%s" % ("PASS" if ok else "FAIL", name, (": " + detail) if detail else ""))


def a_matrix(r=R_W, c=C_ROT):
    """(1/r) A, A rows [1 1 c] [1 -1 c] [-1 -1 c] [-1 1 c] (docs/model.md, Eq 1)."""
    return np.array([[1, 1, c], [1, -1, c], [-1, -1, c], [-1, 1, c]], dtype=float) / r


def rot(th):
    """R(theta) of Eq 3 as an array of shape (..., 3, 3)."""
    c, s = np.cos(th), np.sin(th)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, s, z], -1), np.stack([-s, c, z], -1),
                     np.stack([z, z, o], -1)], -2)


def scenario(ts, v0, psi_f, follow):
    """World command q(ts) of the turning scenario (docs/model.md, Turning scenario)."""
    ts = np.asarray(ts, dtype=float)
    v = np.where(ts < 2.0, v0 * (1 - np.cos(np.pi * ts / 2.0)) / 2.0, v0)
    v = np.where(ts <= 0.0, 0.0, v)
    u = np.clip((ts - 10.0) / 10.0, 0.0, 1.0)
    psi = psi_f * (u - np.sin(2 * np.pi * u) / (2 * np.pi))
    turning = (ts >= 10.0) & (ts <= 20.0)
    psid = np.where(turning, psi_f * (1 - np.cos(2 * np.pi * u)) / 10.0, 0.0)
    return v * np.cos(psi), v * np.sin(psi), psid if follow else np.zeros_like(ts)


class Run:
    def __init__(self, spec, datadir):
        self.name, self.preset, self.turn, self.heading, self.noise = spec
        self.d = np.genfromtxt(os.path.join(datadir, self.name + ".csv"), delimiter=",",
                               names=True)
        self.t = self.d["t"]
        self.ts = self.t - START_S
        self.win = (self.ts >= WIN[0] - 1e-9) & (self.ts <= WIN[1] + 1e-9)
        self.J = J_MOTOR[self.preset] + I_W
        self.ground = self.preset == "default"

    def w(self, k):
        return self.d[k][self.win]

    def arr(self, fmt_, n=4):
        return np.array([self.d[fmt_ % (i + 1)] for i in range(n)])


def mean21(y):
    """Centred 21-sample (0.2 s) mean, the doc's smoothing."""
    k = np.ones(21)
    return np.convolve(y, k, "same") / np.convolve(np.ones_like(y), k, "same")


def ddt_02(run, y):
    """(y[k+10] - y[k-10]) / (t[k+10] - t[k-10]): the mean slope over 0.2 s."""
    out = np.full(len(y), np.nan)
    out[10:-10] = (y[20:] - y[:-20]) / (run.t[20:] - run.t[:-20])
    return out


def world_vel(run):
    th = run.d["theta_true"]
    vx, vy = run.d["vx_true"], run.d["vy_true"]
    return np.cos(th) * vx - np.sin(th) * vy, np.sin(th) * vx + np.cos(th) * vy


# ---- 1. the commands are the scenario -------------------------------------------------
def cmd_error(run, start):
    """The logger sees a command when the node receives it, the tick after
    the host sent it: a row at time t shows the last command sent before t."""
    m = (run.t >= start + CMD_PERIOD_S - 1e-9) & (run.t <= start + 30.0 + 1e-9)
    t = run.t[m]
    t_send = start + CMD_PERIOD_S * (np.ceil((t - start) / CMD_PERIOD_S - 1e-6) - 1.0)
    sign = 1.0 if run.turn == "left" else -1.0
    q = scenario(t_send - start, V0[run.preset], sign * PSI_F, run.heading == "follow")
    err = max(np.max(np.abs(run.d[k][m] - q[i])) for i, k in
              enumerate(("vx_cmd", "vy_cmd", "wz_cmd")))
    return err, bool(np.all(run.d["cmd_world"][m] == 1))


def test_commands(runs):
    # TWIST_CMD rounds to the nearest mm/s: half an LSB, plus float rounding.
    tol = LSB_CMD / 2 + 1e-6
    for run in runs:
        err, world = cmd_error(run, START_S)
        others = [cmd_error(run, s)[0] for s in (START_S - 0.04, START_S - 0.02,
                                                  START_S + 0.02, START_S + 0.04)]
        check("commands %s = scenario (start %.2f s)" % (run.name, START_S),
              err <= tol and world and min(others) > tol,
              "max error %.2g (tol %.2g), world frame %s, other start times >= %.2g"
              % (err, tol, world, min(others)))


# ---- 2. wheel references = (1/r) A R(theta) q -------------------------------------------
def ik_excess(run, A):
    """Largest distance of the logged W_ref outside the candidate hull.

    Telemetry skew: WHEEL_REF leaves at ms 1 of each 10 ms cycle, ODOM_POSE
    at ms 8, the command arrives every 20 ms, and the default preset's ramp
    moves the twist reference between the old and the new target within
    a few ticks. So W_ref at row k was computed from one of the commands
    logged at rows k-2..k with one of the headings logged at rows k-2..k,
    or a point between them (IK is linear); each candidate goes through the
    firmware's ratio-keeping saturation at the wheel limit."""
    d = run.d
    m = np.where((run.ts >= 0.1) & (run.ts <= 29.9))[0]
    q = np.array([d["vx_cmd"], d["vy_cmd"], d["wz_cmd"]]).T
    th = d["theta"]
    cands = []
    for dq in (0, 1, 2):
        for dth in (0, 1, 2):
            W = np.einsum("ij,njk,nk->ni", A, rot(th[m - dth]), q[m - dq])
            big = np.max(np.abs(W), axis=1)
            lim = WHEEL_LIMIT[run.preset]
            scale = np.where(big > lim, lim / np.maximum(big, lim), 1.0)
            cands.append(W * scale[:, None])
    cands = np.array(cands)
    lo, hi = cands.min(axis=0), cands.max(axis=0)
    ref = run.arr("w_ref%d").T[m]
    return float(np.max(np.maximum(lo - ref, ref - hi))), len(m)


def test_ik(runs):
    # Tolerance: half an LSB of WHEEL_REF, half an LSB of the logged theta
    # times |dW/dtheta| <= (|vx| + |vy|)/r <= 9.3 rad/s per rad (0.0005),
    # and float arithmetic: 0.0015 rad/s.
    tol = 0.0015
    for run in runs:
        ex, n = ik_excess(run, a_matrix())
        check("W_ref %s = (1/r) A R(theta) q" % run.name, ex <= tol,
              "%d rows, largest excess %.2g rad/s (tol %.2g)" % (n, ex, tol))
    # negative controls: the printed coefficient l sin(pi/4 - alpha) = (a+b)/sqrt(2),
    # and Eq 1 without 1/r, must be rejected.
    for run in runs:
        if run.heading == "follow" and run.noise == 0.0:
            ex, _ = ik_excess(run, a_matrix(c=C_ROT / math.sqrt(2)))
            check("W_ref %s rejects the printed c = l sin(pi/4 - alpha)" % run.name, ex > tol,
                  "excess %.3g rad/s" % ex)
    ex, _ = ik_excess(runs[0], a_matrix(r=1.0))
    check("W_ref %s rejects Eq 1 without 1/r" % runs[0].name, ex > tol, "excess %.3g" % ex)


# ---- 3. forces = (1/r) J(theta)^T tau ------------------------------------------------------
def jt_forces(run, A, transpose=True):
    tau = run.arr("tau%d")
    fb = A.T @ tau                       # body frame (1/r) A^T tau
    th = run.d["theta"]
    s = 1.0 if transpose else -1.0       # R^T (right) or R (wrong)
    fx = np.cos(th) * fb[0] - s * np.sin(th) * fb[1]
    fy = s * np.sin(th) * fb[0] + np.cos(th) * fb[1]
    return np.array([fx, fy, fb[2]])


def jt_rowcheck(run, A, transpose=True):
    """Rows where no torque changed by more than one LSB from the row before
    and to the row after, and no wheel is within 0.05 rad/s of zero speed.
    The force pulses of the default preset are shorter than the 4 ms
    between the WHEEL_TORQUE frame (ms 3 of each 10 ms cycle) and the
    BODY_FORCE frame (ms 7), and a wheel dithering around zero flips the
    paper estimator's sgn() within milliseconds, so only such rows can be
    compared one by one."""
    F = jt_forces(run, A, transpose)
    L = np.array([run.d["fx"], run.d["fy"], run.d["mz"]])
    tau = run.arr("tau%d")
    dt = np.max(np.abs(np.diff(tau, axis=1)), axis=0)
    quiet = np.zeros(len(run.t), dtype=bool)
    quiet[1:-1] = (dt[:-1] <= LSB_TAU + 1e-9) & (dt[1:] <= LSB_TAU + 1e-9)
    slow = np.min(np.abs(run.arr("w%d")), axis=0) < 0.05
    quiet &= ~(slow | np.roll(slow, 1) | np.roll(slow, -1))
    quiet &= (run.ts >= 0.1) & (run.ts <= 29.9)
    # Bound: half an LSB of the force, the torques' rounding (half an LSB)
    # plus their change up to the force frame (< 2 LSB: one logged LSB and
    # two roundings), each through (1/r) sum |A_ij|; the heading's change
    # between the frames rotates F_X, F_Y by |F| dtheta.
    dth = np.abs(np.diff(run.d["theta"], append=run.d["theta"][-1])) + LSB_TH
    tol_xy = LSB_F / 2 + 4 / R_W * (LSB_TAU / 2 + 2 * LSB_TAU) + np.hypot(F[0], F[1]) * dth
    tol_t = LSB_F / 2 + 4 * abs(C_ROT) / R_W * (LSB_TAU / 2 + 2 * LSB_TAU)
    ex = np.maximum(np.abs(L[0] - F[0]) - tol_xy, np.abs(L[1] - F[1]) - tol_xy)
    ex = np.maximum(ex, np.abs(L[2] - F[2]) - tol_t)
    return float(np.max(ex[quiet])) if quiet.any() else float("inf"), int(quiet.sum()), \
        int((quiet & run.win).sum())


def jt_means(run, A, transpose=True):
    """1 s means over the window: logged force against (1/r) J^T tau."""
    F = jt_forces(run, A, transpose)
    L = np.array([run.d["fx"], run.d["fy"], run.d["mz"]])
    worst = 0.0
    for t1 in np.arange(WIN[0], WIN[1], 1.0):
        m = (run.ts > t1 + 1e-9) & (run.ts <= t1 + 1.0 + 1e-9)
        for ax in range(3):
            # The frames sample the pulses at fixed, different phases of the
            # 20 ms command cycle: measured bias up to about 10 %; allowed
            # 15 % + 0.3 N, plus, with current noise (independent samples at
            # the two ticks), 3 sqrt(2) sigma_F / sqrt(n).
            noise = 0.0
            if run.noise > 0:
                sig = 1.27599 * run.noise * 2.0 / R_W * (abs(C_ROT) if ax == 2 else 1.0)
                noise = 3 * math.sqrt(2) * sig / math.sqrt(m.sum())
            tol = 0.15 * abs(F[ax][m].mean()) + 0.3 + noise
            worst = max(worst, abs(L[ax][m].mean() - F[ax][m].mean()) / tol)
    return worst


def test_jacobian(runs):
    for run in runs:
        if run.noise > 0:
            continue  # noise differs between the two frames' ticks: means only
        ex, n, nw = jt_rowcheck(run, a_matrix())
        check("forces %s = (1/r) J^T tau, row by row" % run.name, ex <= 0 and n >= 200 and
              nw >= 30,
              "%d comparable rows (%d in the window), largest excess over the bound %.3g"
              % (n, nw, ex))
    for run in runs:
        if run.ground:
            worst = jt_means(run, a_matrix())
            check("forces %s = (1/r) J^T tau, 1 s means" % run.name, worst <= 1.0,
                  "largest error / tolerance %.2f" % worst)
    for run in runs:
        if run.heading == "follow" and run.turn == "left":
            if run.ground:
                worst = jt_means(run, a_matrix(), transpose=False)
                check("forces %s (1 s means) rejects R(theta) in place of R(theta)^T"
                      % run.name, worst > 1.0, "largest error / tolerance %.2f" % worst)
            else:
                ex, _, _ = jt_rowcheck(run, a_matrix(), transpose=False)
                check("forces %s rejects R(theta) in place of R(theta)^T" % run.name, ex > 0,
                      "excess %.3g" % ex)
    bad = np.diag([1.0, -1.0, 1.0])          # F_Y with the wrong sign
    ex, _, _ = jt_rowcheck(runs[0], a_matrix() @ bad)
    check("forces %s rejects a sign-flipped F_Y column" % runs[0].name, ex > 0,
          "excess %.3g" % ex)


# ---- 4. force balance of the physical estimator -----------------------------------------
def balance(run, inertia=False):
    """1 s means of the estimator against M dv/dt (inertia: plus the wheels'
    J dW/dt, what an estimator that leaves them in would report)."""
    d = run.d
    vX, vY = world_vel(run)
    A = a_matrix()
    rows = []
    for t1 in np.arange(WIN[0], WIN[1], 1.0):
        i1 = int(np.argmin(np.abs(run.ts - t1)))
        i2 = int(np.argmin(np.abs(run.ts - t1 - 1.0)))
        dt = run.t[i2] - run.t[i1]
        sl = slice(i1 + 1, i2 + 1)
        dW = np.array([d["w_true%d" % i][i2] - d["w_true%d" % i][i1] for i in range(1, 5)]) / dt
        bj = run.J * (A.T @ dW) if inertia else np.zeros(3)   # (J/r) A^T dW/dt
        th = float(np.mean(d["theta_true"][sl]))
        pred = np.array([M_TOT * (vX[i2] - vX[i1]) / dt + math.cos(th) * bj[0] -
                         math.sin(th) * bj[1],
                         M_TOT * (vY[i2] - vY[i1]) / dt + math.sin(th) * bj[0] +
                         math.cos(th) * bj[1],
                         I_Z * (d["wz_true"][i2] - d["wz_true"][i1]) / dt + bj[2]])
        est = np.array([d["fx"][sl].mean(), d["fy"][sl].mean(), d["mz"][sl].mean()])
        rows.append((t1, est, pred, i2 - i1))
    return rows


def balance_worst(run, inertia=False):
    worst = 0.0
    for _, est, pred, n in balance(run, inertia):
        # 10 % of the prediction (sampling-phase bias of the pulses, seen
        # up to about 3 %, and the encoder observer's lag) + 0.3 N (0.1 N m),
        # plus 3 sigma of the mean of the current noise: sigma_F = Kt sigma_i
        # 2 / r per sample (|c| times that for F_theta).
        for ax in range(3):
            noise = 0.0
            if run.noise > 0:
                noise = 3 * 1.27599 * run.noise * 2 / R_W * (abs(C_ROT) if ax == 2 else 1.0) \
                    / math.sqrt(n)
            tol = 0.10 * abs(pred[ax]) + (0.1 if ax == 2 else 0.3) + noise
            worst = max(worst, abs(est[ax] - pred[ax]) / tol)
    return worst


def test_balance(runs):
    for run in runs:
        if not run.ground:
            continue
        w = balance_worst(run)
        check("force balance %s: F_est = M a (the net force on the body)" % run.name, w <= 1.0,
              "largest error / tolerance %.2f" % w)
        if run.heading == "fixed":
            w0 = balance_worst(run, inertia=True)
            check("force balance %s rejects F_est = M a + (J/r) J^T dW/dt (wheel inertia left "
                  "in)" % run.name, w0 > 1.0, "largest error / tolerance %.2f" % w0)


# ---- 5. paths ------------------------------------------------------------------------------
def test_paths(runs):
    for run in runs:
        d = run.d
        m = (run.ts >= 0.0) & (run.ts <= 30.0)
        if not run.ground:
            still = all(np.all(d[k] == 0) for k in ("x_true", "y_true", "theta_true",
                                                     "fx_true", "fy_true", "mz_true"))
            check("jack stand %s: body at rest, no net force" % run.name, still)
            dt = np.diff(run.t, prepend=0.0)
            xc = np.cumsum(d["vx_cmd"] * dt)
            yc = np.cumsum(d["vy_cmd"] * dt)
            e = float(np.max(np.hypot(d["x"] - xc, d["y"] - yc)[m]))
            # The odometry of free wheels is the kinematic path; the textbook
            # PID lags during the speed ramp and, heading following, the wheel
            # limit scales the twist at mid-turn: measured 0.9 / 1.9 cm.
            check("jack stand %s: odometry = integral of q" % run.name, e <= 0.03,
                  "largest distance %.4f m (tol 0.03)" % e)
        else:
            e = float(np.max(np.hypot(d["x"] - d["x_true"], d["y"] - d["y_true"])[m]))
            eth = float(np.max(np.abs(d["theta"] - d["theta_true"])[m]))
            # Contact slip (tanh law, 5 mm/s scale) is the only error source.
            check("ground %s: odometry = true path" % run.name, e <= 0.01 and eth <= 0.005,
                  "position %.4f m (tol 0.01), heading %.4f rad (tol 0.005)" % (e, eth))


# ---- 6. claims -------------------------------------------------------------------------------
def tie_set(values, largest, floor):
    best = max(values) if largest else min(values)
    tol = max(floor, 0.02 * abs(best))
    return [i for i, v in enumerate(values) if abs(v - best) <= tol]


def cell(claimed, win, names):
    if win == [claimed]:
        return "holds"
    return ("tie: " if claimed in win else "fails: ") + ", ".join(names[i] for i in win)


def rms(y):
    y = y[np.isfinite(y)]
    return float(np.sqrt(np.mean(y * y)))


def plant_ma(run):
    vX, vY = world_vel(run)
    return (M_TOT * ddt_02(run, vX), M_TOT * ddt_02(run, vY),
            I_Z * ddt_02(run, run.d["wz_true"]))


def my_claims(run):
    W = [run.w("w%d" % i) for i in range(1, 5)]
    out = {}
    out["W1 highest positive"] = cell(0, tie_set([w.max() for w in W], True, 0.005),
                                      ["W1", "W2", "W3", "W4"])
    out["W3 highest negative"] = cell(2, tie_set([w.min() for w in W], False, 0.005),
                                      ["W1", "W2", "W3", "W4"])
    T = [mean21(run.d["tau%d" % i])[run.win] for i in range(1, 5)]
    out["W4 highest developed torque"] = cell(3, tie_set([t.max() for t in T], True, 0.01),
                                              ["W1", "W2", "W3", "W4"])
    out["W3 highest reversed"] = cell(2, tie_set([t.min() for t in T], False, 0.01),
                                      ["W1", "W2", "W3", "W4"])

    def larger(x, y):
        if abs(x - y) <= 0.05 * max(x, y):
            return "tie: F_X, F_Y"
        return "holds" if x > y else "fails: F_Y"
    fx, fy, mz = (rms(mean21(run.d[k])[run.win]) for k in ("fx", "fy", "mz"))
    out["F_X the largest force, estimator"] = larger(fx, fy)
    out["F_theta very small"] = "holds" if mz / (A_HALF + B_HALF) < 0.1 * max(fx, fy) \
        else "fails"
    if run.ground:
        ax, ay, _ = plant_ma(run)
        out["F_X the largest force, true"] = larger(rms(ax[run.win]), rms(ay[run.win]))
    else:
        out["F_X the largest force, true"] = "n/a"
    return out


def doc_tables(doc):
    """All markdown tables of the doc: list of (header cells, rows of cells)."""
    tables, cur = [], None
    for line in doc.splitlines():
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if cur is None:
                cur = (cells, [])
            elif not all(re.fullmatch(r":?-+:?", c) for c in cells):
                cur[1].append(cells)
        elif cur is not None:
            tables.append(cur)
            cur = None
    if cur is not None:
        tables.append(cur)
    return tables


CLAIM_KEYS = [("W1 highest positive", "W1 highest positive"),
              ("W3 highest negative", "W3 highest negative"),
              ("W4 highest developed torque", "W4 highest developed torque"),
              ("W3 highest reversed", "W3 highest reversed"),
              ("F_X the largest force, estimator", "F_X the largest force, estimator"),
              ("F_theta very small", "F_theta very small"),
              ("F_X the largest force, true", "F_X the largest force, true")]


def test_claims(runs, doc):
    overview = [t for t in doc_tables(doc) if t[0][0] == "claim"]
    check("doc has the claims overview table", len(overview) == 1)
    if len(overview) != 1:
        return
    head, rows = overview[0]
    names = [h.strip("`") for h in head[1:]]
    check("claims table covers every run", sorted(names) == sorted(r.name for r in runs),
          ", ".join(names))
    mine = {r.name: my_claims(r) for r in runs}
    for key, prefix in CLAIM_KEYS:
        row = [r for r in rows if r[0].startswith(prefix)]
        if len(row) != 1:
            check("claims table row '%s'" % prefix, False, "missing")
            continue
        got = dict(zip(names, row[0][1:]))
        diff = ["%s: doc '%s', data '%s'" % (n, got.get(n), mine[n][key])
                for n in mine if got.get(n) != mine[n][key]]
        check("claims '%s' in the doc = recomputed from the logs" % prefix, not diff,
              "; ".join(diff))
    test_conditions(runs, mine)


def test_conditions(runs, mine):
    """Each verdict agrees with what decides it (docs/model.md, Turning scenario)."""
    for run in runs:
        c = mine[run.name]
        vx, vy = run.w("vx"), run.w("vy")
        notes = []
        ok = True
        # W1 - W2 = 2 vy / r, W1 - W4 = 2 vx / r, W1 - W3 = 2 (vx + vy) / r.
        if vx.min() > 0 and np.mean(vy) > 0.005:
            ok &= c["W1 highest positive"] == "holds" and c["W3 highest negative"] == "holds"
            notes.append("vx, vy > 0: W1/W3 must hold")
        elif np.mean(vy) < -0.005:
            ok &= c["W1 highest positive"].startswith("fails") and \
                c["W3 highest negative"].startswith("fails")
            notes.append("vy < 0: W1/W3 must fail")
        W = [run.w("w%d" % i) for i in range(1, 5)]
        T = [mean21(run.d["tau%d" % i])[run.win] for i in range(1, 5)]
        tp = tie_set([t.max() for t in T], True, 0.01)
        tn = tie_set([t.min() for t in T], False, 0.01)
        if not run.ground:
            # mu > mu*: the highest torque is at a wheel that spins backward
            # slowest, the most reversed at one that spins forward slowest.
            pos = [w[w > 0] for w in W]
            neg = [-w[w < 0] for w in W]
            wp = max(p.max() for p in pos if p.size)
            wn = min(n.min() for n in neg if n.size)
            mu_star = M_W * (wp + wn) / (2 * M_TOT * G)
            back = [i for i in range(4) if neg[i].size and neg[i].min() <= wn + 0.07]
            fwd_min = min(p.min() for p in pos if p.size)
            fwd = [i for i in range(4) if pos[i].size and pos[i].min() <= fwd_min + 0.07]
            ok &= MU > mu_star and bool(set(tp) & set(back)) and bool(set(tn) & set(fwd))
            notes.append("mu %.3f > mu* %.5f, highest %s in backward-slowest %s, reversed %s in "
                         "forward-slowest %s" % (MU, mu_star, tp, back, tn, fwd))
            # friction part -f_s A^T sgn(W) decides the axis; F_theta = c (m_w sum W - f_s sum sgn)
            f_s = MU * M_TOT * G
            sg = np.sign(np.array(W))
            fb = -f_s * (a_matrix().T @ sg) * R_W
            th = run.w("theta")
            fX = np.cos(th) * fb[0] - np.sin(th) * fb[1]
            fY = np.sin(th) * fb[0] + np.cos(th) * fb[1]
            ok &= (c["F_X the largest force, estimator"] == "holds") == (rms(fX) > rms(fY))
        else:
            # traction tau ~ (r/4) A F_body from the plant's motion.
            aX, aY, mzt = plant_ma(run)
            th = run.d["theta_true"]
            fbx = np.cos(th) * aX + np.sin(th) * aY
            fby = -np.sin(th) * aX + np.cos(th) * aY
            A = a_matrix() * R_W
            P = [(R_W / 4 * (A[i, 0] * fbx + A[i, 1] * fby + mzt / C_ROT))[run.win]
                 for i in range(4)]
            pp = tie_set([np.nanmax(p) for p in P], True, 0.01)
            pn = tie_set([np.nanmin(p) for p in P], False, 0.01)
            ok &= bool(set(tp) & set(pp)) and bool(set(tn) & set(pn))
            notes.append("predicted highest %s (got %s), reversed %s (got %s)" % (pp, tp, pn, tn))
            same = c["F_X the largest force, estimator"] == c["F_X the largest force, true"]
            ok &= same
            notes.append("estimator and true net force agree on the axis: %s" % same)
        if run.heading == "fixed" and run.noise == 0.0:
            ok &= c["F_theta very small"] == "holds"
            notes.append("fixed heading: F_theta must be small")
        check("claims %s agree with their conditions" % run.name, ok, "; ".join(notes))


# ---- 7. peaks / RMS and force-balance tables -------------------------------------------------
def series(run, key):
    if key.startswith("ma_"):
        ax, ay, at = plant_ma(run)
        return {"ma_fx": ax, "ma_fy": ay, "ma_mz": at}[key][run.win]
    return run.w(key)


def close(doc_value, value):
    # %.4g in the doc: relative rounding 5e-4 (1e-3 allowed) or tiny absolute.
    return abs(doc_value - value) <= 1e-3 * abs(value) + 1e-9 or \
        (abs(value) < 1e-4 and abs(doc_value) < 1e-4)


def test_stats(runs, doc):
    byname = {r.name: r for r in runs}
    tables = [t for t in doc_tables(doc) if t[0][:2] == ["signal", "unit"]]
    check("doc has both peaks/RMS tables", len(tables) == 2)
    for head, rows in tables:
        names = [h.strip("`") for h in head[2:]]
        bad, n = [], 0
        for row in rows:
            key = re.search(r"\(`(\w+)`\)", row[0]).group(1)
            for name, txt in zip(names, row[2:]):
                y = series(byname[name], key)
                want = (np.nanmin(y), np.nanmax(y), rms(y))
                got = [float(v) for v in txt.split("/")]
                n += 1
                if not all(close(g, w_) for g, w_ in zip(got, want)):
                    bad.append("%s %s: doc %s, data %.4g / %.4g / %.4g" % (name, key, txt, *want))
        check("peaks/RMS table (%s) = recomputed" % names[0].split("_")[0], not bad and n > 0,
              "%d cells; " % n + "; ".join(bad[:5]))
    # force balance table
    fb = [t for t in doc_tables(doc) if t[0][0] == "window [s]"]
    fb_names = re.findall(r"^`(default\w*)`:$", doc, re.M)
    ok = len(fb) == len(fb_names) == sum(r.ground for r in runs)
    bad = []
    for name, (head, rows) in zip(fb_names, fb):
        mine = balance(byname[name])
        for row, (t1, est, pred, _) in zip(rows, mine):
            e = [float(v) for v in row[1].split(",")]
            p = [float(v) for v in row[2].split(",")]
            if max(abs(e[0] - est[0]), abs(e[1] - est[1]), abs(p[0] - pred[0]),
                   abs(p[1] - pred[1])) > 0.0051:
                bad.append("%s %g s" % (name, t1))
        ok &= len(rows) == len(mine)
    check("force-balance table = recomputed", ok and not bad, "; ".join(bad[:5]))


def test_figures(doc, docdir):
    figs = re.findall(r"!\[[^\]]*\]\((figures/[^)]+\.png)\)", doc)
    missing = [f for f in figs if not os.path.isfile(os.path.join(docdir, f))]
    bad = []
    for f in figs:
        p = os.path.join(docdir, f)
        if os.path.isfile(p):
            with open(p, "rb") as fh:
                if fh.read(8) != b"\x89PNG\r\n\x1a\n":
                    bad.append(f)
    check("doc figures exist and are PNG", len(figs) >= 10 and not missing and not bad,
          "%d figures; missing %s; not PNG %s" % (len(figs), missing, bad))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default="out/paper")
    ap.add_argument("--doc", default="docs/paper-reproduction.md")
    a = ap.parse_args()
    runs = []
    for spec in RUNS:
        try:
            runs.append(Run(spec, a.data))
        except OSError as e:
            check("log of %s" % spec[0], False, str(e))
    with open(a.doc) as f:
        doc = f.read()
    if len(runs) == len(RUNS):
        test_commands(runs)
        test_ik(runs)
        test_jacobian(runs)
        test_balance(runs)
        test_paths(runs)
        test_claims(runs, doc)
        test_stats(runs, doc)
    test_figures(doc, os.path.dirname(os.path.abspath(a.doc)))
    passed = sum(RESULTS)
    failed = len(RESULTS) - passed
    print("paper: %d passed, %d failed" % (passed, failed))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
