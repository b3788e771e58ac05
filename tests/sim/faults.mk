# Fault injection on the simulated board (lock-step runs of agv_sim).
.PHONY: test-faults
test-faults: $(HOST)/agv_sim
	@$(PY) tests/sim/test_faults.py $(HOST)/agv_sim
TEST_SUITES += test-faults
