# Scenario unit tests (cmocka): tests/sim/test_scenario.c against
# sim_host/scenario/scenario.c. Included by the top Makefile; tests/sim/ is outside
# the tests/unit/ wildcard, so these rules build it.

.PHONY: test-scenario

$(HOST)/scenario/test_scenario: tests/sim/test_scenario.c sim_host/scenario/scenario.c sim_host/scenario/scenario.h \
                           $(SUPPORT_SRC) | $(HOST)/scenario
	$(CC) $(CFLAGS_HOST) -Isim_host -Itests/unit $< sim_host/scenario/scenario.c $(SUPPORT_SRC) \
	  -lcmocka -lm -o $@

$(HOST)/scenario:
	@mkdir -p $@

test-scenario: $(HOST)/scenario/test_scenario
	@$(PY) tests/run_unit.py $<

all: $(HOST)/scenario/test_scenario
TEST_SUITES += test-scenario
