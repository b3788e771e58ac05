#!/usr/bin/env python3
"""Per-function instruction profile of one control tick on Cortex-M4F.

Runs the profiling bench image (bench.c built with -DBENCH_PROFILE) under
qemu-system-arm -singlestep -d exec,nochain: every executed instruction is
then its own translation block and is logged once, with its PC. The
instructions between the return from bench_profile_begin() and the call of
bench_profile_end() (one full tick: decode, control step, encode) are
attributed to the function containing each PC (from the ELF symbol table):
'self' counts instructions in the function itself, 'incl' also those of
its callees (call stack rebuilt from entries into function start addresses
and returns into functions already on the stack), 'calls' counts entries.

usage: profile.py [--qemu QEMU] [--label L] [--top N] IMAGE.elf
"""
import argparse
import bisect
import os
import re
import subprocess
import sys

TRACE = re.compile(r"^Trace \d+: \S+ \[[0-9a-f]+/([0-9a-f]+)/")


def symbols(elf):
    out = subprocess.run(["arm-none-eabi-nm", "-n", "--defined-only", elf],
                         stdout=subprocess.PIPE, text=True, check=True).stdout
    addrs, names = [], []
    for line in out.splitlines():
        parts = line.split()
        if len(parts) != 3 or parts[1] not in "tTwW" or parts[2].startswith("$"):
            continue
        a = int(parts[0], 16) & ~1
        if addrs and addrs[-1] == a:
            continue  # alias: keep the first name
        addrs.append(a)
        names.append(parts[2])
    return addrs, names


def qemu_trace(qemu, elf):
    """QEMU running the image one instruction at a time, its execution trace
    on stderr (one TRACE line per executed instruction)."""
    cmd = ["timeout", "300", qemu, "-M", "netduinoplus2",
           "-semihosting-config", "enable=on,target=native",
           "-nographic", "-monitor", "none", "-serial", "null",
           "-singlestep", "-d", "exec,nochain", "-kernel", elf]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, errors="replace")


def window(qemu, elf, addrs, names, tool):
    """Runs the image instruction by instruction and yields (pc, function)
    for each instruction executed between the return from
    bench_profile_begin and the entry of bench_profile_end (one full tick);
    exits with a message if the trace does not show both markers."""
    entry = {n: a for a, n in zip(addrs, names)}
    for marker in ("bench_profile_begin", "bench_profile_end"):
        if marker not in entry:
            sys.exit(f"{tool}: {marker} not in {elf}")
    begin, end = entry["bench_profile_begin"], entry["bench_profile_end"]

    def func(pc):
        i = bisect.bisect_right(addrs, pc) - 1
        return names[i] if i >= 0 else "?"

    proc = qemu_trace(qemu, elf)
    state = "before"  # -> "in_begin" -> "inside" -> "done"
    for line in proc.stderr:
        m = TRACE.match(line)
        if not m:
            continue
        pc = int(m.group(1), 16)
        if state == "before":
            if pc == begin:
                state = "in_begin"
            continue
        f = func(pc)
        if state == "in_begin":
            if f == "bench_profile_begin":
                continue
            state = "inside"
        if pc == end:
            state = "done"
            break
        yield pc, f
    for _ in proc.stderr:
        pass
    proc.wait()
    if state != "done":
        sys.exit(f"{tool}: markers not found in the trace of {elf} (state {state})")


def trace(qemu, elf, addrs, names):
    """Attributes each instruction of the tick (window()) to its function
    and call stack."""
    starts = set(addrs)
    prof = {"self": {}, "incl": {}, "calls": {}, "edge": {}, "pc": {}, "total": 0}
    stack = []
    for pc, f in window(qemu, elf, addrs, names, "profile"):
        if not stack:
            stack = [f]
        elif f != stack[-1]:
            if pc in starts:
                stack.append(f)                    # call or tail call
                prof["calls"][f] = prof["calls"].get(f, 0) + 1
            elif f in stack:
                while stack[-1] != f:              # return
                    stack.pop()
            else:
                stack.append(f)                    # entered mid-function
        prof["total"] += 1
        prof["pc"][pc] = prof["pc"].get(pc, 0) + 1
        prof["self"][f] = prof["self"].get(f, 0) + 1
        for g in set(stack):
            prof["incl"][g] = prof["incl"].get(g, 0) + 1
        for pair in set(zip(stack, stack[1:])):
            prof["edge"][pair] = prof["edge"].get(pair, 0) + 1
    return prof


def report(prof, label, top):
    """The call tree down to the core API calls (inclusive counts), then the
    flat profile."""
    self_n, incl_n, calls, edge, total = (prof["self"], prof["incl"], prof["calls"],
                                          prof["edge"], prof["total"])
    print(f"bench-profile{label}: one full tick = {total} instructions "
          "(decode + control + encode, incl. call glue)")

    def children(parent, indent):
        kids = sorted(((c, n) for (p, c), n in edge.items() if p == parent),
                      key=lambda kv: -kv[1])
        own = self_n.get(parent, 0)
        print(f"bench-profile{label}: {indent}{parent:<{40 - len(indent)}} {incl_n[parent]:6d}"
              f"  (self {own})")
        return kids

    for part in sorted((f for f in incl_n if f.startswith("part_")),
                       key=lambda f: -incl_n[f]):
        for child, _ in children(part, "  "):
            grand = children(child, "    ")
            if child == "agv_control_step":
                for g, _ in grand:
                    children(g, "      ")
    print(f"bench-profile{label}: flat profile")
    print(f"bench-profile{label}: {'function':<34} {'self':>6} {'incl':>6} {'calls':>5}  self%")
    rows = sorted(self_n.items(), key=lambda kv: -kv[1])
    for f, n in rows[:top]:
        print(f"bench-profile{label}: {f:<34} {n:6d} {incl_n.get(f, 0):6d} "
              f"{calls.get(f, 0):5d}  {100.0 * n / total:5.1f}")
    if len(rows) > top:
        rest = sum(n for _, n in rows[top:])
        print(f"bench-profile{label}: ({len(rows) - top} more functions: {rest})")


def source_counts(prof, elf, with_line):
    """Instructions per source file, or per file:line, from the image's line
    table (-g): code inlined into a caller counts where it is written."""
    pcs = sorted(prof["pc"])
    out = subprocess.run(["arm-none-eabi-addr2line", "-e", elf] + [hex(p) for p in pcs],
                         stdout=subprocess.PIPE, text=True, check=True).stdout.splitlines()
    counts = {}
    for pc, where in zip(pcs, out):
        f, _, n = where.split(" ")[0].partition(":")
        f = "(library)" if f == "??" or "/newlib/" in f else os.path.relpath(f)
        key = f"{f}:{n}" if with_line else f
        counts[key] = counts.get(key, 0) + prof["pc"][pc]
    return sorted(counts.items(), key=lambda kv: -kv[1])


def by_file(prof, elf, label):
    """Instructions per source file: the encoder, PID and feed-forward steps
    inlined into the control tick keep their own rows."""
    print(f"bench-profile{label}: by source file (inlined code where it is written)")
    for f, n in source_counts(prof, elf, False):
        print(f"bench-profile{label}:   {f:<40} {n:6d}")


def by_line(prof, elf, label, top):
    """Instructions per source line, the top lines first: where inlined code
    spends the tick."""
    print(f"bench-profile{label}: by source line (the top {top})")
    for k, n in source_counts(prof, elf, True)[:top]:
        print(f"bench-profile{label}:   {k:<48} {n:6d}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--qemu", default="qemu-system-arm")
    ap.add_argument("--label", default="")
    ap.add_argument("--top", type=int, default=40)
    ap.add_argument("--by-file", action="store_true",
                    help="also instructions per source file (needs an image built with -g)")
    ap.add_argument("--by-line", type=int, default=0, metavar="N",
                    help="also the N source lines with most instructions (needs -g)")
    ap.add_argument("elf")
    args = ap.parse_args()
    addrs, names = symbols(args.elf)
    prof = trace(args.qemu, args.elf, addrs, names)
    label = f" [{args.label}]" if args.label else ""
    report(prof, label, args.top)
    if args.by_file:
        by_file(prof, args.elf, label)
    if args.by_line:
        by_line(prof, args.elf, label, args.by_line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
