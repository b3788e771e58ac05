#!/usr/bin/env bash
# Self-test for sim_host/vcan/with-vcan.  Each case is one with-vcan run (under
# UML each costs a ~3-4 s boot).  Exit status non-zero if any case failed;
# the last line is "N passed, M failed".
# shellcheck disable=SC2016  # the $vars in sh -c strings expand in the guest
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd -P)
wv=$root/sim_host/vcan/with-vcan
iface=${WITH_VCAN_IFACE:-vcan0}
iface=${iface%% *}

tmp=$(mktemp -d "${TMPDIR:-/tmp}/test_with_vcan.XXXXXX")
trap 'rm -rf -- "$tmp"' EXIT
cd "$tmp"

. "$root/tests/vcan/report.sh"

# run NAME CMD...: with-vcan CMD, stdout/stderr into NAME.out/NAME.err,
# exit status into $rc.
run() {
    local name=$1
    shift
    rc=0
    "$wv" "$@" >"$name.out" 2>"$name.err" || rc=$?
}

# 1. the interface exists, is up and is a vcan
run t1 ip -details link show "$iface"
if [ $rc = 0 ] && grep -q "^[0-9]*: $iface:.*UP" t1.out && grep -qw vcan t1.out; then
    ok "ip -details link show $iface shows an up vcan"
else
    bad "ip -details link show $iface (rc=$rc)" t1.out t1.err
fi

# 2. exit status passes through
run t2 sh -c 'exit 7'
if [ $rc = 7 ]; then ok "exit status 7 passes through"; else bad "exit status: got $rc, want 7" t2.out t2.err; fi

# 3. stdout/stderr stay separate; arguments with spaces, quotes and an
#    empty one survive; env and cwd are the caller's; large output is
#    relayed completely.
arg3="it's  \"two\" words"
rc=0
WV_TEST_VAR='x  y' "$wv" sh -c \
    'printf "<%s>" "$@"; echo; echo "env=$WV_TEST_VAR"; echo "cwd=$(pwd)"; echo to-stderr >&2; seq 1 50000' \
    sh "a b" "" "$arg3" >t3.out 2>t3.err || rc=$?
want3=$(printf '<a b><><%s>\nenv=x  y\ncwd=%s\n' "$arg3" "$tmp"; seq 1 50000)
if [ $rc = 0 ] && [ "$(cat t3.out)" = "$want3" ] && [ "$(cat t3.err)" = to-stderr ]; then
    ok "stdout/stderr separation, quoting, env, cwd, 50000-line output"
else
    printf '%s\n' "$want3" >t3.want
    bad "stdout/stderr/args (rc=$rc)" t3.err t3.want t3.out
fi

# 4. can-utils loopback inside the interface
run t4 sh -c 'candump -n1 -T 5000 "$1" >t4.dump & sleep 1; cansend "$1" 123#DEADBEEF; wait; cat t4.dump' sh "$iface"
if [ $rc = 0 ] && grep -Eq "$iface +123 +\[4\] +DE AD BE EF" t4.out; then
    ok "candump sees cansend 123#DEADBEEF"
else
    bad "candump/cansend (rc=$rc)" t4.out t4.err
fi

# 5. Debian's python3 + python-can receives its own frame
py=/usr/bin/python3
if ! "$py" -c 'import can' 2>/dev/null; then
    echo "skip - python-can not importable by $py (apt-get install python3-can)"
else
    # stdin is /dev/null under UML, so the program goes in -c.
    run t5 "$py" -c '
import sys, can
with can.Bus(interface="socketcan", channel=sys.argv[1], receive_own_messages=True) as bus:
    bus.send(can.Message(arbitration_id=0x1AB, data=b"\x01\x02\x03", is_extended_id=False))
    m = bus.recv(timeout=5)
    print("got", hex(m.arbitration_id), m.data.hex() if m else None)
' "$iface"
    if [ $rc = 0 ] && grep -qx 'got 0x1ab 010203' t5.out; then
        ok "python-can receive_own_messages on $iface"
    else
        bad "python-can (rc=$rc)" t5.out t5.err
    fi
fi

# 6. the overall timeout kills a hung command and returns 124
rc=0
WITH_VCAN_TIMEOUT=12 "$wv" sh -c 'echo started; sleep 300' >t6.out 2>t6.err || rc=$?
if [ $rc = 124 ] && grep -qx started t6.out; then
    ok "WITH_VCAN_TIMEOUT kills a hung command (124)"
else
    bad "timeout: got rc=$rc, want 124" t6.out t6.err
fi

echo "$passed passed, $failed failed"
[ "$failed" = 0 ]
