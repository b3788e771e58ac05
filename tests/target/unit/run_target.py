#!/usr/bin/env python3
"""Runs bare-metal cmocka test images under QEMU (netduinoplus2, semihosting),
relays their output and closes with one 'target-unit: N passed, M failed'
line summed over all images. The exit status of each image comes from the
semihosting exit call (cmocka_run_group_tests returns the failure count).
An image that times out, faults or exits non-zero without a FAILED summary
counts as one failure. Exit 1 on any failure.

usage: run_target.py [--timeout S] [--qemu QEMU] IMAGE.elf...
"""
import argparse
import re
import subprocess
import sys


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--timeout", type=int, default=300)
    ap.add_argument("--qemu", default="qemu-system-arm")
    ap.add_argument("images", nargs="+")
    args = ap.parse_args()

    passed = failed = 0
    per_image = []
    for image in args.images:
        cmd = ["timeout", str(args.timeout), args.qemu, "-M", "netduinoplus2",
               "-semihosting-config", "enable=on,target=native",
               "-nographic", "-monitor", "none", "-serial", "null",
               "-kernel", image]
        proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True, errors="replace")
        sys.stdout.write(proc.stdout)
        p = sum(int(m) for m in re.findall(r"\[  PASSED  \] (\d+) test", proc.stdout))
        f = sum(int(m) for m in re.findall(r"\[  FAILED  \] (\d+) test", proc.stdout))
        if proc.returncode == 124:
            print(f"run_target: {image} timed out after {args.timeout} s")
            f += 1
        elif proc.returncode != 0 and f == 0:
            print(f"run_target: {image} exited with {proc.returncode}")
            f = 1
        elif proc.returncode == 0 and f != 0:
            print(f"run_target: {image} reported failures but exited 0")
        elif p + f == 0:
            print(f"run_target: {image} ran no tests")
            f = 1
        passed += p
        failed += f
        per_image.append((image, p, f))
    for image, p, f in per_image:
        print(f"target-unit: {image}: {p} passed, {f} failed")
    print(f"target-unit: {passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
