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

# One CPU inside User-Mode Linux: the controller and its commander come
# first; the recorders have large socket buffers so they lose nothing.
candump -L -r 8000000 vcan0 > "$OUT/candump.log" &
dump_pid=$!
nice -n -10 build/host/agv_sim --can vcan0 --log "$OUT/sim.csv" 2> "$OUT/agv_sim.log" &
sim_pid=$!
sleep 0.5
nice -n 5 build/host/agvctl monitor --csv "$OUT/telemetry.csv" --quiet > "$OUT/monitor.log" 2>&1 &
mon_pid=$!

echo "demo: driving '$SCENARIO' over vcan0 (30 s, real time)"
nice -n -10 build/host/agvctl drive "$SCENARIO" | tee "$OUT/drive.log"
sleep 0.5
kill -INT "$mon_pid" "$sim_pid" 2>/dev/null || true
wait "$mon_pid" "$sim_pid" 2>/dev/null || true
kill "$dump_pid" 2>/dev/null || true
wait "$dump_pid" 2>/dev/null || true
tail -n 1 "$OUT/agv_sim.log"
