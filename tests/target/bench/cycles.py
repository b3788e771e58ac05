#!/usr/bin/env python3
"""Cycle estimate of one control tick on the STM32F405 (Cortex-M4F, 168 MHz).

QEMU counts instructions, not cycles. This script takes the same trace as
profile.py (every executed PC of one full tick of the profiling bench image)
and the disassembly of the image, and prices each executed instruction with
a stated model (docs/performance.md gives it in words):

  core (Cortex-M4 TRM, instruction timings), as low / mid / high:
    every instruction                        1
    single load (LDR*, VLDR)                 +0 / +1 / +1  (pipelined or not)
    single store (STR*, VSTR)                +0 / +1 / +1
    LDRD/STRD                                +1 / +2 / +2
    LDM/STM/PUSH/POP/VLDM/VSTM/VPUSH/VPOP    +N words
    SDIV/UDIV                                2 / 7 / 12 cycles in all
    MLA/MLS                                  2
    VMLA/VMLS/VNMLA/VNMLS/VFMA/VFMS          3
    VDIV, VSQRT                              14
    VMOV of two core registers               2
    taken branch or write to PC              +P, P = 1 / 2 / 3 (refill)
  flash at 168 MHz: 5 wait states (a 128-bit line takes 6 cycles), with the
  ART accelerator: instruction cache of 64 lines of 128 bits (modelled
  fully associative, LRU), prefetch of the next line while a line executes,
  data cache of 8 lines for PC-relative literal loads:
    entering a line held by the cache        0
    entering the next line sequentially      max(0, 6 - cycles spent in the line before)
    branching into a line not in the cache   +5 / +5 / +6
    literal load from a line not in the data cache  +5
  Register-based loads are taken as SRAM (the state and configuration are
  in SRAM; the few const tables in flash, such as the CRC table, are not
  charged: an underestimate of a few tens of cycles).

The tick is run through the model twice: 'warm' is the second pass (the
caches hold what the tick itself left: the steady state when nothing else
runs between ticks), 'cold' the first pass with empty caches (an upper
bound: interrupts and the node's other work evict lines between ticks).

usage: cycles.py [--qemu QEMU] [--label L] IMAGE.elf
"""
import argparse
import bisect
import collections
import os
import re
import subprocess
import sys

from profile import symbols, window  # the same trace window and symbol table

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                "../../../hal/stm32f405"))
from stack_check import reg_count  # noqa: E402  the same register-list count

DIS = re.compile(r"^\s*([0-9a-f]+):\s+((?:[0-9a-f]{4}\s?){1,2})\s+(\S+)\s*(.*)$")

CLK_HZ = 168e6
PERIOD_S = 1e-3
LINE = 16
WS = 5


def disassemble(elf):
    out = subprocess.run(["arm-none-eabi-objdump", "-d", elf], stdout=subprocess.PIPE,
                         text=True, check=True).stdout
    insn = {}
    for line in out.splitlines():
        m = DIS.match(line)
        if not m:
            continue
        addr = int(m.group(1), 16)
        size = 2 * len(m.group(2).split())
        insn[addr] = (size, m.group(3).lower(), m.group(4).lower())
    return insn


def n_regs(ops):
    m = re.search(r"\{([^}]*)\}", ops)
    if not m:
        return 1
    n = reg_count(m.group(1))
    if re.search(r"\bd\d", m.group(1)):
        n *= 2  # a double register is two words
    return n


def core_cycles(mn, ops, level):
    """Cycles of one instruction without branch refill and flash stalls."""
    base = mn.split(".")[0]
    if base in ("vdiv", "vsqrt"):
        return 14
    if base in ("sdiv", "udiv"):
        return (2, 7, 12)[level]
    if base in ("vmla", "vmls", "vnmla", "vnmls", "vfma", "vfms", "vfnma", "vfnms"):
        return 3
    if base in ("mla", "mls"):
        return 2
    if base in ("push", "pop", "vpush", "vpop") or base.startswith(("ldm", "stm", "vldm", "vstm")):
        return 1 + n_regs(ops)
    if base in ("ldrd", "strd"):
        return (2, 3, 3)[level]
    if base.startswith(("ldr", "str", "vldr", "vstr")) and not base.startswith("strex"):
        return (1, 2, 2)[level]
    if base == "vmov" and ops.count(",") >= 3:
        return 2
    return 1


class Lru:
    def __init__(self, n):
        self.n, self.d = n, collections.OrderedDict()

    def hit(self, key):
        if key in self.d:
            self.d.move_to_end(key)
            return True
        self.d[key] = True
        if len(self.d) > self.n:
            self.d.popitem(last=False)
        return False


def model(seq, insn, level, passes):
    icache, dcache = Lru(64), Lru(8)
    result = None
    for _ in range(passes):
        mix = collections.Counter()
        per_pc = collections.Counter()
        cyc = 0
        line_cycles = 0
        prev_line = None
        prev_pc = None
        for i, pc in enumerate(seq):
            size, mn, ops = insn.get(pc, (2, "?", ""))
            line = pc // LINE
            if line != prev_line:
                sequential = prev_line is not None and line == prev_line + 1 and \
                    prev_pc is not None and pc == prev_pc + insn.get(prev_pc, (2,))[0]
                if icache.hit(line):
                    stall = 0
                elif sequential:
                    stall = max(0, WS + 1 - line_cycles)
                    mix["line prefetched"] += 1
                else:
                    stall = (WS, WS, WS + 1)[level]
                    mix["line miss (branch)"] += 1
                cyc += stall
                per_pc[pc] += stall
                mix["~cycles flash fetch stall"] += stall
                prev_line, line_cycles = line, 0
            c = core_cycles(mn, ops, level)
            base = mn.split(".")[0]
            mix["~cycles base"] += 1
            mix["~cycles " + ("divide/sqrt" if base in ("vdiv", "vsqrt", "sdiv", "udiv")
                              else "memory and multiply-accumulate")] += c - 1
            if base in ("vdiv", "vsqrt", "sdiv", "udiv"):
                mix[base] += 1
            if "[pc" in ops and base.startswith(("ldr", "vldr")):
                mix["literal load"] += 1
                # the literal's address: the aligned PC + 4 + offset
                m = re.search(r"\[pc, #(-?\d+)\]", ops)
                if m:
                    addr = ((pc + 4) & ~3) + int(m.group(1))
                    if not dcache.hit(addr // LINE):
                        c += WS
                        mix["literal miss"] += 1
                        mix["~cycles flash literal stall"] += WS
            nxt = seq[i + 1] if i + 1 < len(seq) else None
            if nxt is not None and nxt != pc + size:
                c += (1, 2, 3)[level]
                mix["taken branch"] += 1
                mix["~cycles branch refill"] += (1, 2, 3)[level]
            cyc += c
            per_pc[pc] += c
            line_cycles += c
            prev_pc = pc
        result = (cyc, mix, per_pc)
    return result


def insn_class(mn):
    """The kind of an instruction, for the tick's mix (what the arithmetic
    costs against the loads, compares and branches around it)."""
    base = mn.split(".")[0]
    if base.startswith(("vldr", "vldm", "vpop")):
        return "FP load"
    if base.startswith(("vstr", "vstm", "vpush")):
        return "FP store"
    if base.startswith("vcmp"):
        return "FP compare"
    if base == "vmrs":
        return "FP flags to core"
    if base.startswith(("vadd", "vsub", "vmul", "vnmul", "vmla", "vmls", "vfma", "vfms",
                        "vfnm", "vnml", "vdiv", "vsqrt", "vabs", "vneg")):
        return "FP arithmetic"
    if base.startswith(("vmov", "vcvt", "vsel", "vrint")):
        return "FP move, convert"
    if base.startswith(("ldr", "ldm", "pop")):
        return "integer load"
    if base.startswith(("str", "stm", "push")):
        return "integer store"
    if base.startswith(("b", "cb", "it", "tb")):
        return "branch, IT"
    return "integer ALU, other"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--qemu", default="qemu-system-arm")
    ap.add_argument("--label", default="")
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("elf")
    args = ap.parse_args()
    lab = f" [{args.label}]" if args.label else ""
    insn = disassemble(args.elf)
    addrs, names = symbols(args.elf)
    seq = [pc for pc, _ in window(args.qemu, args.elf, addrs, names, "cycles")]
    print(f"bench-cycles{lab}: one full tick = {len(seq)} instructions "
          f"({len(set(p // LINE for p in seq))} distinct 16-byte code lines)")
    kinds = collections.Counter(insn_class(insn.get(pc, (2, "?", ""))[1]) for pc in seq)
    print(f"bench-cycles{lab}: instruction mix: " +
          ", ".join(f"{k} {v}" for k, v in kinds.most_common()))
    for name, passes in (("warm", 2), ("cold", 1)):
        row = []
        for level, lname in enumerate(("low", "mid", "high")):
            cyc, mix, per_pc = model(seq, insn, level, passes)
            row.append(cyc)
            if level == 1:
                mid_mix, mid_pc = mix, per_pc
        pct = 100.0 * row[1] / (CLK_HZ * PERIOD_S)
        print(f"bench-cycles{lab}: {name} caches: {row[0]} / {row[1]} / {row[2]} cycles "
              f"(low / mid / high) = {row[1] / CLK_HZ * 1e6:.1f} us at 168 MHz, "
              f"{pct:.1f} % of the 1 ms period")
        print(f"bench-cycles{lab}:   {name} mix (mid): " +
              ", ".join(f"{k} {v}" for k, v in sorted(mid_mix.items()) if k[0] != "~"))
        print(f"bench-cycles{lab}:   {name} cycles (mid): " +
              ", ".join(f"{k[8:]} {v}" for k, v in sorted(mid_mix.items()) if k[0] == "~"))
        if name == "warm":
            warm_pc = mid_pc
    # where the (warm, mid) cycles go, against the instructions
    cyc_f, ins_f = collections.Counter(), collections.Counter()
    for pc, c in warm_pc.items():
        cyc_f[names[bisect.bisect_right(addrs, pc) - 1]] += c
    for pc in seq:
        ins_f[names[bisect.bisect_right(addrs, pc) - 1]] += 1
    print(f"bench-cycles{lab}: {'function (self, warm, mid)':<34} {'instr':>6} {'cycles':>7}")
    for f, c in cyc_f.most_common(args.top):
        print(f"bench-cycles{lab}: {f:<34} {ins_f[f]:6d} {c:7d}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
