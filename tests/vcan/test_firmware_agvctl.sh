#!/usr/bin/env bash
# The firmware (agv_sim on vcan0) driven by agvctl, as an integrator would.
# Runs inside sim_host/vcan/with-vcan (tests/vcan/run_firmware_suite.sh). The last
# line is 'N passed, M failed'.
set -uo pipefail
cd "$(dirname "$0")/../.."
SIM=build/host/agv_sim
CTL=build/host/agvctl
tmp=$(mktemp -d)
passed=0 failed=0
sim_pid=

cleanup() { [ -n "$sim_pid" ] && kill "$sim_pid" 2>/dev/null; wait 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT

ok()   { passed=$((passed + 1)); echo "PASS $1"; }
bad()  { failed=$((failed + 1)); echo "FAIL $1"; }
expect() { local name=$1; shift; if "$@"; then ok "$name"; else bad "$name"; fi; }

start_sim() {
  nice -n -10 "$SIM" --can vcan0 --nv "$tmp/nv.bin" 2>>"$tmp/sim.log" &
  sim_pid=$!
  sleep 0.5
}

# Latest value of column COL in a monitor CSV.
last_col() {
  /usr/bin/python3 - "$1" "$2" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
vals = [r[sys.argv[2]] for r in rows if r.get(sys.argv[2], "") != ""]
print(vals[-1] if vals else "nan")
PY
}
near() { /usr/bin/python3 -c "import sys; a,b,t=map(float,sys.argv[1:]); sys.exit(0 if abs(a-b)<=t else 1)" "$@"; }

start_sim

out=$("$CTL" get cmd_timeout_ms 2>&1)
expect "get reads the default command timeout ($out)" grep -q "cmd_timeout_ms = 100" <<<"$out"

# MODE_CMD frames of separate invocations: fixed, different alive counters (a
# counter taken from the clock repeats the last one 1 time in 16, and the
# controller rightly rejects a repeated frame)
"$CTL" --counter 1 enable >/dev/null
"$CTL" twist 0.3 0 0 --rate 50 --duration 2 >/dev/null &
twist_pid=$!
sleep 1.2
"$CTL" monitor --duration 0.5 --csv "$tmp/mon.csv" --quiet >/dev/null
wait "$twist_pid"
w1=$(last_col "$tmp/mon.csv" WHEEL_SPEED.w1)
w3=$(last_col "$tmp/mon.csv" WHEEL_SPEED.w3)
st=$(last_col "$tmp/mon.csv" HEARTBEAT.state)
# W1 = vx / r = 3.937 rad/s, W3 = -W1 (paper sign pattern)
expect "twist 0.3 m/s: W1 = $w1 rad/s (want 3.937)" near "$w1" 3.937 0.1
expect "twist 0.3 m/s: W3 = $w3 rad/s (want -3.937)" near "$w3" -3.937 0.1
expect "state ENABLED while driving ($st)" near "$st" 2 0

expect "set cmd_timeout_ms 300" "$CTL" set cmd_timeout_ms 300
out=$("$CTL" get cmd_timeout_ms 2>&1)
expect "read back 300 ($out)" grep -q "cmd_timeout_ms = 300" <<<"$out"
out=$("$CTL" set cmd_timeout_ms 1e9 --force 2>&1); rc=$?
expect "out-of-range write refused by the controller (rc $rc: $out)" test "$rc" -ne 0

"$CTL" --counter 2 estop >/dev/null
"$CTL" monitor --duration 0.4 --csv "$tmp/estop.csv" --quiet >/dev/null
st=$(last_col "$tmp/estop.csv" HEARTBEAT.state)
faults=$(last_col "$tmp/estop.csv" HEARTBEAT.faults)
expect "estop latches FAULT (state $st, faults $faults)" near "$st" 3 0
"$CTL" --counter 3 clear >/dev/null
"$CTL" monitor --duration 0.4 --csv "$tmp/clear.csv" --quiet >/dev/null
st=$(last_col "$tmp/clear.csv" HEARTBEAT.state)
expect "clear_faults returns to IDLE (state $st)" near "$st" 1 0

"$CTL" disable >/dev/null
expect "save in IDLE" "$CTL" save
kill "$sim_pid"; wait "$sim_pid" 2>/dev/null; sim_pid=
start_sim
out=$("$CTL" get cmd_timeout_ms 2>&1)
expect "saved value survives a restart ($out)" grep -q "cmd_timeout_ms = 300" <<<"$out"

if [ "$failed" -ne 0 ]; then echo "--- agv_sim log"; cat "$tmp/sim.log"; fi
echo "agvctl firmware: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
