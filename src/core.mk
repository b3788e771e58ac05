# The pure control core (src/*.c): no HAL, no clock, no globals, no allocation.
#   build/host/libagvcore.a, build/asan/libagvcore.a   for host programs and tests
#   make arm-check                                     the core for Cortex-M4F, warnings as errors
# src/app/ (the application loop, the only HAL caller) is not part of the core
# library: each program that runs the firmware links it with its one HAL.

CORE_SRC := $(wildcard src/*.c)
APP_SRC  := $(wildcard src/app/*.c)

$(eval $(call host_library,host,libagvcore.a,$(CORE_SRC)))
$(eval $(call host_library,asan,libagvcore.a,$(CORE_SRC)))
CORE_LIB      := $(HOST)/libagvcore.a
CORE_LIB_ASAN := $(ASAN)/libagvcore.a
all: $(CORE_LIB)

ARMCHK     := $(BUILD)/arm-check
ARMCHK_OBJ := $(CORE_SRC:src/%.c=$(ARMCHK)/%.o)
DEPFILES   += $(ARMCHK_OBJ:.o=.d)

$(ARMCHK)/%.o: src/%.c
	@mkdir -p $(@D)
	$(ARM_CC) $(CFLAGS_ARM) $(DEPFLAGS) -c $< -o $@

.PHONY: arm-check
## arm-check: compile the core for Cortex-M4F (warnings are errors)
arm-check: $(ARMCHK_OBJ)
	@echo "arm-check: $(words $(ARMCHK_OBJ)) core objects built for Cortex-M4F without warnings"
TEST_SUITES += arm-check
