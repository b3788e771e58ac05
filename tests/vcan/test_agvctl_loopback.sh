#!/usr/bin/env bash
# agvctl against a real (virtual) SocketCAN bus with candump as the only
# peer: the exact bytes of its frames (CRC checked by an independent Python
# implementation of CRC-8/SAE-J1850), node ids, timeouts and error messages.
#
# Run it directly: it re-invokes itself once inside sim_host/vcan/with-vcan (one
# UML boot, ~4 s, when the host kernel has no vcan). Environment: AGVCTL
# (default build/host/agvctl), PY (default /usr/bin/python3),
# WITH_VCAN_IFACE (default vcan0). The last line is "N passed, M failed";
# exit status 0 when nothing failed.
set -uo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd -P)
agvctl=${AGVCTL:-$root/build/host/agvctl}
case $agvctl in /*) ;; *) agvctl=$root/$agvctl ;; esac
py=${PY:-/usr/bin/python3}
iface=${WITH_VCAN_IFACE:-vcan0}
iface=${iface%% *}

# ---------------------------------------------------------------- outer --
if [ "${AGVCTL_LOOPBACK_INNER:-0}" != 1 ]; then
    if [ ! -x "$agvctl" ]; then
        echo "FAIL - $agvctl not built (make build/host/agvctl)"
        echo "0 passed, 1 failed"
        exit 1
    fi
    log=$(mktemp "${TMPDIR:-/tmp}/agvctl_loopback.XXXXXX")
    rc=0
    AGVCTL_LOOPBACK_INNER=1 AGVCTL=$agvctl PY=$py \
        "$root/sim_host/vcan/with-vcan" bash "$root/tests/vcan/test_agvctl_loopback.sh" | tee "$log" || rc=$?
    last=$(tail -n 1 "$log")
    rm -f -- "$log"
    if ! [[ $last =~ ^[0-9]+\ passed,\ [0-9]+\ failed$ ]]; then
        echo "FAIL - with-vcan run ended without a summary (exit $rc)"
        echo "0 passed, 1 failed"
        exit 1
    fi
    exit "$rc"
fi

# ---------------------------------------------------------------- inner --
tmp=$(mktemp -d "${TMPDIR:-/tmp}/agvctl_loopback.XXXXXX")
dump_pid=
cleanup() {
    if [ -n "$dump_pid" ]; then kill "$dump_pid" 2>/dev/null; wait "$dump_pid" 2>/dev/null; fi
    rm -rf -- "$tmp"
}
trap cleanup EXIT
cd "$tmp" || exit 1

. "$root/tests/vcan/report.sh"

# run NAME CMD...: stdout/stderr into NAME.out/NAME.err, status into $rc
run() {
    local name=$1
    shift
    rc=0
    "$@" >"$name.out" 2>"$name.err" || rc=$?
}

# Frame check with the tests' own CRC-8/SAE-J1850 (tests/support, independent
# of the C codec): e2e_check FRAME (candump -L "ID#HEX") prints "ok" or the reason.
printf 'import sys\nsys.path.insert(0, "%s/tests/support")\n' "$root" >e2e.py
cat >>e2e.py <<'EOF'
from crc8_j1850 import crc8_j1850 as crc8

if sys.argv[1] == "selftest":
    print("ok" if crc8(b"123456789") == 0x4B else "crc8 check value wrong")
    sys.exit(0)
ident, hexdata = sys.argv[1].split("#")
ident = int(ident, 16)
data = bytes.fromhex(hexdata)
crc_index = len(data) - 1   # MODE (dlc 3), TWIST and WHEEL (dlc 8): last byte
body = bytes([ident & 0xFF, ident >> 8]) + data[:crc_index]
want = crc8(body)
print("ok" if data[crc_index] == want else "crc 0x%02X, want 0x%02X" % (data[crc_index], want))
EOF
e2e_check() { "$py" e2e.py "$1"; }

# candump -L logs "(time) IFACE ID#HEX". Start/stop are synchronised with
# sentinel frames (ids 0x123/0x124, not protocol ids) so no frame is missed.
dump_start() {
    dumpfile=$1.dump
    candump -L "$iface" >"$dumpfile" 2>"$1.dumperr" &
    dump_pid=$!
    local i
    for i in $(seq 1 100); do
        cansend "$iface" 123#AA
        grep -q ' 123#AA$' "$dumpfile" && return 0
        sleep 0.05
    done
    echo "candump did not start" >&2
    return 1
}
# dump_stop: prints the frames ("ID#HEX") seen between the sentinels.
dump_stop() {
    local i
    for i in $(seq 1 100); do
        cansend "$iface" 124#BB
        grep -q ' 124#BB$' "$dumpfile" && break
        sleep 0.05
    done
    kill "$dump_pid" 2>/dev/null
    wait "$dump_pid" 2>/dev/null
    dump_pid=
    awk '/ 123#AA$/ { n = 0; delete f; next }
         / 124#BB$/ { for (i = 1; i <= n; i++) print f[i]; exit }
         { f[++n] = $3 }' "$dumpfile"
}

now_ms() { date +%s%3N; }

# --------------------------------------------------------------------------
# 0. the independent CRC reproduces the CRC-8/SAE-J1850 check value
if [ "$(e2e_check selftest)" = ok ]; then ok "python CRC-8/SAE-J1850 check value 0x4B"; else bad "python CRC self-test"; fi

# 1. twist 0.5 0 0: one TWIST_CMD for node 1, id 0x0F1, vx = 5000 (0x1388)
dump_start t1 || exit 1
t_before=$(now_ms)
run t1 "$agvctl" --iface "$iface" twist 0.5 0 0
t_after=$(now_ms)
dump_stop >t1.frames
if [ $rc = 0 ] && [ "$(wc -l <t1.frames)" = 1 ] && grep -Eq '^0F1#8813000000000[0-9A-F][0-9A-F]{2}$' t1.frames &&
    [ "$(e2e_check "$(cat t1.frames)")" = ok ]; then
    ok "twist 0.5 0 0 -> exactly one frame $(cat t1.frames) (counter nibble, CRC verified)"
else
    bad "twist 0.5 0 0 (rc=$rc)" t1.frames t1.out t1.err
fi
# the counter nibble is (ms since epoch) & 15 at some moment of the run
# ("0F1#" + 12 hex digits, then byte 6 = frame bit << 4 | counter: char 18)
ctr=$((16#$(cut -c 18 t1.frames 2>/dev/null || echo 0)))
if [ $((t_after - t_before)) -ge 16 ]; then
    echo "skip - counter nibble $ctr vs the clock: agvctl took $((t_after - t_before)) ms (>= 16), every nibble is consistent"
else
    found=0
    for ((t = t_before; t <= t_after; t++)); do
        [ $((t & 15)) = "$ctr" ] && found=1
    done
    if [ $found = 1 ]; then ok "twist counter nibble $ctr = (ms & 15) during the run"; else bad "counter $ctr not (ms & 15) in [$t_before, $t_after]" t1.frames; fi
fi

# 2. explicit counter, negative values, world frame bit
dump_start t2 || exit 1
run t2a "$agvctl" --iface "$iface" --counter 3 twist -0.5 0.25 -1
rc_a=$rc
run t2b "$agvctl" --iface "$iface" twist 0.5 0 0 --world --counter 15
rc_b=$rc
dump_stop >t2.frames
f1=$(sed -n 1p t2.frames)
f2=$(sed -n 2p t2.frames)
# vx -5000 = 0xEC78, vy 2500 = 0x09C4, wz -10000 = 0xD8F0; byte 6: counter | frame << 4
if [ $rc_a = 0 ] && [ $rc_b = 0 ] && [ "$(wc -l <t2.frames)" = 2 ] &&
    [[ $f1 =~ ^0F1#78ECC409F0D803[0-9A-F]{2}$ ]] && [[ $f2 =~ ^0F1#8813000000001F[0-9A-F]{2}$ ]] &&
    [ "$(e2e_check "$f1")" = ok ] && [ "$(e2e_check "$f2")" = ok ]; then
    ok "--counter 3 twist -0.5 0.25 -1 -> $f1; --world --counter 15 -> $f2"
else
    bad "signed twist / world bit / --counter (rc=$rc_a,$rc_b)" t2.frames t2a.err t2b.err
fi

# 3. --node 2 estop: MODE_CMD id 0x072, mode 2, dlc 3
dump_start t3 || exit 1
run t3 "$agvctl" --iface "$iface" --node 2 estop
dump_stop >t3.frames
if [ $rc = 0 ] && [ "$(wc -l <t3.frames)" = 1 ] && grep -Eq '^072#020[0-9A-F][0-9A-F]{2}$' t3.frames &&
    [ "$(e2e_check "$(cat t3.frames)")" = ok ]; then
    ok "--node 2 estop -> $(cat t3.frames) (id 0x072, CRC verified)"
else
    bad "--node 2 estop (rc=$rc)" t3.frames t3.out t3.err
fi

# 4. get with nobody answering: the request goes out, then a clear timeout
#    message and exit status 5, after about 200 ms
dump_start t4 || exit 1
t0=$(now_ms)
run t4a "$agvctl" --iface "$iface" get cmd_timeout_ms
rc_a=$rc
t1=$(now_ms)
run t4b "$agvctl" --iface "$iface" get 0x0705
rc_b=$rc
dump_stop >t4.frames
elapsed=$((t1 - t0))
# PARAM_REQ id 0x271: op 0 (read), param 0x0705 LE, reserved 0, value 0.0f
if [ "$rc_a" = 5 ] && [ "$rc_b" = 5 ] && grep -q "no PARAM_RSP from node 1 on $iface within 200 ms" t4a.err &&
    [ "$(wc -l <t4.frames)" = 2 ] && [ "$(sed -n 1p t4.frames)" = 271#0005070000000000 ] &&
    [ "$(sed -n 2p t4.frames)" = 271#0005070000000000 ] && [ "$elapsed" -ge 200 ] && [ "$elapsed" -lt 5000 ]; then
    ok "get cmd_timeout_ms / get 0x0705: PARAM_REQ 271#0005070000000000, exit 5 after $elapsed ms: $(head -c 70 t4a.err)..."
else
    bad "get timeout (rc=$rc_a/$rc_b, waited $elapsed ms)" t4.frames t4a.err t4b.err
fi

# 5. no such interface
run t5 "$agvctl" --iface nosuch0 enable
if [ $rc = 3 ] && grep -q "no such network interface 'nosuch0'" t5.err && [ ! -s t5.out ]; then
    ok "--iface nosuch0 enable: exit 3, '$(head -c 60 t5.err)...'"
else
    bad "--iface nosuch0 enable (rc=$rc)" t5.out t5.err
fi

# 6. streaming: 0.2 s at 50 Hz = 10 frames, then one zero twist; the alive
#    counter steps by 1 (mod 16) and every CRC is right
dump_start t6 || exit 1
run t6 "$agvctl" --iface "$iface" twist 0.2 0 0 --rate 50 --duration 0.2
dump_stop >t6.frames
good=1
n=$(wc -l <t6.frames)
[ "$n" = 11 ] || good=0
prev=
i=0
while read -r fr; do
    i=$((i + 1))
    [ "$(e2e_check "$fr")" = ok ] || good=0
    c=$((16#${fr:17:1}))
    if [ -n "$prev" ] && [ $(((c - prev + 16) % 16)) != 1 ]; then good=0; fi
    prev=$c
    if [ $i -lt 11 ]; then [[ $fr =~ ^0F1#D007000000000 ]] || good=0; else [[ $fr =~ ^0F1#000000000000 ]] || good=0; fi
done <t6.frames
if [ $rc = 0 ] && [ $good = 1 ]; then
    ok "twist --rate 50 --duration 0.2: 10 x vx=0.2 then zero twist, counters +1, CRCs ok"
else
    bad "twist streaming (rc=$rc, $n frames)" t6.frames t6.out t6.err
fi

# 7. drive: MODE enable, TWIST frames, zero twist, MODE disable
dump_start t7 || exit 1
run t7 "$agvctl" --iface "$iface" drive step:vx=0.1,duration=0.2 --rate 50
dump_stop >t7.frames
first=$(sed -n 1p t7.frames)
last=$(tail -n 1 t7.frames)
ntw=$(grep -c '^0F1#' t7.frames)
if [ $rc = 0 ] && [[ $first =~ ^071#01 ]] && [[ $last =~ ^071#00 ]] && [ "$ntw" = 11 ] &&
    [ "$(e2e_check "$first")" = ok ] && [ "$(e2e_check "$last")" = ok ] &&
    [[ $(sed -n 2p t7.frames) =~ ^0F1#E80300000000 ]] && [[ $(sed -n 12p t7.frames) =~ ^0F1#000000000000 ]] &&
    grep -q 'no HEARTBEAT' t7.out; then
    ok "drive step:vx=0.1,duration=0.2: enable, 10 twists + zero, disable; summary notes no heartbeat"
else
    bad "drive (rc=$rc, $ntw twists)" t7.frames t7.out t7.err
fi

# 8. send-raw sends verbatim (no counter, no CRC)
dump_start t8 || exit 1
run t8 "$agvctl" --iface "$iface" send-raw 0F1#F4.01.00.00.00.00.00.00
dump_stop >t8.frames
if [ $rc = 0 ] && [ "$(cat t8.frames)" = 0F1#F401000000000000 ]; then
    ok "send-raw 0F1#F4.01.00... -> 0F1#F401000000000000 verbatim"
else
    bad "send-raw (rc=$rc)" t8.frames t8.err
fi

# 9. monitor decodes a HEARTBEAT (state 2 = enabled, version 1) into lines
#    and a CSV; frames of node 2 are filtered out
"$agvctl" --iface "$iface" monitor --duration 1.5 --csv t9.csv >t9.out 2>t9.err &
mon=$!
for k in $(seq 1 10); do
    cansend "$iface" 1F1#0200000000000100 # HEARTBEAT node 1
    cansend "$iface" 1F2#0300000000000100 # HEARTBEAT node 2: not shown
    sleep 0.1
done
rc=0
wait "$mon" || rc=$?
col=$(head -n 1 t9.csv 2>/dev/null | tr ',' '\n' | grep -nx 'HEARTBEAT.state' | cut -d: -f1)
if [ $rc = 0 ] && grep -q 'HEARTBEAT .*state=enabled .*protocol_version=1' t9.out && ! grep -q ' 1F2 ' t9.out &&
    [ -n "$col" ] && [ "$(tail -n 1 t9.csv | cut -d, -f"$col")" = 2 ] && [ "$(wc -l <t9.csv)" -ge 2 ]; then
    ok "monitor: HEARTBEAT decoded (state=enabled), node 2 filtered, CSV column HEARTBEAT.state = 2"
else
    bad "monitor (rc=$rc)" t9.out t9.err t9.csv
fi

# 10. a minimal PARAM responder (Python's own AF_CAN socket, standing in for
#     the controller): a good answer is printed as 'name = value unit', a
#     status != 0 is named and gives exit 1
cat >responder.py <<'EOF'
import socket, struct, sys
s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
s.bind((sys.argv[1],))
s.settimeout(10)
open("responder.ready", "w").close()
for _ in range(2):
    while True:
        ident, dlc, data = struct.unpack("=IB3x8s", s.recv(16))
        if ident == 0x271 and dlc == 8:
            break
    op, param = data[0], data[1] | data[2] << 8
    status, value = (0, 100.0) if param == 0x0705 else (1, 0.0)
    payload = bytes([op, param & 0xFF, param >> 8, status]) + struct.pack("<f", value)
    s.send(struct.pack("=IB3x8s", 0x2F1, 8, payload))   # PARAM_RSP node 1
EOF
"$py" responder.py "$iface" >t10.rsp.out 2>t10.rsp.err &
rsp=$!
for k in $(seq 1 100); do [ -e responder.ready ] && break; sleep 0.05; done
run t10a "$agvctl" --iface "$iface" get cmd_timeout_ms --timeout 2000
r1=$rc
run t10b "$agvctl" --iface "$iface" get 0x0999 --timeout 2000
r2=$rc
wait "$rsp" 2>/dev/null
if [ $r1 = 0 ] && [ "$(cat t10a.out)" = "cmd_timeout_ms = 100 ms" ] && [ $r2 = 1 ] &&
    grep -q 'refused: status 1 (unknown param)' t10b.err; then
    ok "get with a responder: 'cmd_timeout_ms = 100 ms'; unknown id -> exit 1, 'status 1 (unknown param)'"
else
    bad "get with a responder ($r1 $r2)" t10a.out t10a.err t10b.err t10.rsp.err
fi

# 11. bad arguments are refused before touching the bus (exit 2)
run t11a "$agvctl" --iface "$iface" twist 1 2
r1=$rc
run t11b "$agvctl" --iface "$iface" set cmd_timeout_ms 5000000
r2=$rc
run t11c "$agvctl" --iface "$iface" get no_such_param
r3=$rc
run t11d "$agvctl" --iface "$iface" drive turning:sideways
r4=$rc
if [ $r1 = 2 ] && [ $r2 = 2 ] && [ $r3 = 2 ] && [ $r4 = 2 ] && grep -q 'outside the range' t11b.err &&
    grep -q "unknown parameter 'no_such_param'" t11c.err && grep -q "unknown option 'sideways'" t11d.err; then
    ok "bad arguments: exit 2 with reasons (arg count, range, unknown param, bad scenario)"
else
    bad "bad arguments ($r1 $r2 $r3 $r4)" t11a.err t11b.err t11c.err t11d.err
fi

echo "$passed passed, $failed failed"
[ "$failed" = 0 ]
