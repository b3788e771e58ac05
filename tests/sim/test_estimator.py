#!/usr/bin/python3
"""The estimator of issue 10 against the plant's truth, in lock-step on agv_sim:
the default preset, quantised encoders, 0.05 A current noise, 10 ms telemetry
as a host receives it (docs/estimator.md, "Measured").

The truth is the plant's (the simulated floor, with its own friction with
stiction in sim_host/plant/friction.c): the mean net force on the body over
each BODY_FORCE frame's interval, each wheel's contact force over each
TRACTION frame's interval, the plant's moving mass. The metrics are
sim_host/tools/force_metrics.py (wrench, traction, payload) and
sim_host/tools/motion_metrics.py (torque smoothness of WHEEL_TORQUE, issue 9).
A negative control, the paper variant on the same run, must fail the wrench
criterion: the metric can tell a wrong estimate. The last line is
'N passed, M failed'."""
import os
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "sim_host", "tools"))
import force_metrics  # noqa: E402
import motion_metrics  # noqa: E402
sys.path.insert(0, os.path.join(HERE, "..", "support"))
from runner import run_tests  # noqa: E402

SIM = sys.argv[1] if len(sys.argv) > 1 else "build/host/agv_sim"
TURNING = ["--scenario", "turning:left", "--lockstep", "--current-noise", "0.05"]
# Plant friction (viscous, rolling with its stiction) and inertia 15 % off the
# controller's values, both ways.
MISMATCH_HI = ["--mismatch", "J=1.15", "--mismatch", "b=1.15", "--mismatch", "mu=1.15"]
MISMATCH_LO = ["--mismatch", "J=0.85", "--mismatch", "b=0.85", "--mismatch", "mu=0.85"]
# Drive 4 s, stand 6 s (a 200 kg load is put on at 7 s), drive again at 10.5 s.
LOAD_STEP = ["--scenario", "step:vx=0.5,t0=0.5,on=4,period=10,duration=20", "--lockstep",
             "--current-noise", "0.05", "--fault", "payload:200@7"]
PAYLOAD_PCT = 5.0


TMP = tempfile.TemporaryDirectory()
RUNS = [0]


def run(args):
    """Runs agv_sim; the log (kept until the end) and its table."""
    RUNS[0] += 1
    log = os.path.join(TMP.name, "run%d.csv" % RUNS[0])
    subprocess.run([SIM] + list(args) + ["--log", log], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=300)
    return np.genfromtxt(log, delimiter=",", names=True), log


def show_wrench(m):
    for name, r in m["wrench"].items():
        print("     %-6s F_X %.2f N  F_Y %.2f N (limit %.2f N)  F_theta %.3f N m%s"
              % (name, r["fx_rms_n"], r["fy_rms_n"], r["limit_n"], r["mz_rms_nm"],
                 "  max |F_theta| %.2f N m" % r["mz_max_abs_nm"] if "mz_max_abs_nm" in r
                 else ""))


def check_wrench(m):
    show_wrench(m)
    for name, r in m["wrench"].items():
        assert r["fx_rms_n"] <= r["limit_n"], "%s: F_X %.2f N > %.2f N" % (
            name, r["fx_rms_n"], r["limit_n"])
        assert r["fy_rms_n"] <= r["limit_n"], "%s: F_Y %.2f N > %.2f N" % (
            name, r["fy_rms_n"], r["limit_n"])
        assert r["mz_rms_nm"] <= force_metrics.MZ_LIMIT_NM, "%s: F_theta %.3f N m" % (
            name, r["mz_rms_nm"])
        if "mz_max_abs_nm" in r:
            # BODY_FORCE carries F_theta in steps of 0.1 N m: one step is allowed
            assert r["mz_max_abs_nm"] <= force_metrics.MZ_LIMIT_NM + 1e-6, \
                "cruise: |F_theta| up to %.2f N m" % r["mz_max_abs_nm"]


def accel_start(d):
    moving = np.nonzero((np.abs(d["vx_cmd"]) > 0.0) | (np.abs(d["vy_cmd"]) > 0.0))[0]
    assert len(moving) > 0, "no command in the log"
    return float(d["t"][moving[0]])


def check_mass_from(d, t_from, t_to=None):
    sel = d["t"] >= t_from
    if t_to is not None:
        sel &= d["t"] < t_to
    err = 100.0 * np.abs(d["mass"][sel] - d["mass_true"][sel]) / d["mass_true"][sel]
    k = int(np.argmax(err))
    print("     mass from %.1f s: worst %.2f %% (%.1f kg, true %.1f kg at %.2f s)"
          % (t_from, err[k], d["mass"][sel][k], d["mass_true"][sel][k], d["t"][sel][k]))
    assert err[k] <= PAYLOAD_PCT, "payload %.2f %% off" % err[k]


def test_nominal_wrench_traction_payload_smoothness():
    d, log = run(TURNING)
    m = force_metrics.metrics(log)
    check_wrench(m)
    tr = m["traction"]
    print("     traction: %s" % "  ".join("%s %.2f %%" % (k, v["pct"]) for k, v in tr.items()))
    for k, v in tr.items():
        assert v["pct"] <= force_metrics.TRACTION_PCT, "%s traction %.2f %%" % (k, v["pct"])
    check_mass_from(d, accel_start(d) + 2.0)
    s = motion_metrics.metrics(log)["smoothness_pct"]
    print("     torque smoothness accel %s, turn %s (%%)"
          % (" ".join("%.1f" % v for v in s["accel"].values()),
             " ".join("%.1f" % v for v in s["turn"].values())))
    for phase in ("accel", "turn"):
        assert max(s[phase].values()) <= 5.0, "%s torque smoothness above 5 %%" % phase


def test_negative_control_paper_variant():
    # Kt i - b W with the paper's friction: the wheels' own J dW/dt and the
    # floor's stiction are in it; the same metric must reject it.
    _, log = run(TURNING + ["--set", "est_variant=0"])
    m = force_metrics.metrics(log)
    show_wrench(m)
    assert not force_metrics.ok(m), "the metric passes the paper variant"


def test_payload_300_and_600_kg():
    for extra in (200.0, 500.0):
        d, _ = run(TURNING + ["--payload", "%g" % extra])
        print("     body mass %g kg:" % (100.0 + extra))
        check_mass_from(d, accel_start(d) + 2.0)


def test_load_put_on_at_standstill():
    d, _ = run(LOAD_STEP)
    # The second acceleration: the command's second rise.
    cmd = np.abs(d["vx_cmd"]) > 0.0
    rises = np.nonzero(cmd[1:] & ~cmd[:-1])[0] + 1
    assert len(rises) >= 2, "the scenario has no second acceleration"
    t2 = float(d["t"][rises[1]])
    assert np.all(d["mass_true"][d["t"] >= 7.1] > 300.0), "the load was not put on"
    check_mass_from(d, accel_start(d) + 2.0, 7.0)  # before: the empty base
    check_mass_from(d, t2 + 3.0)


def test_mismatch_15_percent():
    for args in (MISMATCH_HI, MISMATCH_LO):
        _, log = run(TURNING + args)
        print("     %s:" % " ".join(a for a in args if a != "--mismatch"))
        check_wrench(force_metrics.metrics(log, tol=0.10))


TESTS = [test_nominal_wrench_traction_payload_smoothness, test_negative_control_paper_variant,
         test_payload_300_and_600_kg, test_load_put_on_at_standstill, test_mismatch_15_percent]

if __name__ == "__main__":
    run_tests("estimator", TESTS)
