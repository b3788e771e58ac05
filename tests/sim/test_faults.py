#!/usr/bin/python3
"""Fault injection on the simulated board, in lock-step: each fault gets its
documented reaction (docs/can-protocol.md, "State machine and faults"). The
firmware's view comes from its own telemetry (the CSV is decoded from the
frames it sent); the last line is 'N passed, M failed'."""
import os
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from runner import run_tests  # noqa: E402

SIM = sys.argv[1] if len(sys.argv) > 1 else "build/host/agv_sim"
STEP = "step:vx=0.3,t0=0.5,duration=6"
ENABLED, FAULT = 2, 3
F_ESTOP_INPUT, F_UNDERVOLTAGE, F_OVERCURRENT, F_STALL = 1 << 1, 1 << 3, 1 << 5, 1 << 6
F_TRACKING = 1 << 11
W_CMD_TIMEOUT, W_BUS_OFF_SEEN = 1 << 0, 1 << 4


def run(*faults, scenario=STEP):
    with tempfile.TemporaryDirectory() as tmp:
        log = os.path.join(tmp, "run.csv")
        cmd = [SIM, "--scenario", scenario, "--lockstep", "--log", log]
        for f in faults:
            cmd += ["--fault", f]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                       timeout=120)
        return np.genfromtxt(log, delimiter=",", names=True)


def first(d, mask):
    idx = np.nonzero(mask)[0]
    return d["t"][idx[0]] if len(idx) else None


def faulted_with(d, bit, after, within):
    """The outputs go off within `within` s of the fault (MOTOR_VOLTAGE comes
    every 10 ms), and HEARTBEAT (every 100 ms) reports FAULT with the bit."""
    rows = d["t"] >= after
    off = np.all([np.abs(d["v%d" % i]) < 1e-6 for i in range(1, 5)], axis=0) & rows
    t_off = first(d, off)
    assert t_off is not None, "motors never switched off"
    assert t_off - after <= within + 0.011, "motors off only %.3f s after the fault" % (t_off - after)
    t = first(d, (d["state"] == FAULT) & ((d["faults"].astype(int) & bit) != 0) & rows)
    assert t is not None, "no FAULT with bit 0x%x" % bit
    assert t - t_off <= 0.11, "HEARTBEAT reported the FAULT %.3f s late" % (t - t_off)
    later = d["t"] >= t
    assert np.all(d["state"][later] == FAULT), "left FAULT without clear_faults"
    for i in range(1, 5):
        assert np.all(np.abs(d["v%d" % i][later]) < 1e-6), "motor %d driven again in FAULT" % i
    return t_off


# A wheel that does not turn while driven trips STALL (no motion under high
# voltage) or TRACKING (far off its reference), whichever sees it first.
def test_locked_rotor_trips_stall():
    d = run("stall:1@3")
    t = faulted_with(d, F_STALL | F_TRACKING, 3.0, 0.7)
    print("     locked rotor: FAULT 0x%x after %.3f s" % (int(d["faults"][-1]), t - 3.0))


def test_dead_encoder_trips_stall():
    d = run("encoder-dead:2@3")
    t = faulted_with(d, F_STALL | F_TRACKING, 3.0, 0.7)
    print("     dead encoder: FAULT 0x%x after %.3f s" % (int(d["faults"][-1]), t - 3.0))


def test_current_spike_trips_overcurrent():
    d = run("current-spike:1:200@3+0.005")
    faulted_with(d, F_OVERCURRENT, 3.0, 0.02)


def test_single_sample_spike_does_not_trip():
    d = run("current-spike:1:200@3+0.001")
    assert np.all(d["state"][d["t"] > 1.0] == ENABLED) or np.all(d["faults"] == 0), "1 ms spike tripped"
    assert int(np.bitwise_or.reduce(d["faults"].astype(int))) == 0


def test_supply_sag_trips_undervoltage():
    d = run("supply-sag:15@3+0.5")
    faulted_with(d, F_UNDERVOLTAGE, 3.0, 0.02)


def test_estop_input_latches():
    d = run("estop@3+0.2")
    faulted_with(d, F_ESTOP_INPUT, 3.0, 0.02)


def test_bus_off_stops_then_recovers():
    d = run("bus-off@3+0.8")
    assert int(np.bitwise_or.reduce(d["faults"].astype(int))) == 0, "bus-off must not latch a fault"
    # Deaf while bus-off: the watchdog (100 ms) brakes the base to standstill
    # at the stop deceleration (1.5 m/s^2) under the jerk limit (5 m/s^3).
    # From 0.3 m/s the peak deceleration sqrt(0.3 * 5) = 1.22 m/s^2 stays
    # below 1.5, so the stop is a jerk triangle of 2 sqrt(0.3 / 5) = 0.49 s.
    # Telemetry cannot leave either, so judge by the plant.
    t_stop = 3.0 + 0.1 + 2.0 * np.sqrt(0.3 / 5.0)
    stopped = (d["t"] > t_stop + 0.05) & (d["t"] < 3.8)
    assert np.abs(d["vx_true"][stopped]).max() < 0.02, "base still moving during bus-off"
    # Recovery after 100 ms retries; the next TWIST_CMD resumes the motion.
    after = (d["t"] > 5.0) & (d["t"] < 6.0)
    assert np.all(d["state"][after] == ENABLED)
    assert np.all((d["warnings"][after].astype(int) & W_BUS_OFF_SEEN) != 0), "BUS_OFF_SEEN missing"
    assert np.abs(d["vx_true"][after] - 0.3).max() < 0.01, "did not resume after recovery"


def no_fault_and_on_track(d, after, vx=0.3, tol=0.02):
    """No fault ever; once the transient has passed, the base moves at vx."""
    assert int(np.bitwise_or.reduce(d["faults"].astype(int))) == 0, "a fault was latched"
    rows = (d["t"] > after) & (d["t"] < 6.0)
    err = np.abs(d["vx_true"][rows] - vx).max()
    assert err < tol, "base off its command by %.3f m/s" % err
    return err


def test_load_torque_is_rejected():
    # 5 N m on wheel 1 (about 40 % of the torque the wheel needs to
    # accelerate the base): the speed loop holds the twist.
    d = run("load:1:5@3")
    err = no_fault_and_on_track(d, 3.5)
    print("     5 N m load on W1: |vx - 0.3| <= %.2g m/s after 0.5 s, no fault" % err)


def test_encoder_jitter_is_filtered():
    # +-2 counts per sample on every reading of wheel 1: noise the observer
    # smooths; no false fault.
    d = run("encoder-jitter:1:2@1")
    err = no_fault_and_on_track(d, 3.0)
    print("     +-2 counts jitter on W1: |vx - 0.3| <= %.2g m/s, no fault" % err)


def test_encoder_glitch_is_a_transient():
    # 200 spurious counts at once (0.013 rad of wheel angle): the observer
    # sees a short speed spike; no fault, back on track within 0.5 s.
    d = run("encoder-glitch:1:200@3")
    err = no_fault_and_on_track(d, 3.5)
    print("     200-count glitch on W1: back within %.2g m/s after 0.5 s, no fault" % err)


def test_dropped_frames_are_tolerated():
    d = run("can-drop:0.2", scenario="turning:left")
    assert int(np.bitwise_or.reduce(d["faults"].astype(int))) == 0
    err = np.hypot(d["x"][-1] - d["x_true"][-1], d["y"][-1] - d["y_true"][-1])
    assert err < 0.05, "odometry error %.3f m" % err


def test_corrupted_frames_are_rejected_not_applied():
    # From 1 s on (after the enable), 30 % of the frames get one bit flipped.
    # The CRC catches every single-bit error, so nothing corrupt is applied.
    # The command is constant, so losing frames can only hold it or, after
    # 100 ms without a valid one, ramp the base down (watchdog), which lowers
    # every wheel's speed. A corrupted twist (another vx, vy or wz) would
    # raise some wheel above the clean run's largest speed. (Compared with
    # the largest, not sample by sample: a lost last frame shifts the final
    # stop in time, which is not a corrupted command.)
    spec = "step:vx=0.3,vy=0.1,wz=0.2,t0=0.5,duration=8"
    clean = run(scenario=spec)
    d = run("can-corrupt:0.3@1", scenario=spec)
    moving = d["state"] == ENABLED
    assert moving.sum() > 700, "not enabled for the run (%d rows)" % moving.sum()
    assert int(np.bitwise_or.reduce(d["faults"].astype(int))) == 0
    m = moving
    for i in range(1, 5):
        excess = np.abs(d["w_ref%d" % i])[m].max() - np.abs(clean["w_ref%d" % i]).max()
        # 0.005 rad/s: telemetry resolution (0.001) plus the observer's noise
        assert excess < 0.005, "W%d above the clean run by %.3f rad/s: a corrupted command " \
            "was applied" % (i, excess)
    stops = int(np.sum(np.diff((d["warnings"][m].astype(int) & W_CMD_TIMEOUT) != 0) > 0))
    print("     30 %% corrupted frames: %d watchdog stops, no corrupted command applied" % stops)


TESTS = [v for k, v in sorted(globals().items()) if k.startswith("test_")]

if __name__ == "__main__":
    run_tests("faults", TESTS)
