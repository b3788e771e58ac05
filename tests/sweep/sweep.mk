# Robustness sweeps (sim_host/tools/sweep.py over agv_sim --summary):
#   make test-sweep   the sweep's knobs against the truth, then 50 randomised
#                     runs inside the operating envelope, every criterion met
#   make sweep        the full sweep (sim_host/sim_host.mk), documented in
#                     docs/simulation.md

SWEEP_TEST_RUNS ?= 50

.PHONY: test-sweep
## test-sweep: the sweep's options, then a short sweep (50 runs) in the operating envelope
test-sweep: $(AGV_SIM)
	@$(PY) tests/sweep/test_sweep.py $(AGV_SIM) $(SWEEP_TEST_RUNS)
TEST_SUITES += test-sweep
