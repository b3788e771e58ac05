#!/usr/bin/python3
"""Does a change alter the firmware's behaviour beyond rounding? A statistical
comparison of two agv_sim builds over many noise seeds.

log_compare.py compares two runs column by column, which is right for a
change that keeps the controller's bits (or changes only what does not feed
back). A change of the last bits inside the speed loop cannot pass it: with
quantised encoders a changed bit moves a count edge by a tick now and then,
and from there the two runs differ as much as two runs with different noise
seeds. What such a change must keep is the behaviour's statistics.

For each seed, both builds run the same lock-step scenario with the same
noise (agv_sim --summary); the metrics of the two runs are paired by seed:

  discrete metrics   (fault and warning bits, the fault time, end_seen,
                     driven_ticks): equal for every seed
  continuous ones    the mean paired difference m over the seeds, its
                     standard error se, and the spread s of the metric over
                     the seeds (before). A metric DIFFERS when the shift is
                     both real, |m| > --z se, and not negligible against the
                     seeds' own spread, |m| > --frac s (default 0.1); a
                     metric with no spread over the seeds must be equal to
                     within --rel of its mean (default 1e-6)

A rounding-level change shifts no metric in a consistent direction; a real
change (a gain a few % off, a filter constant) does, on the metrics it
touches. Prints one line per metric and a verdict; exit status 0 when the
builds agree, 1 when not, 2 on unusable input.

  seed_compare.py --before OLD/agv_sim --after NEW/agv_sim [--seeds 40]
                  [--scenario turning:left] [-- extra agv_sim options]
"""
import argparse
import math
import subprocess
import sys

DISCRETE = ("fault_bits", "fault_t", "warn_bits", "end_seen", "driven_ticks")


def run(binary, scenario, seed, extra):
    cmd = [binary, "--scenario", scenario, "--lockstep", "--summary", "--seed", str(seed)]
    cmd += extra
    try:
        out = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                             text=True, timeout=600).stdout
    except (OSError, subprocess.TimeoutExpired) as e:
        sys.exit(f"seed_compare: {' '.join(cmd)}: {e}")
    for line in out.splitlines():
        if line.startswith("summary "):
            return {k: float(v) for k, v in (f.split("=", 1) for f in line.split()[1:])}
    sys.exit(f"seed_compare: {' '.join(cmd)}: no summary line")


def mean(x):
    return sum(x) / len(x)


def stdev(x):
    m = mean(x)
    return math.sqrt(sum((v - m) ** 2 for v in x) / (len(x) - 1)) if len(x) > 1 else 0.0


def main():
    argv = sys.argv[1:]
    extra = []
    if "--" in argv:
        extra = argv[argv.index("--") + 1:]
        argv = argv[:argv.index("--")]
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", required=True, help="agv_sim of the reference build")
    ap.add_argument("--after", required=True, help="agv_sim of the changed build")
    ap.add_argument("--scenario", default="turning:left")
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--z", type=float, default=4.0,
                    help="a shift counts as real beyond z standard errors (default 4)")
    ap.add_argument("--frac", type=float, default=0.1,
                    help="... and beyond this fraction of the seeds' spread (default 0.1)")
    ap.add_argument("--rel", type=float, default=1e-6)
    args = ap.parse_args(argv)
    if args.seeds < 3:
        print("seed_compare: --seeds must be at least 3", file=sys.stderr)
        return 2
    if not extra:
        extra = ["--current-noise", "0.05"]
    before, after = [], []
    for seed in range(1, args.seeds + 1):
        before.append(run(args.before, args.scenario, seed, extra))
        after.append(run(args.after, args.scenario, seed, extra))
    names = list(before[0])
    failed, lines = [], []
    for name in names:
        a = [r[name] for r in before]
        b = [r[name] for r in after]
        if name in DISCRETE:
            bad = [i + 1 for i, (p, q) in enumerate(zip(a, b)) if p != q]
            if bad:
                failed.append(name)
                lines.append(f"{name:<16} differs for seeds {bad[:8]}")
            continue
        d = [q - p for p, q in zip(a, b)]
        m, se, s = mean(d), stdev(d) / math.sqrt(len(d)), stdev(a)
        if s == 0.0:
            ok = abs(m) <= args.rel * max(abs(mean(a)), 1e-30)
            verdict = "equal" if ok else "DIFFERS"
        else:
            real = abs(m) > args.z * se
            large = abs(m) > args.frac * s
            ok = not (real and large)
            verdict = "same" if ok else "DIFFERS"
        if not ok:
            failed.append(name)
        ratio = f"{m / s:+.3f}" if s > 0.0 else "   -  "
        lines.append(f"{name:<16} mean {mean(a):<11.5g} shift {m:+.3g} ({ratio} of the seeds' "
                     f"spread {s:.3g}, {abs(m) / se if se > 0 else 0.0:.1f} standard errors) "
                     f"{verdict}")
    for text in lines:
        print(f"seed_compare: {text}")
    print(f"seed_compare: {len(names)} metrics over {args.seeds} seeds, {len(failed)} differ" +
          (f": {', '.join(failed)}" if failed else ""))
    print("seed_compare: " + ("AGREE" if not failed else "DIFFER"))
    return 0 if not failed else 1


if __name__ == "__main__":
    sys.exit(main())
