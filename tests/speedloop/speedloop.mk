# Speed-loop harness (tests/speedloop/speedloop.c): the firmware's control
# step closed around the simulated plant; minimum-time bounds, jack-stand
# step and load step, turning scenario. Included by the top Makefile.
#   make test-speedloop     runs the asserted suite (speedloop check)
#   make speedloop-report   regenerates docs/speed-loop.md and its figures

SPEEDLOOP_SRC := tests/speedloop/speedloop.c sim_host/scenario/scenario.c tests/unit/support/step_metrics.c
SPEEDLOOP_HDR := sim_host/plant/plant.h sim_host/scenario/scenario.h tests/unit/support/step_metrics.h

$(HOST)/speedloop: $(SPEEDLOOP_SRC) $(SPEEDLOOP_HDR) $(HOST)/libagvsim.a $(HOST)/libagvcore.a $(CORE_HDR)
	$(CC) $(CFLAGS_HOST) -Isim_host -Itests/unit $(SPEEDLOOP_SRC) \
	  $(HOST)/libagvsim.a $(HOST)/libagvcore.a -lm -o $@

.PHONY: test-speedloop speedloop-report
all: $(HOST)/speedloop

test-speedloop: $(HOST)/speedloop
	@$(HOST)/speedloop check

SPEEDLOOP_OUT := $(BUILD)/speedloop
speedloop-report: $(HOST)/speedloop
	@mkdir -p $(SPEEDLOOP_OUT) docs/figures
	$(PY) sim_host/tools/speedloop_report.py --harness $(HOST)/speedloop \
	  --work $(SPEEDLOOP_OUT) --doc docs/speed-loop.md --figures docs/figures

TEST_SUITES += test-speedloop
