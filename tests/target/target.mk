# Target (Cortex-M4F under QEMU) suites. The top Makefile includes
# tests/*/*.mk one level deep, which matches this file; the fragments are
# include-guarded, so a deeper include wildcard that also picks them up
# directly does no harm.
include tests/target/unit/unit.mk
include tests/target/bench/bench.mk
