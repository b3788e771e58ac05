# MHeLFAGV wheel-controller firmware: host build, tests, target build.
# `make` builds the host library, tools and tests; `make test` runs every test.

BUILD      := build
HOST       := $(BUILD)/host
ASAN       := $(BUILD)/asan
ARMCHK     := $(BUILD)/arm-check

CC         ?= cc
ARM_CC     := arm-none-eabi-gcc
PY         := /usr/bin/python3

WARN       := -Wall -Wextra -Wpedantic -Wshadow -Wdouble-promotion -Wfloat-conversion \
              -Wstrict-prototypes -Wmissing-prototypes -Wundef -Wcast-align -Werror
STD        := -std=c11 -D_DEFAULT_SOURCE
FP         := -fno-math-errno
CFLAGS_HOST:= $(STD) $(WARN) $(FP) -O2 -g -Iinclude -Ihal
CFLAGS_ASAN:= $(STD) $(WARN) $(FP) -O1 -g -fno-omit-frame-pointer \
              -fsanitize=address,undefined -fno-sanitize-recover=all -Iinclude -Ihal
ARM_FLAGS  := -mthumb -mcpu=cortex-m4 -mfpu=fpv4-sp-d16 -mfloat-abi=hard
CFLAGS_ARM := $(STD) $(WARN) $(FP) $(ARM_FLAGS) -Os -ffunction-sections -fdata-sections \
              -fno-tree-loop-distribute-patterns -Iinclude -Ihal

# The pure control core: every .c in src/ (no HAL, no OS).
CORE_SRC   := $(wildcard src/*.c)
CORE_HDR   := $(wildcard include/agv/*.h) $(wildcard hal/*.h)
UNIT_SRC   := $(wildcard tests/unit/test_*.c)
SUPPORT_SRC:= $(wildcard tests/unit/support/*.c)

HOST_OBJ   := $(CORE_SRC:src/%.c=$(HOST)/core/%.o)
ASAN_OBJ   := $(CORE_SRC:src/%.c=$(ASAN)/core/%.o)
ARM_OBJ    := $(CORE_SRC:src/%.c=$(ARMCHK)/%.o)
UNIT_BIN   := $(UNIT_SRC:tests/unit/%.c=$(HOST)/tests/%)
UNIT_ASAN  := $(UNIT_SRC:tests/unit/%.c=$(ASAN)/tests/%)

.PHONY: all test test-unit test-asan arm-check bench setup clean demo
.DELETE_ON_ERROR:

all: $(HOST)/libagvcore.a $(UNIT_BIN)

# ---- host core library ---------------------------------------------------
$(HOST)/core/%.o: src/%.c $(CORE_HDR) | $(HOST)/core
	$(CC) $(CFLAGS_HOST) -c $< -o $@
$(HOST)/libagvcore.a: $(HOST_OBJ)
	$(AR) rcs $@ $^

$(ASAN)/core/%.o: src/%.c $(CORE_HDR) | $(ASAN)/core
	$(CC) $(CFLAGS_ASAN) -c $< -o $@
$(ASAN)/libagvcore.a: $(ASAN_OBJ)
	$(AR) rcs $@ $^

# ---- unit tests (cmocka), plain and sanitized -----------------------------
$(HOST)/tests/%: tests/unit/%.c $(SUPPORT_SRC) $(HOST)/libagvcore.a | $(HOST)/tests
	$(CC) $(CFLAGS_HOST) -Itests/unit $< $(SUPPORT_SRC) $(HOST)/libagvcore.a -lcmocka -lm -o $@
$(ASAN)/tests/%: tests/unit/%.c $(SUPPORT_SRC) $(ASAN)/libagvcore.a | $(ASAN)/tests
	$(CC) $(CFLAGS_ASAN) -Itests/unit $< $(SUPPORT_SRC) $(ASAN)/libagvcore.a -lcmocka -lm -o $@

test-unit: $(UNIT_BIN)
	@$(PY) tests/run_unit.py $(UNIT_BIN)
test-asan: $(UNIT_ASAN)
	@ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
	  $(PY) tests/run_unit.py $(UNIT_ASAN)

# ---- the core compiles warning-free for Cortex-M4F ------------------------
$(ARMCHK)/%.o: src/%.c $(CORE_HDR) | $(ARMCHK)
	$(ARM_CC) $(CFLAGS_ARM) -c $< -o $@
arm-check: $(ARM_OBJ)
	@echo "arm-check: $(words $(ARM_OBJ)) core objects built for Cortex-M4F without warnings"

# ---- set-up: installs the Debian packages the build and tests need ---------
setup:
	@sim_host/tools/setup-deps

# Component fragments (each owns its rules and appends its suites to TEST_SUITES).
TEST_SUITES := test-unit test-asan arm-check
-include $(sort $(wildcard tests/*/*.mk sim_host/*.mk hal/*/*.mk))

test: setup
	$(MAKE) --no-print-directory $(TEST_SUITES)
	@echo "make test: all suites passed"

$(HOST)/core $(ASAN)/core $(HOST)/tests $(ASAN)/tests $(ARMCHK):
	@mkdir -p $@

clean:
	rm -rf $(BUILD) out
