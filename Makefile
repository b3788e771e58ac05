# MHeLFAGV wheel-controller firmware: host build, tests, board image.
#
#   make            the host libraries, agv_sim, agvctl and every host test program
#   make test       every test suite (TEST_SUITES, collected by tests/tests.mk)
#   make demo       the main job: the firmware on vcan0, driven over CAN (README)
#   make help       every target with one line on what it does
#
# The build has one fragment per room, included explicitly in dependency order:
#   src/core.mk                 the pure core: libagvcore.a, the Cortex-M4F check
#   sim_host/sim_host.mk        the simulated plant and board, agv_sim, agvctl, make demo
#   sim_host/tools/docs.mk      generated docs and figures (make paper, make docs)
#   hal/stm32f405/firmware.mk   the board image (make firmware, make flash)
#   tests/tests.mk              the test suites (each in its own tests/<suite>/ fragment)
# Every host C file is compiled by one object rule per flavour (host, asan) with
# -MMD dependencies; every host program and library is made by one macro below.

BUILD      := build
HOST       := $(BUILD)/host
ASAN       := $(BUILD)/asan

CC         ?= cc
ARM_CC     := arm-none-eabi-gcc
PY         := /usr/bin/python3

WARN       := -Wall -Wextra -Wpedantic -Wshadow -Wdouble-promotion -Wfloat-conversion \
              -Wstrict-prototypes -Wmissing-prototypes -Wundef -Wcast-align -Werror
STD        := -std=c11 -D_DEFAULT_SOURCE
FP         := -fno-math-errno
DEPFLAGS   := -MMD -MP
CFLAGS_host:= $(STD) $(WARN) $(FP) -O2 -g
CFLAGS_asan:= $(STD) $(WARN) $(FP) -O1 -g -fno-omit-frame-pointer \
              -fsanitize=address,undefined -fno-sanitize-recover=all
ARM_FLAGS  := -mthumb -mcpu=cortex-m4 -mfpu=fpv4-sp-d16 -mfloat-abi=hard
CFLAGS_ARM := $(STD) $(WARN) $(FP) $(ARM_FLAGS) -Os -ffunction-sections -fdata-sections \
              -fno-tree-loop-distribute-patterns -Iinclude -Ihal

# Include folders by room: the core sees only its own headers and the HAL's;
# host code also sees sim_host/ (its includes are relative to it); tests
# also see their support code.
INC_core   := -Iinclude -Ihal
INC_sim    := $(INC_core) -Isim_host
INC_tests  := $(INC_sim) -Itests/unit

.PHONY: all test help setup clean
.DELETE_ON_ERROR:

all:

# ---- one way to build host code ------------------------------------------------
# Object of source S in flavour F (host or asan): build/F/obj/S.o (+ .d).
obj = $(patsubst %.c,$(BUILD)/$(1)/obj/%.o,$(2))

$(BUILD)/host/obj/%.o: %.c
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_host) $(INC) $(DEPFLAGS) -c $< -o $@
$(BUILD)/asan/obj/%.o: %.c
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_asan) $(INC) $(DEPFLAGS) -c $< -o $@

# The include folders follow the source's room (pattern-specific).
$(BUILD)/host/obj/src/%.o $(BUILD)/asan/obj/src/%.o: INC := $(INC_core)
$(BUILD)/host/obj/sim_host/%.o $(BUILD)/asan/obj/sim_host/%.o: INC := $(INC_sim)
$(BUILD)/host/obj/tests/%.o $(BUILD)/asan/obj/tests/%.o: INC := $(INC_tests)

# $(call host_library,F,NAME,SOURCES): build/F/NAME (an archive).
define host_library
$(BUILD)/$(1)/$(2): $(call obj,$(1),$(3))
	@rm -f $$@
	$$(AR) rcs $$@ $$^
DEPFILES += $(patsubst %.o,%.d,$(call obj,$(1),$(3)))
endef

# $(call host_program,F,NAME,SOURCES,ARCHIVES,LDLIBS): build/F/NAME from the
# sources' objects and the archives (archives after the objects that use them).
define host_program
$(BUILD)/$(1)/$(2): $(call obj,$(1),$(3)) $(4)
	@mkdir -p $$(@D)
	$$(CC) $$(CFLAGS_$(1)) $(call obj,$(1),$(3)) $(4) $(5) -o $$@
DEPFILES += $(patsubst %.o,%.d,$(call obj,$(1),$(3)))
endef

# ---- the rooms ---------------------------------------------------------------------
TEST_SUITES :=
include src/core.mk
include sim_host/sim_host.mk
include sim_host/tools/docs.mk
include hal/stm32f405/firmware.mk
include tests/tests.mk

# ---- top-level targets ----------------------------------------------------------------
## setup: install the Debian packages the build and the tests need (as root)
setup:
	@sim_host/tools/setup-deps

## test: run every test suite (after setup)
test: setup
	$(MAKE) --no-print-directory $(TEST_SUITES)
	@echo "make test: all suites passed"

## help: this list
help:
	@sed -n 's/^## \([^:]*\): */  \1\t/p' $(MAKEFILE_LIST) | expand -t 26
	@echo "  test suites (make test runs them all):"
	@echo "$(TEST_SUITES)" | tr ' ' '\n' | sed 's/^/    /'

## clean: remove build/ and out/
clean:
	rm -rf $(BUILD) out

-include $(DEPFILES)
