# The host simulation's own pieces:
#   make test-scenario   the motion scenarios (cmocka) against their closed forms
#   make test-faults     fault injection: lock-step runs of agv_sim, each fault's
#                        reaction checked against the plant's truth
#   make test-motion     smooth motion by default: tracking, torque smoothness and
#                        no watchdog stop at 50 Hz and at 20 Hz with jitter and losses
#   make test-estimator  issue 10's criteria: body wrench, per-wheel traction,
#                        payload, 15 % mismatch, torque smoothness, against the
#                        plant's truth

$(eval $(call host_program,host,scenario/test_scenario,\
    tests/sim/test_scenario.c $(SCENARIO_SRC) $(SUPPORT_SRC),$(CORE_LIB),-lcmocka -lm))
all: $(HOST)/scenario/test_scenario

.PHONY: test-scenario test-faults test-motion test-estimator
## test-scenario: the motion scenarios against their closed forms
test-scenario: $(HOST)/scenario/test_scenario
	@$(PY) tests/run_unit.py $<
## test-faults: injected faults on agv_sim and the firmware's reactions
test-faults: $(AGV_SIM)
	@$(PY) tests/sim/test_faults.py $(AGV_SIM)
## test-motion: tracking and torque smoothness on agv_sim, 50 Hz and 20 Hz with jitter and losses
test-motion: $(AGV_SIM)
	@$(PY) tests/sim/test_motion.py $(AGV_SIM)
## test-estimator: the estimator's forces, traction, payload and smoothness against the plant's truth
test-estimator: $(AGV_SIM)
	@$(PY) tests/sim/test_estimator.py $(AGV_SIM)
TEST_SUITES += test-scenario test-faults test-motion test-estimator
