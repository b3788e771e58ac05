# The motor identification against the simulated plant on the jack stand
# (no CAN): the issue's criteria, every abort path, the self-tuned step.
# Links the speed-loop harness for its plant interface and bound solver.

IDENT_SRC := $(wildcard tests/ident/*.c) tests/speedloop/bounds.c tests/speedloop/harness.c \
             tests/unit/support/step_metrics.c
$(eval $(call host_program,host,identify,$(IDENT_SRC),$(PLANT_LIB) $(CORE_LIB),-lm))
all: $(HOST)/identify

.PHONY: test-ident
## test-ident: motor identification and self-tuning against the plant (jack stand)
test-ident: $(HOST)/identify
	@$(HOST)/identify check
TEST_SUITES += test-ident
