"""The one runner of the Python test suites: each test_* function of a suite
once, PASS/FAIL per test, a summary line '<suite>: N passed, M failed', and
exit status 1 when one failed. A failed run of a tool (SubprocessError)
counts as a failure of that test, not as a crash of the suite."""
import subprocess
import sys


def run_tests(suite, tests):
    passed = failed = 0
    for t in tests:
        try:
            t()
            passed += 1
            print("PASS", t.__name__)
        except (AssertionError, subprocess.SubprocessError) as e:
            failed += 1
            print("FAIL", t.__name__, e)
    print("%s: %d passed, %d failed" % (suite, passed, failed))
    sys.exit(1 if failed else 0)
