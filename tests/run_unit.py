#!/usr/bin/env python3
"""Runs cmocka test binaries, relays their output, and closes with one
'N passed, N failed' line summed over all of them. Exit 1 on any failure."""
import re
import subprocess
import sys

passed = failed = 0
for binary in sys.argv[1:]:
    proc = subprocess.run([binary], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True, timeout=600)
    sys.stdout.write(proc.stdout)
    p = sum(int(m) for m in re.findall(r"\[  PASSED  \] (\d+) test", proc.stdout))
    f = sum(int(m) for m in re.findall(r"\[  FAILED  \] (\d+) test", proc.stdout))
    if proc.returncode != 0 and f == 0:
        f = 1  # crashed or sanitizer abort: count the binary as a failure
        print(f"run_unit: {binary} exited with {proc.returncode}")
    passed += p
    failed += f
print(f"unit: {passed} passed, {failed} failed")
sys.exit(1 if failed else 0)
