#!/usr/bin/env python3
"""Checks the linked firmware image; prints a report, exits 1 on a violation.

  flash   bytes loaded into flash (every section with contents whose load
          address is in 0x08000000..0x080FFFFF, .data's initial image too)
          <= --flash-budget
  RAM     static RAM = every allocated section in SRAM: .stack (the reserved
          main stack) + .data + .bss + .noinit + .fault_stack <= --ram-budget
  symbols no dynamic memory (malloc/free/...), no printf family, no stdio,
          no double-precision arithmetic helpers or double libm functions
  stack   worst case from stack_check.py within the reserved main stack
"""
import argparse
import os
import re
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import stack_check  # noqa: E402

FLASH = (0x08000000, 0x08100000)
SRAM = (0x20000000, 0x20020000)

FORBIDDEN = [
    (r"^_?(malloc|calloc|realloc|free|reallocf|memalign|posix_memalign|aligned_alloc)$",
     "dynamic memory"),
    (r"^_(malloc|calloc|realloc|free|memalign)_r$", "dynamic memory"),
    (r"^_?sbrk(_r)?$", "heap"),
    (r"^_*(v?(f|s|sn|as|d)?i?printf)(_r)?$", "printf family"),
    (r"^_*(v?(f|s)?i?scanf)(_r)?$", "scanf family"),
    (r"^_?(svfprintf|vfiprintf|svfiprintf|vfprintf)_r$", "printf family"),
    (r"^(puts|putchar|fputs|fputc|fwrite|fopen|fflush|_puts_r|__sfvwrite_r|__swsetup_r)$", "stdio"),
    (r"^__aeabi_(d\w+|f2d|i2d|ui2d|l2d|ul2d)$", "double-precision arithmetic"),
    (r"^__(add|sub|mul|div|neg|cmp|eq|ne|ge|gt|le|lt|unord)df[23]$|^__fix(uns)?df[sd]i$|"
     r"^__float(un)?[sd]idf$|^__extendsfdf2$|^__truncdfsf2$", "double-precision arithmetic"),
    (r"^(sin|cos|tan|asin|acos|atan|atan2|exp|expm1|log|log10|log1p|pow|sqrt|fabs|floor|ceil|"
     r"fmod|hypot|tanh|sinh|cosh|round|fmin|fmax)$", "double-precision libm"),
]


def run(cmd):
    return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout


def sections(prefix, elf):
    """(name, size, vma, lma, flags) from objdump -h."""
    out = []
    lines = run([prefix + "objdump", "-h", "-w", elf]).splitlines()
    for line in lines:
        f = line.split()
        if len(f) >= 7 and f[0].isdigit():
            out.append((f[1], int(f[2], 16), int(f[3], 16), int(f[4], 16), " ".join(f[6:])))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--elf", required=True)
    ap.add_argument("--objdir", required=True)
    ap.add_argument("--board", required=True)
    ap.add_argument("--tool-prefix", default="arm-none-eabi-")
    ap.add_argument("--flash-budget", type=int, default=65536)
    ap.add_argument("--ram-budget", type=int, default=24576)
    ap.add_argument("--report")
    a = ap.parse_args()
    p = a.tool_prefix
    errors, rep = [], []

    flash, ram = 0, 0
    rep.append(f"{'section':<14}{'size':>8}  {'address':>10}  {'load':>10}  counted as")
    for name, size, vma, lma, flags in sections(p, a.elf):
        if "ALLOC" not in flags:
            continue
        where = []
        if "CONTENTS" in flags and FLASH[0] <= lma < FLASH[1]:
            flash += size
            where.append("flash")
        if SRAM[0] <= vma < SRAM[1]:
            ram += size
            where.append("RAM")
        rep.append(f"{name:<14}{size:>8}  0x{vma:08x}  0x{lma:08x}  {'+'.join(where)}")
    rep.append(f"flash: {flash} B of {a.flash_budget} B ({100.0 * flash / a.flash_budget:.1f} %)")
    rep.append(f"static RAM (.stack + .data + .bss + .noinit + .fault_stack): {ram} B of "
               f"{a.ram_budget} B ({100.0 * ram / a.ram_budget:.1f} %)")
    if flash > a.flash_budget:
        errors.append(f"flash use {flash} B exceeds {a.flash_budget} B")
    if ram > a.ram_budget:
        errors.append(f"static RAM {ram} B exceeds {a.ram_budget} B")

    names = set()
    for line in run([p + "nm", a.elf]).splitlines():
        f = line.split()
        if f:
            names.add(f[-1])
    bad = []
    for pattern, what in FORBIDDEN:
        rx = re.compile(pattern)
        bad += [f"{n} ({what})" for n in sorted(names) if rx.match(n)]
    rep.append("symbols: " + ("forbidden: " + ", ".join(bad) if bad else
                              "no malloc/free, printf family, stdio or double-precision code"))
    if bad:
        errors.append("forbidden symbols in the image: " + ", ".join(bad))

    # Code in RAM (.ramfunc: the flash busy-waits) runs while the flash
    # stalls every fetch: it must not branch to anything outside itself.
    ram_code = []
    for line in run([p + "readelf", "-sW", a.elf]).splitlines():
        f = line.split()  # Num: Value Size Type Bind Vis Ndx Name
        if len(f) == 8 and f[3] == "FUNC" and SRAM[0] <= int(f[1], 16) < SRAM[1]:
            lo = int(f[1], 16) & ~1  # Thumb bit
            ram_code.append((lo, lo + int(f[2]), f[7]))
    escapes = []
    for lo, hi, name in ram_code:
        dis = run([p + "objdump", "-d", f"--start-address={lo}", f"--stop-address={hi}",
                   a.elf])
        for m in re.finditer(r"\s(bl|blx|b\.w|b|bx)\s+([0-9a-f]+)\s*<", dis):
            target = int(m.group(2), 16)
            if not lo <= target < hi:
                escapes.append(f"{name} -> 0x{target:08x}")
        if re.search(r"\sblx\s+r\d", dis):
            escapes.append(f"{name}: indirect call")
    rep.append("code in RAM: " + (", ".join(n for _, _, n in ram_code) or "none") +
               ("; calls out: " + ", ".join(escapes) if escapes else ", calls nothing outside"))
    if escapes:
        errors.append("RAM code calls out of RAM: " + ", ".join(escapes))

    total, reserved, lines, stack_errors = stack_check.analyse(a.elf, a.objdir, a.board, p)
    rep.append("stack (call graph + one frame and the deepest handler per preemption level):")
    rep += ["  " + x for x in lines]
    errors += stack_errors

    text = "\n".join(rep)
    print(text)
    if a.report:
        with open(a.report, "w") as fh:
            fh.write(text + "\n")
            for e in errors:
                fh.write("ERROR: " + e + "\n")
    for e in errors:
        print("fw_check: ERROR " + e, file=sys.stderr)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
