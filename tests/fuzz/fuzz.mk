# libFuzzer harnesses (clang-14 from Debian, with ASan + UBSan), each with an
# oracle of its own (tests/fuzz/README.md):
#   fuzz_node          agv_node_step against a model of docs/can-protocol.md
#   fuzz_canopen       the CANopen interface against rules of CiA 301 and docs/canopen.md
#   fuzz_store         the parameter image and the two-slot save/load, torn writes
#   fuzz_codec         the CAN codec against docs/agv_can.dbc
#   fuzz_agvctl_args   agvctl's command line
#   fuzz_scenario      scenario specs, parse(describe(x))
#   fuzz_faults        fault specs, parse(spec(x))
#
#   make test-fuzz   each harness FUZZ_TEST_S seconds (fuzz_node FUZZ_NODE_S) from the seeds,
#                    then every input in tests/fuzz/regressions/ replayed once
#   make fuzz        long campaigns (FUZZ_S seconds each, FUZZ_JOBS in parallel)

FUZZ_DIR    := $(BUILD)/fuzz
FUZZ_CC     := clang-14
FUZZ_SAN    := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
FUZZ_CFLAGS := $(STD) $(WARN) $(FP) -O1 -g $(FUZZ_SAN) -fsanitize=fuzzer-no-link
FUZZ_INC    := $(INC_sim) -Itests/fuzz -I$(FUZZ_DIR)
FUZZ_NAMES  := fuzz_node fuzz_canopen fuzz_store fuzz_codec fuzz_agvctl_args fuzz_scenario fuzz_faults
FUZZ_BIN    := $(FUZZ_NAMES:%=$(FUZZ_DIR)/%)
FUZZ_TEST_S ?= 12
# The node harness runs slower (hundreds of ticks per input): more time.
FUZZ_NODE_S ?= 30
FUZZ_S      ?= 600
FUZZ_JOBS   ?= 1

fuzzobj = $(patsubst %.c,$(FUZZ_DIR)/obj/%.o,$(1))

$(FUZZ_DIR)/obj/%.o: %.c
	@mkdir -p $(@D)
	$(FUZZ_CC) $(FUZZ_CFLAGS) $(FUZZ_INC) $(DEPFLAGS) -c $< -o $@

# $(call fuzz_harness,NAME,SOURCES)
define fuzz_harness
$(FUZZ_DIR)/$(1): $(call fuzzobj,$(2))
	$(FUZZ_CC) $(FUZZ_CFLAGS) -fsanitize=fuzzer $$^ -lm -o $$@
DEPFILES += $(patsubst %.o,%.d,$(call fuzzobj,$(2)))
endef

$(eval $(call fuzz_harness,fuzz_node,tests/fuzz/fuzz_node.c $(CORE_SRC)))
$(eval $(call fuzz_harness,fuzz_canopen,tests/fuzz/fuzz_canopen.c $(CORE_SRC)))
$(eval $(call fuzz_harness,fuzz_store,tests/fuzz/fuzz_store.c $(CORE_SRC)))
$(eval $(call fuzz_harness,fuzz_codec,tests/fuzz/fuzz_codec.c $(CORE_SRC)))
$(eval $(call fuzz_harness,fuzz_agvctl_args,tests/fuzz/fuzz_agvctl_args.c \
    sim_host/agvctl/args.c sim_host/agvctl/util.c $(CORE_SRC)))
$(eval $(call fuzz_harness,fuzz_scenario,tests/fuzz/fuzz_scenario.c $(SCENARIO_SRC) $(CORE_SRC)))
$(eval $(call fuzz_harness,fuzz_faults,tests/fuzz/fuzz_faults.c $(FAULTS_SRC) $(PLANT_SRC) \
    $(CORE_SRC)))

# The codec harness's layout comes from the DBC, read by a script of its own.
$(FUZZ_DIR)/dbc_layout.h: docs/agv_can.dbc tests/fuzz/dbc_layout.py
	@mkdir -p $(@D)
	$(PY) tests/fuzz/dbc_layout.py docs/agv_can.dbc > $@
$(call fuzzobj,tests/fuzz/fuzz_codec.c): $(FUZZ_DIR)/dbc_layout.h

FUZZ_RUN := $(PY) tests/fuzz/run_fuzz.py --bin-dir $(FUZZ_DIR) --known tests/fuzz/known_failures.txt

.PHONY: test-fuzz fuzz fuzz-build
fuzz-build: $(FUZZ_BIN)
## test-fuzz: each fuzz harness for a bounded time from its seeds, then the regression inputs
test-fuzz: $(FUZZ_BIN)
	@$(FUZZ_RUN) --seconds $(FUZZ_TEST_S) fuzz_node:$(FUZZ_NODE_S) $(filter-out fuzz_node,$(FUZZ_NAMES))
## fuzz: long libFuzzer campaigns (FUZZ_S s per harness, FUZZ_JOBS parallel jobs)
fuzz: $(FUZZ_BIN)
	@$(FUZZ_RUN) --seconds $(FUZZ_S) --jobs $(FUZZ_JOBS) --campaign $(FUZZ_NAMES)
TEST_SUITES += test-fuzz
