#!/usr/bin/env python3
"""Runs the libFuzzer harnesses of tests/fuzz/ and replays their regression
inputs.

Test mode (make test-fuzz): each harness runs for a bounded time from its
checked-in seeds (tests/fuzz/corpus/NAME, copied to build/fuzz/corpus/NAME
first, so the run starts from the same place every time); any finding fails.
The known bugs of tests/fuzz/known_failures.txt are tolerated in these runs
(AGV_FUZZ_KNOWN, see fuzz_util.h). Then every file in
tests/fuzz/regressions/NAME/ is replayed once with every check armed: it
must pass, unless known_failures.txt lists it, in which case it must still
fail (a listed input that passes means the bug is fixed: delete its line).

Campaign mode (make fuzz): longer runs that keep their corpus in
build/fuzz/corpus/NAME between runs; findings are reported, not replayed.

Prints, per harness, executions, exec/s, coverage (edges, features) and
corpus size as libFuzzer reports them, and the replay results.
"""
import argparse
import os
import re
import shutil
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))


def read_known(path):
    """{relative input path: (item, text)} from known_failures.txt."""
    known = {}
    if not os.path.exists(path):
        return known
    for n, line in enumerate(open(path, encoding="utf-8"), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split(None, 2)
        if len(parts) < 2 or not parts[1].isdigit():
            sys.exit(f"{path}:{n}: want 'HARNESS/FILE ITEM description'")
        known[parts[0]] = (int(parts[1]), parts[2] if len(parts) > 2 else "")
    return known


def stats(log):
    """execs, exec/s, cov, ft, corpus units from a libFuzzer log."""
    out = {"execs": None, "rate": None, "cov": None, "ft": None, "corp": None}
    for line in log.splitlines():
        m = re.match(r"stat::number_of_executed_units:\s*(\d+)", line)
        if m:
            out["execs"] = int(m.group(1))
        m = re.match(r"stat::average_exec_per_sec:\s*(\d+)", line)
        if m:
            out["rate"] = int(m.group(1))
        m = re.search(r"#(\d+)\s+(?:DONE|pulse|NEW|REDUCE|INITED)\s+cov: (\d+) ft: (\d+) "
                      r"corp: (\d+)", line)
        if m:
            out["cov"], out["ft"], out["corp"] = int(m.group(2)), int(m.group(3)), int(m.group(4))
            if out["execs"] is None or int(m.group(1)) > out["execs"]:
                out["execs"] = int(m.group(1))
    return out


def finding_lines(log):
    keep = []
    for line in log.splitlines():
        if ("FUZZ FINDING" in line or "runtime error" in line or "ERROR: AddressSanitizer" in line
                or "ERROR: libFuzzer" in line or "SUMMARY:" in line
                or "Test unit written to" in line):
            keep.append(line.strip())
    return keep[:8]


def run_harness(binary, name, seconds, build, known_items, campaign, jobs):
    seeds = os.path.join(HERE, "corpus", name)
    work = os.path.join(build, "corpus", name)
    findings = os.path.join(build, "findings")
    os.makedirs(findings, exist_ok=True)
    if not campaign and os.path.isdir(work):
        shutil.rmtree(work)
    os.makedirs(work, exist_ok=True)
    if os.path.isdir(seeds) and not campaign:
        for f in os.listdir(seeds):
            shutil.copy(os.path.join(seeds, f), work)
    cmd = [binary, f"-max_total_time={seconds}", "-timeout=60", "-rss_limit_mb=2048",
           "-print_final_stats=1", f"-artifact_prefix={findings}/{name}-", work]
    if os.path.isdir(seeds) and campaign:
        cmd.append(seeds)
    if not campaign:
        cmd.insert(1, "-seed=1")
    if jobs > 1:
        cmd[1:1] = [f"-jobs={jobs}", f"-workers={jobs}"]
    env = dict(os.environ)
    env["AGV_FUZZ_KNOWN"] = ",".join(str(i) for i in sorted(known_items))
    if not campaign:
        env["AGV_FUZZ_MAX_TICKS"] = "100000"  # fuzz_node: no input slower than ~1 s here
    env.setdefault("ASAN_OPTIONS", "detect_leaks=1")
    t0 = time.monotonic()
    p = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                       text=True, errors="replace")
    log = p.stdout
    with open(os.path.join(build, f"{name}.log"), "w") as fh:
        fh.write(log)
    return p.returncode, stats(log), finding_lines(log), time.monotonic() - t0


def replay(binary, name, known):
    results = []
    d = os.path.join(HERE, "regressions", name)
    if not os.path.isdir(d):
        return results
    env = dict(os.environ)
    env.pop("AGV_FUZZ_KNOWN", None)
    env.setdefault("ASAN_OPTIONS", "detect_leaks=1")
    for f in sorted(os.listdir(d)):
        rel = f"{name}/{f}"
        p = subprocess.run([binary, "-timeout=60", os.path.join(d, f)], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                           errors="replace")
        failed = p.returncode != 0
        why = next((x for x in finding_lines(p.stdout) if "FINDING" in x or "runtime" in x
                    or "AddressSanitizer" in x), "")
        if rel in known:
            item = known[rel][0]
            label = f"issue 14 item {item}" if item < 21 else f"finding {item} (not in issue 14)"
            if failed:
                results.append(("XFAIL", rel, f"known, {label}: {why}"))
            else:
                results.append(("XPASS", rel, f"listed in known_failures.txt ({label}) but "
                                              "passes now: delete its line"))
        else:
            results.append(("FAIL" if failed else "PASS", rel, why))
    return results


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin-dir", required=True)
    ap.add_argument("--known", required=True)
    ap.add_argument("--seconds", type=int, default=20,
                    help="per harness; NAME:SECONDS overrides one")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--campaign", action="store_true")
    ap.add_argument("names", nargs="+")
    a = ap.parse_args()
    known = read_known(a.known)
    build = os.path.abspath(a.bin_dir)
    failed = 0
    rows = []
    for spec in a.names:
        name, _, secs = spec.partition(":")
        seconds = int(secs) if secs else a.seconds
        binary = os.path.join(build, name)
        items = {item for rel, (item, _) in known.items() if rel.startswith(name + "/")}
        print(f"{name}: {seconds} s {'campaign' if a.campaign else 'from the seeds'}"
              + (f", tolerating the known items {sorted(items)}" if items else ""), flush=True)
        rc, st, lines, wall = run_harness(binary, name, seconds, build, items, a.campaign, a.jobs)
        status = "ok" if rc == 0 else "FINDING"
        rows.append((name, st, status, wall))
        if rc != 0:
            failed += 1
            print(f"  FAIL {name}: a finding (log: {build}/{name}.log)")
            for x in lines:
                print(f"    {x}")
            print(f"    make it a regression test: copy the input above to "
                  f"tests/fuzz/regressions/{name}/ with a name that says what it is, then fix "
                  f"the bug (or list it in tests/fuzz/known_failures.txt with its issue item)")
        if not a.campaign:
            for res, rel, why in replay(binary, name, known):
                print(f"  {res} replay {rel}" + (f": {why}" if why else ""))
                if res in ("FAIL", "XPASS"):
                    failed += 1
    print(f"{'harness':<18}{'executions':>12}{'exec/s':>9}{'cov':>7}{'ft':>8}{'corpus':>8}"
          f"{'wall s':>8}  result")
    for name, st, status, wall in rows:
        f = lambda v: "-" if v is None else str(v)
        print(f"{name:<18}{f(st['execs']):>12}{f(st['rate']):>9}{f(st['cov']):>7}"
              f"{f(st['ft']):>8}{f(st['corp']):>8}{wall:>8.1f}  {status}")
    what = "fuzz campaign" if a.campaign else "test-fuzz"
    print(f"{what}: " + ("all harnesses clean, regressions as expected" if failed == 0
                          else f"{failed} FAILED"))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
