#!/usr/bin/env python3
"""The MISRA C:2012 record of the firmware sources (src/, hal/stm32f405/):
runs cppcheck's MISRA addon and compares its hits with a checked-in baseline
of counts per file and rule (tests/static/misra_baseline.txt).

A (file, rule) with more hits than the baseline fails, naming every hit of
that rule in that file (file:line, rule, the source line), so the new one is
easy to find. Fewer hits pass (fixing is always allowed) and are reported:
`make misra-baseline` then records the lower count. docs/misra.md carries a
table per rule (hits per file) between markers that this script writes
(--update) and checks (the doc must match the baseline); the reasons in the
doc are prose, kept by hand.

Usage: misra.py --baseline FILE --doc docs/misra.md [--update] -- CPPCHECK ARGS...
"""
import argparse
import collections
import os
import re
import subprocess
import sys

HIT = re.compile(r"^(?P<file>[^:\s]+):(?P<line>\d+):misra-c2012-(?P<rule>[\d.]+)$")
BLOCK = re.compile(r"(<!-- misra:rule (?P<rule>[\d.]+) -->\n)(?P<body>.*?)(<!-- /misra -->)",
                   re.S)


def rule_key(r):
    return tuple(int(x) for x in r.split("."))


def run_cppcheck(args):
    p = subprocess.run(["cppcheck", "-q", "--template={file}:{line}:{id}"] + args,
                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    hits = []
    other = []
    for line in p.stdout.splitlines():
        m = HIT.match(line.strip())
        if m:
            hits.append((os.path.normpath(m["file"]), int(m["line"]), m["rule"]))
        elif line.strip() and "misra" not in line and "nofile" not in line:
            other.append(line)
    if p.returncode != 0:
        sys.exit("misra: cppcheck failed:\n" + "\n".join(other[-20:]))
    return hits


def read_baseline(path):
    base = {}
    if os.path.exists(path):
        for line in open(path, encoding="utf-8"):
            line = line.split("#", 1)[0].split()
            if len(line) == 3:
                base[(line[0], line[1])] = int(line[2])
    return base


def write_baseline(path, counts):
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("# MISRA C:2012 hits of cppcheck's addon per file and rule (tests/static/misra.py).\n"
                 "# make test fails when a count grows; make misra-baseline records lower ones.\n"
                 "# The reasons for what remains: docs/misra.md.\n")
        for (f, r) in sorted(counts, key=lambda k: (rule_key(k[1]), k[0])):
            fh.write(f"{f} {r} {counts[(f, r)]}\n")


def doc_table(rule, counts):
    rows = sorted(((f, n) for (f, r), n in counts.items() if r == rule), key=lambda x: (-x[1], x[0]))
    total = sum(n for _, n in rows)
    out = [f"{total} hits in {len(rows)} files: " +
           ", ".join(f"`{f}` {n}" for f, n in rows) + "\n"]
    return "".join(out)


def source_line(path, n):
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            for i, text in enumerate(fh, 1):
                if i == n:
                    return text.strip()
    except OSError:
        pass
    return ""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True)
    ap.add_argument("--doc", required=True)
    ap.add_argument("--update", action="store_true")
    ap.add_argument("cppcheck", nargs=argparse.REMAINDER)
    a = ap.parse_args()
    args = a.cppcheck[1:] if a.cppcheck and a.cppcheck[0] == "--" else a.cppcheck
    hits = run_cppcheck(args)
    counts = collections.Counter((f, r) for f, _, r in hits)
    per_rule = collections.Counter()
    for (f, r), n in counts.items():
        per_rule[r] += n
    doc = open(a.doc, encoding="utf-8").read() if os.path.exists(a.doc) else ""

    if a.update:
        write_baseline(a.baseline, counts)
        missing = [r for r in per_rule if f"<!-- misra:rule {r} -->" not in doc]
        doc = BLOCK.sub(lambda m: m.group(1) + doc_table(m["rule"], counts) + m.group(4), doc)
        with open(a.doc, "w", encoding="utf-8") as fh:
            fh.write(doc)
        print(f"misra: baseline written ({sum(counts.values())} hits, {len(per_rule)} rules)")
        if missing:
            print("misra: docs/misra.md has no section for rule(s) " + ", ".join(
                sorted(missing, key=rule_key)) + ": add one (with the marker) and run again")
            return 1
        return 0

    base = read_baseline(a.baseline)
    failed = 0
    for key in sorted(counts, key=lambda k: (k[0], rule_key(k[1]))):
        now, was = counts[key], base.get(key, 0)
        if now > was:
            failed += 1
            f, r = key
            print(f"misra: NEW hit of rule {r} in {f} ({now}, baseline {was}); its hits:")
            for hf, ln, hr in sorted(hits):
                if hf == f and hr == r:
                    print(f"  {hf}:{ln}: misra-c2012-{hr}: {source_line(hf, ln)}")
    better = [(k, base[k], counts.get(k, 0)) for k in base if counts.get(k, 0) < base[k]]
    for (f, r), was, now in sorted(better):
        print(f"misra: fewer hits of rule {r} in {f} ({now}, baseline {was}): "
              "run make misra-baseline to record them")
    # The doc must describe exactly the baseline.
    base_rules = collections.Counter()
    for (f, r), n in base.items():
        base_rules[r] += n
    for r in sorted(base_rules, key=rule_key):
        m = re.search(rf"<!-- misra:rule {re.escape(r)} -->\n(.*?)<!-- /misra -->", doc, re.S)
        if m is None:
            failed += 1
            print(f"misra: {a.doc} has no section for rule {r}")
        elif m.group(1) != doc_table(r, base):
            failed += 1
            print(f"misra: {a.doc}, rule {r}: the table does not match the baseline "
                  "(make misra-baseline rewrites it)")
    print(f"{'rule':<8}{'hits':>6}{'baseline':>10}")
    for r in sorted(set(per_rule) | set(base_rules), key=rule_key):
        print(f"{r:<8}{per_rule.get(r, 0):>6}{base_rules.get(r, 0):>10}")
    print(f"misra: {sum(counts.values())} hits on {len(per_rule)} rules "
          f"(baseline {sum(base.values())} on {len(base_rules)}); " +
          ("no new hit" if failed == 0 else f"{failed} problem(s)"))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
