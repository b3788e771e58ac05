# The speed-loop harness: the firmware's control step closed around the
# simulated plant; minimum-time bounds, jack-stand and load steps, the
# turning scenario. `make speedloop-report` (sim_host/tools/docs.mk) writes
# docs/speed-loop.md from the same harness.

$(eval $(call host_program,host,speedloop,\
    $(wildcard tests/speedloop/*.c) $(SCENARIO_SRC) tests/unit/support/step_metrics.c,\
    $(PLANT_LIB) $(CORE_LIB),-lm))
all: $(HOST)/speedloop

.PHONY: test-speedloop
## test-speedloop: the speed loop against its minimum-time bound
test-speedloop: $(HOST)/speedloop
	@$(HOST)/speedloop check
TEST_SUITES += test-speedloop
