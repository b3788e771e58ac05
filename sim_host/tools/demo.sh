#!/usr/bin/env bash
# The main job (make demo), run inside sim_host/vcan/with-vcan: the firmware in host
# simulation on vcan0, in real time, driven over CAN through the paper's
# turning scenario by agvctl. Records the bus (candump -L), the decoded
# telemetry, the simulator's log with the plant's truth, and draws plots.
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${DEMO_OUT:-out/demo}
SCENARIO=${DEMO_SCENARIO:-turning:left}
mkdir -p "$OUT"
rm -f "$OUT"/*.png "$OUT"/*.csv "$OUT"/*.log

# wait_for WHAT TEST...: polls TEST for up to 5 s.
wait_for() {
    local what=$1 i
    shift
    for i in $(seq 1 100); do
        "$@" && return 0
        sleep 0.05
    done
    echo "demo: $what did not come up" >&2
    return 1
}
has_socket() { ls -l "/proc/$1/fd" 2>/dev/null | grep -q 'socket:'; }

# The recorders start first and see the simulator's first frame. One CPU
# inside User-Mode Linux: the controller and its commander come first, the
# recorders have large socket buffers so they lose nothing while they wait.
# candump is not stopped by a signal (it would exit with frames still queued
# on its socket): -T ends it once the bus has been silent for 2 s, after it
# has written everything.
candump -L -T 2000 -r 8000000 vcan0 > "$OUT/candump.log" &
dump_pid=$!
nice -n 5 build/host/agvctl monitor --csv "$OUT/telemetry.csv" --quiet > "$OUT/monitor.log" 2>&1 &
mon_pid=$!
wait_for candump has_socket "$dump_pid"
wait_for "agvctl monitor" test -e "$OUT/telemetry.csv" # opened once its filters are set
sleep 0.1
nice -n -10 build/host/agv_sim --can vcan0 --log "$OUT/sim.csv" 2> "$OUT/agv_sim.log" &
sim_pid=$!
sleep 0.5 # the controller boots into IDLE

echo "demo: driving '$SCENARIO' over vcan0 (30 s, real time)"
nice -n -10 build/host/agvctl drive "$SCENARIO" | tee "$OUT/drive.log"
# Disabled at the end, the base coasts: keep recording until it stands still.
if ! build/host/agvctl wait-rest --timeout 10000 | tee -a "$OUT/drive.log"; then
    echo "demo: warning: the base did not come to rest; the logs end while it moves"
fi
kill -INT "$sim_pid" 2>/dev/null || true
wait "$sim_pid" 2>/dev/null || true
# The bus is silent now: candump ends by itself (bounded wait), then the
# monitor, which records what its socket still holds when interrupted.
for i in $(seq 1 100); do
    kill -0 "$dump_pid" 2>/dev/null || break
    sleep 0.1
done
kill -INT "$dump_pid" 2>/dev/null || true
wait "$dump_pid" 2>/dev/null || true
kill -INT "$mon_pid" 2>/dev/null || true
wait "$mon_pid" 2>/dev/null || true
tail -n 1 "$OUT/agv_sim.log"

# Every frame on the bus was sent or received by the simulator: both
# recorders must hold exactly that many.
sim_rx=$(tail -n 1 "$OUT/agv_sim.log" | sed -n 's/.* rx \([0-9]*\), tx [0-9]* frames.*/\1/p')
sim_tx=$(tail -n 1 "$OUT/agv_sim.log" | sed -n 's/.* rx [0-9]*, tx \([0-9]*\) frames.*/\1/p')
n_dump=$(wc -l < "$OUT/candump.log")
# agvctl monitor's kernel filter takes protocol v1 frames of node 1 only
# (id & 0x077 == 0x071, docs/can-protocol.md); the CANopen heartbeats of
# the drives (0x700 + their node-ids) reach candump but not the monitor.
n_v1=$(awk '
    function hex(s,   i, n) { n = 0; s = toupper(s)
        for (i = 1; i <= length(s); i++) n = n * 16 + index("0123456789ABCDEF", substr(s, i, 1)) - 1
        return n }
    { id = hex(substr($3, 1, index($3, "#") - 1)); if (id % 8 == 1 && int(id / 16) % 8 == 7) n++ }
    END { print n + 0 }' "$OUT/candump.log")
n_mon=$(sed -n 's/^monitor: \([0-9]*\) frames.*/\1/p' "$OUT/monitor.log")
echo "demo: frames: agv_sim sent ${sim_tx:-?} + received ${sim_rx:-?}; candump.log ${n_dump}" \
    "(${n_v1} of protocol v1, node 1), agvctl monitor ${n_mon:-?}"
if [ -z "$sim_tx" ] || [ -z "$sim_rx" ] || [ "$n_dump" != $((sim_tx + sim_rx)) ] ||
    [ "${n_mon:-0}" != "$n_v1" ]; then
    echo "demo: warning: a recorder did not get every frame of the bus"
fi
