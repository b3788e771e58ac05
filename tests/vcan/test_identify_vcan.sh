#!/usr/bin/env bash
# agvctl identify against the firmware (agv_sim on vcan0, real time) with a
# mismatched plant on the jack stand: every motor off the preset by up to
# 25 % (its own factors), Coulomb friction the preset does not have, W3's
# leads swapped. Runs inside sim_host/vcan/with-vcan
# (tests/vcan/run_firmware_suite.sh). Truth: the plant's preset values
# (agv_sim --dump-params --json) times the factors given here. The last line
# is 'N passed, M failed'.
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

# Per wheel: R L Ke Kt J b (factors on the preset) and Tc [N m]; Kt moves with
# Ke (the identification keeps the prior's Kt/Ke: docs/identification.md).
FACTORS="1.2 0.85 0.9 0.9 1.2 0.8 0.5
0.8 1.2 1.15 1.15 0.85 1.2 0.6
1.1 1.1 1.2 1.2 0.75 1.25 0.4
0.9 0.8 0.8 0.8 1.25 0.9 0.45"
args=()
w=1
while read -r r l ke kt j b tc; do
  args+=(--mismatch "R:$w=$r" --mismatch "L:$w=$l" --mismatch "Ke:$w=$ke" --mismatch "Kt:$w=$kt"
         --mismatch "J:$w=$j" --mismatch "b:$w=$b" --mismatch "Tc:$w=$tc")
  w=$((w + 1))
done <<<"$FACTORS"

"$SIM" --dump-params --json >"$tmp/dump.json"
# cmd_timeout_ms 500: inside User-Mode Linux the real-time simulation falls
# behind by up to ~0.1 s now and then and catches up at once, which a 100 ms
# keep-alive would (rightly) take for a silent host.
start_sim() {
  nice -n -10 "$SIM" --can vcan0 --jack-stand --current-noise 0.05 --reverse-motor 3 \
    --set cmd_timeout_ms=500 "${args[@]}" "$@" 2>>"$tmp/sim.log" &
  sim_pid=$!
  sleep 0.5
}
stop_sim() { kill "$sim_pid" 2>/dev/null; wait "$sim_pid" 2>/dev/null; sim_pid=; tail -n 1 "$tmp/sim.log"; }

# ---- a whole run ------------------------------------------------------------------
start_sim
"$CTL" identify >"$tmp/identify.txt" 2>&1
rc=$?
cat "$tmp/identify.txt"
expect "agvctl identify exits 0 (got $rc)" test "$rc" -eq 0
/usr/bin/python3 - "$tmp/identify.txt" "$tmp/dump.json" "$FACTORS" >"$tmp/check.txt" <<'PY'
import json, re, sys
text = open(sys.argv[1]).read()
plant = json.load(open(sys.argv[2]))["plant"]
factors = [list(map(float, l.split())) for l in sys.argv[3].strip().splitlines()]
base = {"R": plant["motor_r_ohm"], "L": plant["motor_l_h"], "Ke": plant["motor_ke_v_s_rad"],
        "Kt": plant["motor_kt_nm_a"], "J": plant["motor_j_kg_m2"], "b": plant["motor_b_nm_s_rad"]}
limit = {"R": 0.03, "L": 0.10, "Ke": 0.03, "Kt": 0.03, "J": 0.03, "b": 0.10, "Tc": 0.10}
order = ["R", "L", "Ke", "Kt", "J", "b"]
rows = {}
for line in text.splitlines():
    m = re.match(r"^(R|L|Ke|Kt|J|b|Tc)\s+", line)
    if m:
        cells = re.findall(r"(-?[0-9.eE+-]+)\s+\(\s*([0-9.]+) %\)", line)
        rows[m.group(1)] = [(float(v), float(q)) for v, q in cells]
for item, lim in limit.items():
    vals = rows.get(item, [])
    if len(vals) != 4:
        print("FAIL table row %s has %d wheel values" % (item, len(vals)))
        continue
    for k in range(4):
        if item == "Tc":
            truth = factors[k][6]
        elif item == "J":
            truth = base["J"] * factors[k][4] + plant["wheel_inertia_kg_m2"]
        else:
            truth = base[item] * factors[k][order.index(item)]
        err = abs(vals[k][0] - truth) / truth
        print("%s W%d %s = %.6g, true %.6g: error %.3f %% (<= %g %%), quality %.3f %%"
              % ("PASS" if err <= lim else "FAIL", k + 1, item, vals[k][0], truth, 100 * err,
                 100 * lim, vals[k][1]))
ok = re.search(r"W3: REVERSED", text) and not re.search(r"W[124]: ", text)
print("%s only W3 reported, as REVERSED" % ("PASS" if ok else "FAIL"))
print("%s motor_polarity_mask 0 -> 4" % ("PASS" if "motor_polarity_mask 0 -> 4" in text else "FAIL"))
# each wheel's own rows hold its own identified model, and a tuned Kp
for row, item in (("wK_motor_r_ohm", "R"), ("wK_motor_ke_v_s_rad", "Ke")):
    line = next((l for l in text.splitlines() if l.startswith(row + " ")), "")
    cells = line.split()[1:5]
    vals = rows.get(item, [])
    for k in range(4):
        try:
            own = float(cells[k])
            ok = len(vals) == 4 and abs(own - vals[k][0]) <= 1e-3 * abs(vals[k][0])
        except (IndexError, ValueError):
            own, ok = float("nan"), False
        print("%s W%d %s = %.6g, its identified %s" % ("PASS" if ok else "FAIL", k + 1, row, own, item))
line = next((l for l in text.splitlines() if l.startswith("wK_pid_kp ")), "")
cells = line.split()[1:5]
print("%s every wheel has its own Kp (%s)" % ("PASS" if len(cells) == 4 and "common" not in cells else "FAIL", " ".join(cells)))
PY
while read -r line; do
  case "$line" in
    PASS*) ok "${line#PASS }" ;;
    *) bad "${line#FAIL }" ;;
  esac
done <"$tmp/check.txt"
out=$("$CTL" get motor_polarity_mask 2>&1)
expect "the correction is live ($out)" grep -q "motor_polarity_mask = 4" <<<"$out"
"$CTL" monitor --duration 0.3 --csv "$tmp/mon.csv" --quiet >/dev/null
st=$(/usr/bin/python3 -c "import csv,sys; r=[x['HEARTBEAT.state'] for x in csv.DictReader(open(sys.argv[1])) if x.get('HEARTBEAT.state')]; print(r[-1] if r else 'nan')" "$tmp/mon.csv")
expect "back in IDLE after identify (state $st)" test "$st" = 1
stop_sim

# ---- an abort: the e-stop input in the middle (1.5 s of simulated time) --------------
# (The e-stop input rather than `agvctl estop`: a second sender's MODE_CMD must
# fit the keep-alive's alive counter, docs/identification.md.)
start_sim --fault estop@1.5+0.5
"$CTL" identify >"$tmp/abort.txt" 2>&1
rc=$?
cat "$tmp/abort.txt"
expect "estop during identify: agvctl exits 1 (got $rc)" test "$rc" -eq 1
expect "estop during identify: reported as aborted (estop)" grep -q "aborted (estop)" "$tmp/abort.txt"
out=$("$CTL" get motor_polarity_mask 2>&1)
expect "estop during identify: no results applied ($out)" grep -q "motor_polarity_mask = 0" <<<"$out"
stop_sim

echo "identify: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
