#!/usr/bin/python3
"""Overload, timing faults and resets on the simulated board, in lock-step.

Each fault kind gets the reaction docs/simulation.md ("Overload, timing and
resets") and docs/can-protocol.md (TICK, RESET_CAUSE, the watchdog, DIAG)
promise. The judges are the plant's truth (x_true, vx_true, w_true*) and
what the firmware said on the bus (the CSV is decoded from its frames); the
expected numbers come from the spec: the tick period (1 ms), the IWDG
timeout of the board (75 ms, hal/stm32f405/fault.c), the brown-out and
release levels of the board (7.0 / 7.5 V), the telemetry periods and the
frame rate of a full bus (500 kbit/s / 125 bits). The last line is
'N passed, M failed'.
"""
import os
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from runner import run_tests  # noqa: E402

SIM = sys.argv[1] if len(sys.argv) > 1 else "build/host/agv_sim"
STEP = "step:vx=0.3,t0=0.5,duration=6"
VX = 0.3
IDLE, ENABLED, FAULT = 1, 2, 3
F_UNDERVOLTAGE, F_TICK = 1 << 3, 1 << 8
W_CMD_TIMEOUT, W_RESET_CAUSE, W_CMD_REJECTED = 1 << 0, 1 << 7, 1 << 8
IWDG_S = 0.075
# The watchdog stop from 0.3 m/s: 100 ms without a command, then a jerk-
# limited ramp of 2 sqrt(0.3 / 5) = 0.49 s (tests/sim/test_faults.py).
STOP_S = 0.1 + 2.0 * np.sqrt(0.3 / 5.0)


def run(*faults, sets=(), scenario=STEP):
    with tempfile.TemporaryDirectory() as tmp:
        log = os.path.join(tmp, "run.csv")
        cmd = [SIM, "--scenario", scenario, "--lockstep", "--log", log]
        for f in faults:
            cmd += ["--fault", f]
        for s in sets:
            cmd += ["--set", s]
        p = subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                           text=True, timeout=120)
        d = np.genfromtxt(log, delimiter=",", names=True).view(Run)
        d.stderr = p.stderr
        return d


class Run(np.ndarray):
    """The CSV of a run, with agv_sim's stderr (its reset lines)."""
    stderr = ""


def bits(d, col, rows=None):
    v = d[col].astype(int)
    return int(np.bitwise_or.reduce(v if rows is None else v[rows]))


def first(d, mask):
    idx = np.nonzero(mask)[0]
    return d["t"][idx[0]] if len(idx) else None


def motors_off(d):
    return np.all([np.abs(d["v%d" % i]) < 1e-6 for i in range(1, 5)], axis=0)


def bridges_off(d):
    """Truth: every bridge open and its current gone (a coasting motor's
    current falls to exactly zero through the diodes within a millisecond)."""
    return np.all([np.abs(d["i_true%d" % i]) < 1e-9 for i in range(1, 5)], axis=0)


def faulted_with(d, bit, after, within, report_lag=0.1 + 0.021):
    """The plant's bridges open within `within` s of `after` (CSV rows every
    10 ms), HEARTBEAT (every 100 ms of the node's ticks) says FAULT with the
    bit within report_lag, latched to the end, and the node reports its
    motor voltages as 0 from then on."""
    rows = d["t"] >= after
    t_off = first(d, bridges_off(d) & rows)
    assert t_off is not None, "bridges never opened"
    assert t_off - after <= within + 0.011, "bridges open only %.3f s after %.3f s" % (t_off - after, after)
    t = first(d, (d["state"] == FAULT) & ((d["faults"].astype(int) & bit) != 0) & rows)
    assert t is not None, "no FAULT with bit 0x%x (faults seen 0x%x)" % (bit, bits(d, "faults"))
    assert t - t_off <= report_lag, "HEARTBEAT reported the FAULT %.3f s late" % (t - t_off)
    later = d["t"] >= t
    assert np.all(d["state"][later] == FAULT), "left FAULT without clear_faults"
    assert np.all(bridges_off(d)[later]) and np.all(motors_off(d)[later]), "driven in FAULT"
    return t_off


def on_track(d, t0=2.0, t1=6.0, tol=0.01):
    assert bits(d, "faults") == 0, "a fault was latched: 0x%x" % bits(d, "faults")
    rows = (d["t"] > t0) & (d["t"] < t1)
    err = np.abs(d["vx_true"][rows] - VX).max()
    assert err < tol, "base off its command by %.4f m/s" % err
    return err


def rebooted_safe(d, t_reset, t_boot):
    """Reset at t_reset: bridges coast from then; the node is silent until
    it boots at t_boot; then IDLE with RESET_CAUSE, no fault, the host's
    twists refused, the base coasts to rest and stays there."""
    silent = (d["t"] > t_reset + 0.002) & (d["t"] < t_boot)
    if silent.any():
        assert np.ptp(d["hb_counter"][silent]) == 0, "HEARTBEAT while in reset"
    later = d["t"] > t_boot + 0.15  # the first HEARTBEAT after boot
    assert np.all(d["state"][later] == IDLE), "not IDLE after the reboot: %s" % set(d["state"][later])
    assert np.all(d["warnings"][later].astype(int) & W_RESET_CAUSE), "RESET_CAUSE not reported"
    assert bits(d, "faults", later) == 0, "a fault after the reboot"
    assert np.all(motors_off(d)[later]), "motors driven after the reboot"
    assert d["rej_state"][-1] > 100, "the host's twists were not refused (rej_state %d)" % d["rej_state"][-1]
    rest = d["t"] > t_boot + 1.5
    v = np.abs(d["vx_true"][rest]).max()
    assert v < 0.005, "the base moves after the reset: %.4f m/s" % v
    return v


# ---- ticks that take too long ----------------------------------------------------

def test_ticks_of_2_to_5_ms_trip_tick():
    """A tick of 2 ms at a 1 ms period misses one tick each time: the third
    in a row trips (more than one in 16); from 3 ms on two are missed at
    once (the tick did not come within two periods): at once."""
    for ms, within in ((2, 0.006), (3, 0.003), (5, 0.005)):
        d = run("tick-overrun:%g@3+0.05" % ms)
        # the node's ticks come every ms ms until 3.05 s: its 100-tick
        # HEARTBEAT period is longer in real time meanwhile
        t = faulted_with(d, F_TICK, 3.0, within, report_lag=0.05 + 0.121)
        print("     ticks of %g ms: FAULT TICK, motors off by %.3f s" % (ms, t - 3.0))


def test_sustained_1_5_ms_ticks_trip_tick():
    # 1.5 ms of work per 1 ms tick: the loop falls behind, one tick in two
    # is lost, which is more than one in 16.
    d = run("tick-overrun:1.5@3+0.1")
    faulted_with(d, F_TICK, 3.0, 0.03, report_lag=0.1 + 0.121)


def test_a_single_long_tick_is_tolerated():
    """One tick of 1.9 ms (the next one starts late) or 2.5 ms (one tick
    lost), or two of them 0.1 s apart: within the margin, no fault. The
    lost tick is a period the node's speed measurement does not see: a
    one-tick disturbance the speed loop corrects."""
    worst = 0.0
    for faults in (("tick-overrun:1.9@3+0.001",), ("tick-overrun:2.5@3+0.001",),
                   ("tick-overrun:2.5@3+0.001", "tick-overrun:2.5@3.1+0.001")):
        d = run(*faults)
        worst = max(worst, on_track(d, t1=3.0), on_track(d, t0=3.0, t1=3.3, tol=0.03),
                    on_track(d, t0=3.3, tol=0.002))
    print("     single long ticks: |vx - 0.3| <= %.4f m/s, no fault" % worst)


def test_tick_jitter_is_tolerated():
    """Each tick off its instant by up to +-0.45 ms (45 % of the period),
    uniformly: the speed measurement sees the error as noise, the observer
    filters it; no fault, the base on its command, odometry as exact as
    without jitter (it counts encoder edges, not time)."""
    clean = run()
    d = run("tick-jitter:450@1")
    err = on_track(d, tol=0.01)
    e_clean = np.hypot(clean["x"][-1] - clean["x_true"][-1], clean["y"][-1] - clean["y_true"][-1])
    e = np.hypot(d["x"][-1] - d["x_true"][-1], d["y"][-1] - d["y_true"][-1])
    assert e < e_clean + 0.002, "odometry error %.4f m with jitter, %.4f m without" % (e, e_clean)
    print("     +-0.45 ms jitter: |vx - 0.3| <= %.4f m/s, odometry error %.4f m (%.4f without)"
          % (err, e, e_clean))


# ---- a main loop that stops ---------------------------------------------------------

def test_short_stall_trips_tick():
    """50 ms without the loop (less than the watchdog's 75 ms): the bridges
    keep their last duty meanwhile (the PWM runs on), so the base goes on
    moving; when the loop is back, 49 ticks were missed: FAULT TICK."""
    d = run("hang@3+0.05")
    during = (d["t"] > 3.01) & (d["t"] < 3.045)
    assert np.all(np.abs(d["vx_true"][during] - VX) < 0.01), "the base stopped during the stall"
    faulted_with(d, F_TICK, 3.05, 0.002)
    assert not bits(d, "warnings") & W_RESET_CAUSE and "sim_board: reset" not in d.stderr, "reset"


def test_stall_beyond_the_watchdog_resets_and_comes_back_safe():
    d = run("hang@3+0.5")
    assert "reset (watchdog" in d.stderr, d.stderr
    # 75 ms after the last kick (the tick at 3.000 s) the IWDG resets
    t_reset = 3.0 + IWDG_S
    moving = (d["t"] > 3.01) & (d["t"] < t_reset - 0.005)
    assert np.all(np.abs(d["vx_true"][moving] - VX) < 0.01), "the base stopped before the reset"
    v = rebooted_safe(d, t_reset, t_reset + 0.001)
    print("     hang of 0.5 s: reset at %.3f s, IDLE with RESET_CAUSE, at rest (%.1g m/s)"
          % (t_reset, v))


# ---- the supply --------------------------------------------------------------------

def test_brownout_resets_and_reports_the_cause():
    d = run("supply-sag:5@3+0.2")
    assert "reset (brown-out)" in d.stderr, d.stderr
    # the tick after the drop resets; the board boots once the supply is back
    rebooted_safe(d, 3.001, 3.2)


def test_undervoltage_above_the_brownout_level_latches():
    d = run("supply-sag:8@3+0.5")
    faulted_with(d, F_UNDERVOLTAGE, 3.0, 0.005)  # 5 ticks below (debounce)
    assert "sim_board: reset" not in d.stderr and not bits(d, "warnings") & W_RESET_CAUSE, \
        "reset above 7 V"


def test_undervoltage_then_brownout():
    """12 V (UNDERVOLTAGE latched, bridges off), then 5 V for 0.2 s: the
    reset wipes the latch with the RAM; the node boots when the supply is
    back (the plant's one sag window ends at 3.5 s: 24 V), IDLE with
    RESET_CAUSE, which is what tells the host."""
    d = run("supply-sag:12@3+1", "supply-sag:5@3.3+0.2")
    faulted_with_before = (d["t"] > 3.11) & (d["t"] < 3.29)
    assert np.all(d["state"][faulted_with_before] == FAULT)
    assert np.all(d["faults"][faulted_with_before].astype(int) & F_UNDERVOLTAGE)
    rebooted_safe(d, 3.301, 3.5)


# ---- a flooded bus -----------------------------------------------------------------

def test_flood_below_our_priority_costs_only_blocked_telemetry():
    """Another node's id 0x6F2 back to back: the host's TWIST_CMD (0x0F1)
    wins every arbitration, our acceptance filter drops the flood; only
    our frames with a higher id than the flood lose: BUS_STATUS (0x771, one
    per 100 ms: 10 in the second) and, with CANopen on (the default), the
    heartbeats of its five node-ids (0x700 + id, one per 1000 ms each:
    docs/canopen.md), counted in DIAG tx_dropped."""
    for canopen, want in ((1, 10 + 5), (0, 10)):
        d = run("can-flood:0x6F2@3+1", sets=("canopen_enable=%d" % canopen,))
        on_track(d, tol=0.002)
        assert d["cmd_timeouts"].max() == 0 and d["rx_overflow"].max() == 0
        assert d["tx_dropped"][-1] == want, \
            "CANopen %d: tx_dropped %d, want %d" % (canopen, d["tx_dropped"][-1], want)


def test_flood_above_our_priority_stops_the_base_and_says_why_after():
    """Id 0x001 back to back: nothing of ours gets on the bus. The host's
    twists never arrive, so the watchdog stops the base; the node cannot
    say so while the flood lasts (its frames lose too), and says it after:
    DIAG cmd_timeouts 1, tx_dropped saturated at 255 (830 frames/s for 1 s).
    The next twist after the flood resumes the motion."""
    d = run("can-flood:0x001@3+1")
    stopped = (d["t"] > 3.0 + STOP_S + 0.05) & (d["t"] < 4.0)
    assert np.abs(d["vx_true"][stopped]).max() < 0.02, "the base did not stop"
    during = (d["t"] > 3.02) & (d["t"] < 3.99)
    assert np.ptp(d["w1"][during]) == 0.0 and np.ptp(d["w_true1"][during]) > 1.0, \
        "telemetry got through the flood"
    assert bits(d, "faults") == 0
    after = d["t"] > 4.2
    assert d["cmd_timeouts"][after].min() == 1 and d["tx_dropped"][after].min() == 255
    back = (d["t"] > 5.2) & (d["t"] < 6.0)
    assert np.abs(d["vx_true"][back] - VX).max() < 0.01, "did not resume after the flood"


def test_flood_through_our_filter_is_drained_at_the_default_tick():
    """A twin with our node id sends 0x771 (our BUS_STATUS id) back to back:
    it passes the filter, 4 frames per 1 ms tick against the 16 the node
    takes: no overflow, every frame refused as an unknown code (DIAG
    rej_unknown, saturating at 255; CMD_REJECTED), motion unaffected."""
    d = run("can-flood:0x771@3+1")
    on_track(d, tol=0.002)
    assert d["rx_overflow"].max() == 0 and d["cmd_timeouts"].max() == 0
    assert d["rej_unknown"][-1] == 255
    during = (d["t"] > 3.2) & (d["t"] < 4.0)
    assert bits(d, "warnings", during) & W_CMD_REJECTED


def test_flood_through_our_filter_at_a_10_ms_tick():
    """At a 10 ms tick the same flood brings 40 frames per tick against 16
    taken and 32 queued: the queue overflows (DIAG rx_overflow), commands
    are lost at random. Either they get through, or the watchdog stops the
    base and says so: the base never slows down without CMD_TIMEOUT."""
    d = run("can-flood:0x771@3+1", sets=("control_period_us=10000",))
    assert bits(d, "faults") == 0
    assert d["rx_overflow"][-1] > 0, "no receive overflow counted"
    slow = np.nonzero((d["t"] > 3.0) & (d["t"] < 4.5) & (d["vx_true"] < VX - 0.05))[0]
    warned = d["t"][(d["warnings"].astype(int) & W_CMD_TIMEOUT) != 0]
    for i in slow:
        assert np.any((warned <= d["t"][i]) & (warned >= d["t"][i] - 0.7)), \
            "slowed down at %.2f s without CMD_TIMEOUT" % d["t"][i]
    if len(slow):
        assert d["cmd_timeouts"][-1] > 0
    print("     10 ms tick, flood through the filter: rx_overflow %d, %d watchdog stops, "
          "min vx %.3f m/s" % (d["rx_overflow"][-1], d["cmd_timeouts"][-1],
                               d["vx_true"][(d["t"] > 3) & (d["t"] < 4)].min()))


TESTS = [v for k, v in sorted(globals().items()) if k.startswith("test_")]

if __name__ == "__main__":
    run_tests("overload", TESTS)
