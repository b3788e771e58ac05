#!/usr/bin/env python3
"""Worst-case stack of the firmware image, from the call graph.

Inputs:
  - the linked ELF: function symbols (readelf) and a disassembly (objdump)
    give the calls that really exist after inlining and --gc-sections
    (bl, b.w tail calls, blx) and, for library code, the frame from the
    prologue (push/stmdb/vpush/sub sp);
  - GCC's per-function frames (-fstack-usage, *.su) for the project's code;
  - GCC's call graph (-fcallgraph-info=su, *.ci), which resolves calls the
    disassembly shows as register calls (long_call to RAM) and flags real
    indirect calls (__indirect_call).
Worst case = deepest main-line path from Reset_Handler + for every
preemption level (board.h "isr:" lines, plus NMI/HardFault/MemManage..)
one exception frame (FPU context: 26 words + alignment word = 108 bytes)
and the deepest handler at that level. The fault handler switches to its
own stack; its path is checked against that stack separately.
Recursion or an unresolved indirect call is an error.
"""
import argparse
import glob
import os
import re
import subprocess
import sys

FRAME_BYTES = 108  # extended (FP) exception frame 104 B + 4 B alignment padding
FAULT_LEVELS = ("NMI", "HardFault")  # fixed priorities -2 and -1


def run(cmd):
    return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout


def elf_functions(prefix, elf):
    """name -> (start, size) for FUNC symbols; address -> preferred name."""
    funcs, by_addr = {}, {}
    for line in run([prefix + "readelf", "-sW", elf]).splitlines():
        f = line.split()
        if len(f) < 8 or f[3] != "FUNC":
            continue
        addr = int(f[1], 16) & ~1
        size = int(f[2])
        name = f[7]
        funcs[name] = (addr, size)
        # Prefer the strong, non-alias name for an address (Default_Handler).
        if addr not in by_addr or f[4] == "GLOBAL" and by_addr[addr][1] != "GLOBAL":
            by_addr[addr] = (name, f[4])
    return funcs, {a: n for a, (n, _) in by_addr.items()}


def elf_symbol(prefix, elf, name):
    for line in run([prefix + "nm", elf]).splitlines():
        f = line.split()
        if len(f) == 3 and f[2] == name:
            return int(f[0], 16)
    raise SystemExit(f"stack_check: symbol {name} not in {elf}")


PUSH_RE = re.compile(r"\b(push|stmdb\s+sp!,)\s*\{([^}]*)\}")
VPUSH_RE = re.compile(r"\bvpush\s*\{([^}]*)\}")
SUBSP_RE = re.compile(r"\bsub(?:w|\.w)?\s+sp,\s*(?:sp,\s*)?#(\d+)")
CALL_RE = re.compile(r"\b(bl|blx|b\.w|b)\s+([0-9a-f]+)\s+<([^>+]+)(\+0x[0-9a-f]+)?>")
REGCALL_RE = re.compile(r"\bblx\s+(r\d+|ip|lr)\b")


def reg_count(reglist):
    n = 0
    for part in reglist.split(","):
        part = part.strip()
        if "-" in part:
            a, b = part.split("-")
            n += int(b[1:]) - int(a[1:]) + 1
        elif part:
            n += 1
    return n


def disassemble(prefix, elf, funcs):
    """Per function: prologue-estimated frame, direct callees, register calls."""
    text = run([prefix + "objdump", "-d", "--no-show-raw-insn", elf])
    insns = []
    for line in text.splitlines():
        m = re.match(r"^\s*([0-9a-f]+):\s+(.*)$", line)
        if m:
            insns.append((int(m.group(1), 16), m.group(2)))
    insns.sort(key=lambda t: t[0])  # sections are not printed in address order
    ranges = sorted((a, a + s, n) for n, (a, s) in funcs.items() if s > 0)
    info = {}
    j = 0
    for start, end, name in ranges:
        while j < len(insns) and insns[j][0] < start:
            j += 1
        k = j
        frame, calls, regcalls = 0, set(), 0
        while k < len(insns) and insns[k][0] < end:
            ins = insns[k][1]
            m = PUSH_RE.search(ins)
            if m:
                frame += 4 * reg_count(m.group(2))
            m = VPUSH_RE.search(ins)
            if m:
                regs = m.group(1)
                per = 8 if "d" in regs else 4
                frame += per * reg_count(regs.replace("d", "r").replace("s", "r"))
            m = SUBSP_RE.search(ins)
            if m:
                frame += int(m.group(1))
            m = CALL_RE.search(ins)
            if m:
                target = m.group(3)
                tgt_addr = int(m.group(2), 16)
                # A branch inside the function is a loop, not a call.
                if not (start <= tgt_addr < end) and target in funcs:
                    calls.add(target)
            if REGCALL_RE.search(ins):
                regcalls += 1
            k += 1
        info.setdefault(name, (frame, calls, regcalls))
    return info


def gcc_info(objdir):
    """.su frames by function name (max over duplicate static names) and
    .ci call edges by caller name."""
    su, qual = {}, {}
    for path in glob.glob(os.path.join(objdir, "**", "*.su"), recursive=True):
        for line in open(path):
            parts = line.rstrip("\n").split("\t")
            if len(parts) != 3:
                continue
            name = parts[0].rsplit(":", 1)[-1]
            size = int(parts[1])
            su[name] = max(su.get(name, 0), size)
            qual[name] = parts[2]
    edges = {}
    node_re = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')
    for path in glob.glob(os.path.join(objdir, "**", "*.ci"), recursive=True):
        for m in node_re.finditer(open(path).read()):
            # Static functions appear as "file.c:name".
            src, dst = (x.rsplit(":", 1)[-1] for x in m.groups())
            edges.setdefault(src, set()).add(dst)
    return su, qual, edges


def isr_levels(board_h):
    levels = []
    for line in open(board_h):
        m = re.match(r"#define\s+PRIO_\w+\s+(\d+)u?\s*/\*\s*isr:\s*([^*]+)\*/", line)
        if m:
            levels.append((int(m.group(1)), m.group(2).split()))
    return sorted(levels)


class Graph:
    def __init__(self, funcs, by_addr, dis, su, qual, ci):
        self.funcs, self.by_addr, self.dis = funcs, by_addr, dis
        self.su, self.qual, self.ci = su, qual, ci
        self.memo, self.errors = {}, []

    def canonical(self, name):
        if name in self.funcs:
            return self.by_addr.get(self.funcs[name][0], name)
        return name

    def frame(self, name):
        if name in self.su:
            if self.qual.get(name, "static") == "dynamic":
                self.errors.append(f"{name}: unbounded dynamic stack")
            return self.su[name], "su"
        if name in self.dis:
            return self.dis[name][0], "objdump"
        self.errors.append(f"{name}: no stack information")
        return 0, "?"

    def callees(self, name):
        out = set()
        frame, calls, regcalls = self.dis.get(name, (0, set(), 0))
        out |= {self.canonical(c) for c in calls}
        ci = self.ci.get(name, set())
        if "__indirect_call" in ci:
            self.errors.append(f"{name}: indirect call (function pointer) not resolvable")
        known = {self.canonical(c) for c in ci if c in self.funcs}
        if regcalls and not known - out:
            self.errors.append(f"{name}: register call with no known target")
        return out | known

    def worst(self, name, stack=()):
        """(bytes, path) of the deepest chain starting at name."""
        name = self.canonical(name)
        if name in stack:
            self.errors.append("recursion: " + " -> ".join(stack + (name,)))
            return 0, [name]
        if name in self.memo:
            return self.memo[name]
        own, _ = self.frame(name)
        best, best_path = 0, []
        for c in sorted(self.callees(name)):
            b, p = self.worst(c, stack + (name,))
            if b > best:
                best, best_path = b, p
        self.memo[name] = (own + best, [f"{name}({own})"] + best_path)
        return self.memo[name]


def analyse(elf, objdir, board_h, prefix):
    funcs, by_addr = elf_functions(prefix, elf)
    dis = disassemble(prefix, elf, funcs)
    su, qual, ci = gcc_info(objdir)
    g = Graph(funcs, by_addr, dis, su, qual, ci)

    main_bytes, main_path = g.worst("Reset_Handler")
    lines = [f"main line: {main_bytes} B  " + " > ".join(main_path)]
    total = main_bytes
    for name in FAULT_LEVELS:
        total += FRAME_BYTES
        lines.append(f"level {name}: {FRAME_BYTES} B (frame; handler runs on the fault stack)")
    for prio, handlers in isr_levels(board_h):
        best, best_path, best_name = 0, [], None
        for h in handlers:
            if h not in funcs:
                g.errors.append(f"handler {h} (priority {prio}) not in the image")
                continue
            b, p = g.worst(h)
            if g.canonical(h) == "Default_Handler":
                b, p = 0, ["Default_Handler(0, switches to the fault stack)"]
            if b >= best:
                best, best_path, best_name = b, p, h
        level = FRAME_BYTES + best
        total += level
        lines.append(f"level {prio}: {level} B = frame {FRAME_BYTES} + {best_name} "
                     + " > ".join(best_path))

    fault_bytes, fault_path = g.worst("fault_entry")
    stack = elf_symbol(prefix, elf, "__stack_top") - elf_symbol(prefix, elf, "__stack_bottom")
    fstack = (elf_symbol(prefix, elf, "__fault_stack_top")
              - elf_symbol(prefix, elf, "__fault_stack_bottom"))
    lines.append(f"fault stack: {fault_bytes} B of {fstack}  " + " > ".join(fault_path))
    lines.append(f"worst case main stack: {total} B of {stack} reserved "
                 f"({stack - total} B margin)")
    if total > stack:
        g.errors.append(f"worst-case stack {total} B exceeds the reserved {stack} B")
    if fault_bytes > fstack:
        g.errors.append(f"fault path {fault_bytes} B exceeds the fault stack {fstack} B")
    return total, stack, lines, sorted(set(g.errors))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--elf", required=True)
    ap.add_argument("--objdir", required=True)
    ap.add_argument("--board", required=True)
    ap.add_argument("--tool-prefix", default="arm-none-eabi-")
    a = ap.parse_args()
    _, _, lines, errors = analyse(a.elf, a.objdir, a.board, a.tool_prefix)
    print("\n".join(lines))
    for e in errors:
        print("stack_check: ERROR " + e, file=sys.stderr)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
