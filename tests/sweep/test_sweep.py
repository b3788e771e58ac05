#!/usr/bin/python3
"""make test-sweep: the sweep's knobs do what they say (checked against the
plant's truth and the firmware's telemetry in agv_sim --summary), then a
short sweep (sim_host/tools/sweep.py, profile `envelope`) in which every run
must meet every criterion. The last line is 'N passed, M failed'."""
import os
import subprocess
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from runner import run_tests  # noqa: E402

SIM = sys.argv[1] if len(sys.argv) > 1 else "build/host/agv_sim"
RUNS = int(sys.argv[2]) if len(sys.argv) > 2 else 50
BASE = ["--scenario", "turning:left", "--lockstep", "--summary"]


def summary(*extra, expect_rc=0):
    p = subprocess.run([SIM] + BASE + list(extra), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                       text=True, timeout=120)
    assert p.returncode == expect_rc, "exit %d for %s: %s" % (p.returncode, extra, p.stderr[-300:])
    if expect_rc:
        return None
    line = [l for l in p.stdout.splitlines() if l.startswith("summary ")]
    assert line, "no summary line"
    return {k: float(v) for k, v in (kv.split("=") for kv in line[0].split()[1:])}


NOMINAL = summary()


def test_nominal_run():
    m = NOMINAL
    # The firmware tracks the turn: the wheels within 0.5 % RMS of their
    # references, the base within 2 cm of the commanded path's end, the
    # odometry within 2 cm of the truth, no fault, at rest before the start.
    assert m["wheel_rms_pct"] < 0.5 and m["path_err_m"] < 0.02 and m["odom_err_m"] < 0.02, m
    assert m["fault_bits"] == 0 and m["pre_motion_m_s"] == 0.0 and m["ke_rise_j"] <= 1e-3, m


def test_integrators_agree():
    # The reference plant gives the same run to within the closed-loop
    # sensitivity (tests/plant/test_equivalence.c): path and odometry 1 mm.
    r = summary("--integrator", "reference")
    assert abs(r["path_err_m"] - NOMINAL["path_err_m"]) < 1e-3, r
    assert abs(r["odom_err_m"] - NOMINAL["odom_err_m"]) < 1e-3, r


def test_all_commands_lost_means_no_motion():
    # --cmd-loss 1: the enable arrives, no TWIST_CMD ever does: the base
    # must not move (the path's end is 13.55 m from the start).
    m = summary("--cmd-loss", "1")
    assert m["end_speed_m_s"] < 1e-6 and m["path_err_m"] > 13.5 and m["fault_bits"] == 0, m


def test_slow_commands_hit_the_watchdog():
    # 5 Hz: 200 ms between commands, beyond the 100 ms watchdog: the base
    # stops between commands (CMD_TIMEOUT warning, stop-and-go).
    m = summary("--cmd-rate", "5")
    assert int(m["warn_bits"]) & 1, m
    assert m["path_err_m"] > 1.0, m


def test_per_motor_mismatch_reaches_one_motor():
    # Motor 1 with 3x the resistance: its stall torque drops to a third;
    # the speed loop still holds the wheel, the others are untouched; the
    # run differs from nominal, and from the same factor on every motor.
    one = summary("--mismatch", "R:1=3")
    every = summary("--mismatch", "R=3")
    assert one["wheel_rms_pct"] != NOMINAL["wheel_rms_pct"], one
    assert one["wheel_rms_pct"] != every["wheel_rms_pct"], (one, every)


def test_supply_resistance_sags_the_bus():
    # 0.15 ohm at 20 V: the bus the plant delivers falls under load.
    m = summary("--supply", "20", "--supply-r", "0.15")
    assert 17.0 < m["min_bus_v"] < 19.9, m
    assert NOMINAL["min_bus_v"] == 24.0, NOMINAL


def test_payload_and_grip_reach_the_plant():
    heavy = summary("--payload", "80", "--mismatch", "grip=0.3")
    assert heavy["max_current_a"] > 1.2 * NOMINAL["max_current_a"], heavy


def test_bad_options_are_usage_errors():
    for bad in (["--mismatch", "R:5=1.1"], ["--mismatch", "R:1=x"], ["--mismatch", "grip:2=1.1"],
                ["--cmd-jitter", "0.95"], ["--cmd-loss", "1.5"], ["--integrator", "rk4"]):
        summary(*bad, expect_rc=2)


def test_short_sweep():
    p = subprocess.run([sys.executable, "sim_host/tools/sweep.py", "--sim", SIM, "--runs", str(RUNS),
                        "--profile", "envelope", "--check"], stdout=subprocess.PIPE, text=True,
                       timeout=600)
    lines = p.stdout.splitlines()
    print("\n".join("     " + l for l in lines if not l.startswith("    ")))
    assert p.returncode == 0, "a run of the envelope sweep missed a criterion"


TESTS = [v for k, v in sorted(globals().items()) if k.startswith("test_")]

if __name__ == "__main__":
    run_tests("sweep", TESTS)
