# Static analysis (make test-static), over src/, hal/ and sim_host/:
#   cppcheck (warning, style, performance, portability); suppressions only in
#     tests/static/cppcheck.supp or inline, each with its reason
#   gcc -fanalyzer for the host (core, application, sim_host) and arm-none-eabi-gcc
#     -fanalyzer for the board image's sources (core, application, hal/stm32f405)
#   the MISRA C:2012 record of the firmware sources (cppcheck's MISRA addon on
#     src/ and hal/stm32f405/, 32-bit platform): no (file, rule) may gain hits over
#     tests/static/misra_baseline.txt; docs/misra.md says why each remaining one stays
#   make misra-baseline   records fewer hits after a fix (and the doc's tables)

STATIC   := $(BUILD)/static
CPPCHECK := cppcheck -q --std=c11 --enable=warning,style,performance,portability \
            --inline-suppr --suppressions-list=tests/static/cppcheck.supp --error-exitcode=1 \
            -j2 --template='{file}:{line}:{column}: {severity}: {message} [{id}]'
MISRA    := $(PY) tests/static/misra.py --baseline tests/static/misra_baseline.txt \
            --doc docs/misra.md
# Each cppcheck run has its own build folder: without one, cppcheck writes its
# .dump and .ctu-info files beside the sources, and two runs at once (make -j)
# overwrite each other's and count different whole-program hits.
MISRA_ARGS := --cppcheck-build-dir=$(STATIC)/misra --std=c11 --platform=unix32 --addon=misra -j2 -Iinclude -Ihal \
              -Ihal/stm32f405 -UHAL_HOST_TEST src hal/stm32f405

ANALYZE_HOST_SRC := $(CORE_SRC) $(APP_SRC) $(shell find sim_host -name '*.c' | sort)
ANALYZE_ARM_SRC  := $(CORE_SRC) $(APP_SRC) $(wildcard hal/stm32f405/*.c)
ANALYZE_HOST_OK  := $(ANALYZE_HOST_SRC:%.c=$(STATIC)/host/%.ok)
ANALYZE_ARM_OK   := $(ANALYZE_ARM_SRC:%.c=$(STATIC)/arm/%.ok)
DEPFILES += $(ANALYZE_HOST_OK:.ok=.d) $(ANALYZE_ARM_OK:.ok=.d)

# One stamp per source: the analyzer's warnings are errors.
$(STATIC)/host/%.ok: %.c
	@mkdir -p $(@D)
	@$(CC) $(STD) $(WARN) $(FP) -O1 -fanalyzer $(ANALYZE_INC) -MMD -MP -MF $(@:.ok=.d) -MT $@ \
	  -c $< -o /dev/null
	@touch $@
$(STATIC)/host/src/%.ok: ANALYZE_INC := $(INC_core)
$(STATIC)/host/sim_host/%.ok: ANALYZE_INC := $(INC_sim)
$(STATIC)/arm/%.ok: %.c
	@mkdir -p $(@D)
	@$(ARM_CC) $(CFLAGS_ARM) -Ihal/stm32f405 -fanalyzer -MMD -MP -MF $(@:.ok=.d) -MT $@ \
	  -c $< -o /dev/null
	@touch $@

.PHONY: test-static test-cppcheck test-analyzer test-misra misra-baseline
## test-static: cppcheck, gcc -fanalyzer (host and Cortex-M4F) and the MISRA baseline
test-static: test-cppcheck test-analyzer test-misra
test-cppcheck:
	@mkdir -p $(STATIC)/cppcheck/src $(STATIC)/cppcheck/hal $(STATIC)/cppcheck/sim_host
	@$(CPPCHECK) --cppcheck-build-dir=$(STATIC)/cppcheck/src -Iinclude -Ihal src
	@$(CPPCHECK) --cppcheck-build-dir=$(STATIC)/cppcheck/hal -Iinclude -Ihal -Ihal/stm32f405 \
	  -UHAL_HOST_TEST hal/stm32f405
	@$(CPPCHECK) --cppcheck-build-dir=$(STATIC)/cppcheck/sim_host -Iinclude -Ihal -Isim_host sim_host
	@echo "cppcheck: src/, hal/, sim_host/ clean (warning, style, performance, portability)"
test-analyzer: $(ANALYZE_HOST_OK) $(ANALYZE_ARM_OK)
	@echo "gcc -fanalyzer: $(words $(ANALYZE_HOST_OK)) host and $(words $(ANALYZE_ARM_OK)) Cortex-M4F sources clean"
test-misra:
	@mkdir -p $(STATIC)/misra
	@$(MISRA) -- $(MISRA_ARGS)
## misra-baseline: record the MISRA hits after a fix (tests/static/misra_baseline.txt, docs/misra.md)
misra-baseline:
	@mkdir -p $(STATIC)/misra
	@$(MISRA) --update -- $(MISRA_ARGS)
TEST_SUITES += test-static
