#!/bin/bash
# uml-init.sh - PID 1 inside the User-Mode Linux guest started by
# sim_host/vcan/with-vcan.  Not meant to be run by hand.
#
# The guest's root is the host filesystem (hostfs on /), so the job
# directory written by with-vcan is visible here at the same path.  It holds:
#   argv    command + arguments, NUL-separated
#   env     caller's environment, NUL-separated (env -0)
#   cwd     caller's working directory, NUL-terminated
#   umask   caller's umask
#   ids     caller's "uid gid groups,comma,separated"
#   ifaces  vcan interface names, one per line
# and we write back:
#   stdout, stderr   the command's output (host relays them)
#   status           the command's exit status (a guest's exit code never
#                    reaches the host, so it travels through this file)
#   setup-error      one line, if the guest could not provide vcan
#
# -e is on, but PID 1 must not simply exit (the guest kernel would panic
# and UML would abort), so every failure goes through the ERR trap, which
# reports and powers the guest off.
# shellcheck disable=SC2015  # "A && B || fail" is meant: fail unless both hold
set -Eeuo pipefail  # -E: ERR trap also fires inside functions

# PID 1 starts with only the kernel's tiny environment.
export PATH=/usr/sbin:/usr/bin:/sbin:/bin

# with-vcan passes WITH_VCAN_JOB on the kernel command line (unknown
# NAME=VALUE boot options land in init's environment); the script copy also
# lives in the job directory, so $0 is a fallback.
job=${WITH_VCAN_JOB:-$(dirname "$0")}

power_off() {
    sync || true
    # poweroff/halt are systemctl here; -ff makes it call reboot(2) directly
    # since no systemd is running.  sysrq is a last resort; if all fail, PID 1
    # exiting panics the guest, which also ends UML.
    poweroff -ff 2>/dev/null || poweroff -f 2>/dev/null || halt -ff 2>/dev/null ||
        echo o >/proc/sysrq-trigger 2>/dev/null || true
    sleep 5
    exit 1
}

fail() {
    printf '%s\n' "$*" >"$job/setup-error" 2>/dev/null || true
    echo "uml-init: $*" >&2
    power_off
}

trap 'fail "uml-init.sh failed at line $LINENO (exit $?)"' ERR

[ -d "$job" ] || fail "job directory $job not visible in guest (hostfs root not mounted?)"

# The hostfs root shows the *host's* /proc, /sys and /dev directory contents;
# mount the guest's own on top (these mounts are guest-local).
mount -t proc proc /proc || fail "cannot mount /proc in guest"
mount -t sysfs sysfs /sys || fail "cannot mount /sys in guest"
# The Debian UML kernel auto-mounts devtmpfs; mount it if this one did not.
grep -q '^[^ ]* /dev ' /proc/mounts || mount -t devtmpfs devtmpfs /dev ||
    fail "cannot mount devtmpfs on /dev in guest"
mkdir -p /dev/pts /dev/shm
mount -t devpts -o gid=5,mode=620,ptmxmode=666 devpts /dev/pts || true
mount -t tmpfs -o mode=1777 tmpfs /dev/shm || true  # python multiprocessing etc.
# /tmp stays the host's /tmp (hostfs): the job directory may live there.

# ---- CAN modules --------------------------------------------------------
# Debian's user-mode-linux ships them under /usr/lib/uml/modules/<version>/
# (with modules.dep), not /lib/modules, so plain modprobe can't find them.
# modprobe -d ROOT looks in ROOT/lib/modules/<version>: point a guest-local
# (devtmpfs) ROOT at the UML tree.  One modprobe resolves dependencies and
# compressed .ko.xz/.ko.zst; per-module find+insmod over hostfs was ~0.4 s
# per module.  Fallback: insmod in dependency order.
ver=$(uname -r)
umlmods=/usr/lib/uml/modules
moddir=$umlmods/$ver
if [ ! -d "$moddir" ]; then
    # Kernel and module tree versions differ: use the only tree there is.
    moddir=$(find "$umlmods" -mindepth 1 -maxdepth 1 -type d 2>/dev/null | head -n1)
fi
[ -n "$moddir" ] && [ -d "$moddir" ] ||
    fail "no UML module tree under $umlmods for kernel $ver (package user-mode-linux)"

have_mod() { [ -d "/sys/module/${1//-/_}" ]; }  # loaded or built in
need=(can can-raw can-dev vcan)
# Optional: BCM (python-can's send_periodic uses it), gateway, vxcan.
want=(can-bcm can-gw vxcan)

if [ "$moddir" = "$umlmods/$ver" ]; then
    mkdir -p /dev/.with-vcan/lib
    ln -sfn "$umlmods" /dev/.with-vcan/lib/modules
    modprobe -q -d /dev/.with-vcan -a "${need[@]}" 2>/dev/null || true
    modprobe -q -d /dev/.with-vcan -a "${want[@]}" 2>/dev/null || true
fi

# insmod_mod NAME REQUIRED (NAME as in the file name, e.g. can-raw)
insmod_mod() {
    local name=$1 required=$2 f
    have_mod "$name" && return 0
    f=$(find "$moddir/kernel" \( -name "$name.ko" -o -name "$name.ko.*" \) -print 2>/dev/null | head -n1)
    if [ -z "$f" ]; then
        [ "$required" = 1 ] && fail "UML kernel module $name.ko not found under $moddir"
        return 0
    fi
    if ! insmod "$f" 2>/dev/null && [ "$required" = 1 ]; then
        fail "insmod $f failed (kmod without xz/zstd support, or module/kernel mismatch?)"
    fi
    return 0
}
for m in "${need[@]}"; do insmod_mod "$m" 1; done

ip link set up dev lo || true
ifaces=()
[ -r "$job/ifaces" ] && mapfile -t ifaces <"$job/ifaces"
[ ${#ifaces[@]} -gt 0 ] || ifaces=(vcan0)
for ifc in "${ifaces[@]}"; do
    [ -n "$ifc" ] || continue
    ip link add dev "$ifc" type vcan || fail "ip link add dev $ifc type vcan failed in guest"
    ip link set up dev "$ifc" || fail "ip link set up dev $ifc failed in guest"
done

# ---- the caller's command ------------------------------------------------
mapfile -d '' -t argv <"$job/argv"
mapfile -d '' -t envv <"$job/env"
IFS= read -r -d '' cwd <"$job/cwd" || true
read -r cmask <"$job/umask" || cmask=022
read -r cuid cgid cgroups <"$job/ids" || { cuid=0; cgid=0; cgroups=; }
[ ${#argv[@]} -gt 0 ] || fail "empty command in $job/argv"

cd "$cwd" || fail "cannot cd to $cwd in guest"
umask "$cmask"

# The guest runs everything as root; for a non-root caller drop back to the
# caller's ids so the command behaves as it would on the host.
priv=()
if [ "$cuid" != 0 ]; then
    priv=(setpriv --reuid="$cuid" --regid="$cgid")
    if [ -n "$cgroups" ]; then priv+=(--groups="$cgroups"); else priv+=(--clear-groups); fi
fi

# env -i: exactly the caller's environment (PATH, HOME, exported functions...).
# stdin is /dev/null: UML's own stdin is not the caller's.
rc=0
"${priv[@]}" /usr/bin/env -i "${envv[@]}" "${argv[@]}" \
    </dev/null >>"$job/stdout" 2>>"$job/stderr" || rc=$?

# Write to a temp name then rename, so the host never sees a partial status.
printf '%d\n' "$rc" >"$job/status.tmp"
mv -f "$job/status.tmp" "$job/status"
power_off
