#!/usr/bin/env python3
"""Boots the real firmware image under QEMU (netduinoplus2, an STM32F405)
and checks what it prints on USART2.

QEMU models the USARTs, TIM2-5 and the ADC but not RCC, GPIO, flash
interface, TIM1/8, IWDG or bxCAN (reads 0, writes ignored). So the boot
must take the clock fallback (HSE and PLL never report ready), find that
the CAN controller never acknowledges initialisation (hal_can_start ->
-ETIMEDOUT), enter the application's FAULT state with the bridges off, and
keep running (periodic "hal: alive" lines, tick counter advancing) instead
of hanging.

Run 1 ("boot"): plain boot for --seconds.
Run 2 ("fault"): the same image; after a few seconds a GDB remote-protocol
client stops the CPU and points the PC at unmapped memory. The fetch must
raise a BusFault, the handler must record it and reset the MCU, and the
next boot must print the fault record (BusFault, CFSR.IBUSERR, the injected
PC) and report AGV_HAL_BOOT_HARDFAULT_SEEN in its status.

Each check prints PASS/FAIL with what it saw; exit status 1 on any FAIL.
"""
import argparse
import errno
import os
import re
import socket
import subprocess
import sys
import threading
import time

BOOT_CLOCK_FALLBACK = 1 << 0
BOOT_HARDFAULT_SEEN = 1 << 2
BOOT_CAN_INIT_FAILED = 1 << 3
INJECT_PC = 0x30000000  # unmapped on the STM32F405 (and in QEMU's model)
BANNER = "MHeLFAGV wheel controller firmware"
ALIVE_RE = re.compile(r"hal: alive t=(\d+) ms ticks=(\d+) late=(\d+) bridges=(\w+) "
                      r"estop=(\d) can=(\w+) tec=\d+ rec=\d+ lec=\d "
                      r"boot=0x([0-9A-F]{8}) stack_free=(\d+) log_drop=(\d+)$")


class Qemu:
    """qemu-system-arm with USART2 (the second serial port) on stdout."""

    def __init__(self, elf, seconds, gdb_port=None):
        cmd = ["timeout", "-k", "5", str(int(seconds) + 10),
               "qemu-system-arm", "-M", "netduinoplus2", "-nographic", "-monitor", "none",
               "-serial", "null", "-serial", "stdio", "-kernel", elf]
        if gdb_port is not None:
            cmd += ["-gdb", f"tcp:127.0.0.1:{gdb_port}"]
        self.t0 = time.monotonic()
        self.lines = []  # (seconds since start, text)
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT)
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        for raw in self.proc.stdout:
            text = raw.decode("utf-8", "replace").rstrip("\r\n")
            self.lines.append((time.monotonic() - self.t0, text))

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.reader.join(2)
        return self.proc.returncode


class Checks:
    def __init__(self, name):
        self.name, self.failed = name, 0

    def check(self, ok, what, seen):
        print(f"  {'PASS' if ok else 'FAIL'} [{self.name}] {what}: {seen}")
        if not ok:
            self.failed += 1


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rsp_packet(body):
    return f"${body}#{sum(body.encode()) % 256:02x}".encode()


def rsp_read_packet(sock, timeout=5.0):
    """Reads one '$...#xx' packet (acks are skipped) and acknowledges it."""
    sock.settimeout(timeout)
    buf = b""
    while True:
        buf += sock.recv(4096)
        start = buf.find(b"$")
        end = buf.find(b"#", start + 1) if start >= 0 else -1
        if start >= 0 and end >= 0 and len(buf) >= end + 3:
            sock.sendall(b"+")
            return buf[start + 1:end].decode()


def inject_bad_pc(port, pc):
    """Halts the CPU over GDB's remote protocol, sets PC, lets it run.
    QEMU answers single-register writes ('P') only to clients that fetched
    its target XML, so this reads all registers ('g': r0..r15 first, 8 hex
    digits each, little-endian), patches r15 and writes them back ('G')."""
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        s.sendall(b"\x03")  # interrupt
        stop = rsp_read_packet(s)
        s.sendall(rsp_packet("g"))
        regs = rsp_read_packet(s)
        regs = regs[:15 * 8] + pc.to_bytes(4, "little").hex() + regs[16 * 8:]
        s.sendall(rsp_packet("G" + regs))
        reply = rsp_read_packet(s)
        s.sendall(rsp_packet("c"))
        time.sleep(0.2)
        return stop, reply


def alive_lines(lines, after=0.0):
    out = []
    for t, text in lines:
        m = ALIVE_RE.search(text)
        if m and t >= after:
            out.append((t, m))
    return out


def check_common_boot(c, lines, fs_reserved, static_worst):
    texts = [x for _, x in lines]
    banner = [t for t, x in lines if BANNER in x]
    c.check(bool(banner) and banner[0] < 5.0, "boot banner on USART2 within 5 s",
            f"{len(banner)} banner(s), first at {banner[0]:.2f} s" if banner else "none")
    clock = [x for x in texts if x.startswith("hal: clock:")]
    c.check(bool(clock) and "HSI" in clock[0] and "FALLBACK" in clock[0]
            and "HSE timeout" in clock[0],
            "clock fallback reported (QEMU's RCC never sets HSERDY/PLLRDY)",
            clock[0] if clock else "no clock line")
    can = [x for x in texts if re.search(r"hal: CAN start \d+ bit/s ", x)]
    c.check(bool(can) and "-ETIMEDOUT" in can[0],
            "hal_can_start -> -ETIMEDOUT (bxCAN INAK never set)", can[0] if can else "no line")
    # On HSI the APB1 clock is 16 MHz: the timing must be the table's.
    m = re.search(r"CAN start (\d+) bit/s \(BRP (\d+) TS1 (\d+) TS2 (\d+) SJW (\d+) "
                  r"SP (\d+) permille\)", can[0]) if can else None
    got = tuple(int(x) for x in m.groups()[1:]) if m else None
    want = EXPECTED_TIMING.get((16000000, int(m.group(1)))) if m else None
    c.check(got is not None and got == want, "bit timing chosen for the 16 MHz fallback clock",
            f"{got} (expected {want})")
    fault = [x for x in texts if "FAULT CAN_INIT" in x]
    state = [x for x in texts if x.startswith("agv: state ")]
    c.check(bool(fault) and bool(state) and "FAULT" in state[-1],
            "application enters its FAULT state",
            f"{fault[0] if fault else 'no FAULT CAN_INIT line'} / "
            f"{state[-1] if state else 'no state line'}")
    return banner


def run_boot(elf, seconds, stack_reserved, static_worst):
    print(f"run 1: plain boot, {seconds:.0f} s")
    q = Qemu(elf, seconds)
    time.sleep(seconds)
    alive_proc = q.proc.poll() is None
    q.stop()
    c = Checks("boot")
    lines = q.lines
    c.check(alive_proc, "QEMU still running at the end (no hang-up, no exit)",
            "running" if alive_proc else f"exited early, rc {q.proc.returncode}")
    banner = check_common_boot(c, lines, stack_reserved, static_worst)
    c.check(len(banner) == 1, "no reset during the run (one banner, no fault record)",
            f"{len(banner)} banner(s), fault records: "
            f"{sum('FAULT RECORD' in x for _, x in lines)}")

    al = alive_lines(lines)
    late = [a for a in al if a[0] >= 0.8 * seconds]
    c.check(len(al) >= 5 and bool(late),
            f"alive after {0.8 * seconds:.0f} s (periodic hal: alive lines)",
            f"{len(al)} alive lines, last at {al[-1][0]:.1f} s" if al else "none")
    ticks = [int(m.group(2)) for _, m in al]
    c.check(len(ticks) >= 2 and all(b > a for a, b in zip(ticks, ticks[1:])),
            "tick counter advances between alive lines",
            f"{ticks[0]} .. {ticks[-1]}" if ticks else "no ticks")
    bridges = {m.group(4) for _, m in al}
    c.check(bridges == {"coast"}, "bridges stay off (coast) throughout", sorted(bridges))
    boots = {int(m.group(7), 16) for _, m in al}
    want = BOOT_CLOCK_FALLBACK | BOOT_CAN_INIT_FAILED
    c.check(bool(boots) and all(b & want == want for b in boots),
            "boot status has CLOCK_FALLBACK and CAN_INIT_FAILED",
            ", ".join(f"0x{b:08X}" for b in sorted(boots)))
    drops = max((int(m.group(9)) for _, m in al), default=-1)
    c.check(drops == 0, "no log line dropped", drops)
    if al and stack_reserved:
        used = stack_reserved - min(int(m.group(8)) for _, m in al)
        ok = static_worst is None or used <= static_worst
        c.check(ok, "measured main-stack use within the static worst case",
                f"{used} B measured (painted stack), {static_worst} B static worst case")
    return c.failed, lines


def run_fault(elf, seconds):
    print(f"run 2: fault injection (PC -> 0x{INJECT_PC:08X}), {seconds:.0f} s")
    port = free_port()
    q = Qemu(elf, seconds, gdb_port=port)
    c = Checks("fault")
    time.sleep(3.0)
    try:
        stop, reply = inject_bad_pc(port, INJECT_PC)
        c.check(reply == "OK", "GDB stub accepted the PC write", f"stop {stop!r}, reply {reply!r}")
    except OSError as e:
        c.check(False, "GDB stub reachable", str(e))
    time.sleep(seconds - 3.0)
    q.stop()
    lines = q.lines
    banner = [t for t, x in lines if BANNER in x]
    c.check(len(banner) == 2 and banner[1] > 3.0, "the fault reset the MCU (second banner)",
            ", ".join(f"{t:.2f} s" for t in banner))
    rec = [x for _, x in lines if x.startswith("hal: FAULT RECORD")]
    c.check(bool(rec) and ("BusFault" in rec[0] or "HardFault" in rec[0]),
            "fault record printed after the reboot", rec[0] if rec else "none")
    # The core usually sits in hal_wait_tick's WFI with PRIMASK set, where a
    # BusFault cannot preempt and escalates: HardFault with HFSR.FORCED.
    regs = [x for _, x in lines if x.startswith("hal: fault cfsr=")]
    cfsr = int(re.search(r"cfsr=0x([0-9A-F]+)", regs[0]).group(1), 16) if regs else 0
    hfsr = int(re.search(r"hfsr=0x([0-9A-F]+)", regs[0]).group(1), 16) if regs else 0
    escalated_ok = not (rec and "HardFault" in rec[0]) or bool(hfsr & (1 << 30))
    c.check(bool(cfsr & (1 << 8)) and escalated_ok,
            "CFSR.IBUSERR (instruction bus error), HFSR.FORCED if escalated",
            regs[0] if regs else "none")
    pcs = [x for _, x in lines if x.startswith("hal: fault pc=")]
    c.check(bool(pcs) and f"pc=0x{INJECT_PC:08X}" in pcs[0], "stacked PC is the injected one",
            pcs[0] if pcs else "none")
    al = alive_lines(lines, after=banner[-1] if banner else 0.0)
    boots = {int(m.group(7), 16) for _, m in al}
    c.check(bool(boots) and all(b & BOOT_HARDFAULT_SEEN for b in boots),
            "after the reboot: AGV_HAL_BOOT_HARDFAULT_SEEN, still alive",
            f"{len(al)} alive lines, boot " + ", ".join(f"0x{b:08X}" for b in sorted(boots)))
    return c.failed, lines


# Hand-computed: f_pclk = bitrate * BRP * (1 + TS1 + TS2), sample point
# (1 + TS1) / (1 + TS1 + TS2) nearest 87.5 % with TS2 >= 2 tq, SJW = TS2.
# 42 MHz has no exact 16-tq divider above 125 k; 14 tq gives 12/14 = 85.7 %.
EXPECTED_TIMING = {
    (42000000, 125000): (21, 13, 2, 2, 875),
    (42000000, 250000): (12, 11, 2, 2, 857),
    (42000000, 500000): (6, 11, 2, 2, 857),
    (42000000, 1000000): (3, 11, 2, 2, 857),
    (16000000, 125000): (8, 13, 2, 2, 875),
    (16000000, 250000): (4, 13, 2, 2, 875),
    (16000000, 500000): (2, 13, 2, 2, 875),
    (16000000, 1000000): (1, 13, 2, 2, 875),
}


def check_timing_table(tool):
    print("bit timing (host build of hal/stm32f405/can_timing.c)")
    c = Checks("timing")
    rows = {}
    for line in subprocess.run([tool], check=True, capture_output=True,
                               text=True).stdout.split("\n"):
        if line.strip():
            v = [int(x) for x in line.split()]
            rows[(v[0], v[1])] = (v[2], tuple(v[3:]))
    for key, want in EXPECTED_TIMING.items():
        rc, got = rows.get(key, (None, None))
        brp, ts1, ts2, sjw, sp = got if got else (0, 0, 0, 0, 0)
        exact = brp * (1 + ts1 + ts2) * key[1] == key[0]
        c.check(rc == 0 and got == want and exact,
                f"{key[0] // 1000000} MHz, {key[1]} bit/s -> BRP/TS1/TS2/SJW/SP {want}",
                f"rc {rc}, {got}, bit time exact: {exact}")
    rc, _ = rows.get((42000000, 800000), (None, None))
    c.check(rc == -errno.EINVAL, "42 MHz, 800 kbit/s has no exact divider -> -EINVAL", f"rc {rc}")
    return c.failed


def static_numbers(report):
    """Reserved main stack and the static worst case from fw_check's report."""
    if not report or not os.path.exists(report):
        return None, None
    m = re.search(r"worst case main stack: (\d+) B of (\d+) reserved", open(report).read())
    return (int(m.group(2)), int(m.group(1))) if m else (None, None)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--elf", required=True)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--fault-seconds", type=float, default=8.0)
    ap.add_argument("--report", help="fw_check report (default: next to the ELF)")
    ap.add_argument("--log", help="write the captured output here")
    ap.add_argument("--timing-table", help="host build of can_timing_table.c")
    a = ap.parse_args()
    report = a.report or os.path.join(os.path.dirname(a.elf), "report.txt")
    reserved, worst = static_numbers(report)

    failed = check_timing_table(a.timing_table) if a.timing_table else 0
    f1, lines1 = run_boot(a.elf, a.seconds, reserved, worst)
    failed += f1
    f2, lines2 = run_fault(a.elf, a.fault_seconds)
    failed += f2
    log = a.log or os.path.join(os.path.dirname(a.elf), "qemu_boot.log")
    with open(log, "w") as fh:
        for title, lines in (("run 1: boot", lines1), ("run 2: fault injection", lines2)):
            fh.write(f"==== {title}\n")
            fh.writelines(f"[{t:7.3f}] {x}\n" for t, x in lines)
    print(f"test-target-boot: captured output in {log}")
    print("test-target-boot: " + ("all checks passed" if failed == 0 else f"{failed} FAILED"))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
