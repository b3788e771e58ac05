#!/usr/bin/env bash
# Runs inside sim_host/vcan/with-vcan: the firmware (agv_sim) on vcan0, driven by
# the Python/DBC host and by agvctl, and its CAN controller fed error frames
# (test_can_errors.py). The last line sums them.
set -uo pipefail
cd "$(dirname "$0")/../.."
passed=0 failed=0
for suite in "/usr/bin/python3 tests/vcan/test_firmware_vcan.py" "tests/vcan/test_firmware_agvctl.sh" \
             "/usr/bin/python3 tests/vcan/test_can_errors.py" "tests/vcan/test_identify_vcan.sh"; do
  out=$($suite 2>&1); rc=$?
  printf '%s\n' "$out"
  line=$(printf '%s\n' "$out" | grep -E '[0-9]+ passed, [0-9]+ failed' | tail -n 1)
  p=$(sed -E 's/.* ([0-9]+) passed.*/\1/' <<<"$line"); f=$(sed -E 's/.* ([0-9]+) failed.*/\1/' <<<"$line")
  [ -n "$line" ] || { p=0; f=1; echo "run_firmware_suite: $suite printed no summary (exit $rc)"; }
  [ "$rc" -eq 0 ] || [ "$f" -gt 0 ] || f=1
  passed=$((passed + p)); failed=$((failed + f))
done
echo "vcan: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
