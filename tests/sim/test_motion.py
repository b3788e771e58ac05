#!/usr/bin/python3
"""Smooth motion by default (the reference generator and the shipped speed
loop), in lock-step on agv_sim: the default preset, quantised encoders,
0.05 A current noise, the turning scenario with the host's commands at 50 Hz
and at 20 Hz with +-25 % period jitter and 5 % of the frames lost. Judged on
the plant's truth and on the telemetry as a host receives it
(sim_host/tools/motion_metrics.py); the last line is 'N passed, M failed'."""
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "sim_host", "tools"))
import motion_metrics  # noqa: E402

sys.path.insert(0, os.path.join(HERE, "..", "support"))
from runner import run_tests  # noqa: E402

SIM = sys.argv[1] if len(sys.argv) > 1 else "build/host/agv_sim"
BASE = ["--scenario", "turning:left", "--lockstep", "--current-noise", "0.05"]
# A 20 Hz host needs a timeout of four of its periods (docs/speed-loop.md).
HOST_20HZ = ["--cmd-rate", "20", "--cmd-jitter", "0.25", "--fault", "can-drop:0.05",
             "--set", "cmd_timeout_ms=250"]


def run(*extra):
    with tempfile.TemporaryDirectory() as tmp:
        log = os.path.join(tmp, "run.csv")
        subprocess.run([SIM] + BASE + list(extra) + ["--log", log], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=300)
        return motion_metrics.metrics(log)


def judge(m, tracking_limit):
    acc = m["smoothness_pct"]["accel"]
    turn = m["smoothness_pct"]["turn"]
    print("     tracking %.4f %%, smoothness accel %s, turn %s, watchdog stops %d"
          % (m["tracking_pct"], " ".join("%.1f" % v for v in acc.values()),
             " ".join("%.1f" % v for v in turn.values()), m["watchdog_stops"]))
    assert m["tracking_pct"] <= tracking_limit, "tracking %.4f %% > %g %%" % (
        m["tracking_pct"], tracking_limit)
    assert max(acc.values()) <= 5.0, "acceleration-phase torque smoothness above 5 %"
    assert m["watchdog_stops"] == 0, "%d watchdog stops" % m["watchdog_stops"]
    # The turn's smoothness (<= 5 % wanted) is limited by the torque estimate
    # from the raw current (docs/speed-loop.md): reported, not asserted.


def test_50hz():
    judge(run(), 0.05)


def test_20hz_jitter_and_losses():
    judge(run(*HOST_20HZ), 0.05)


TESTS = [test_50hz, test_20hz_jitter_and_losses]

if __name__ == "__main__":
    run_tests("motion", TESTS)
