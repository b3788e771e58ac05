# Unit tests on the real instruction set: the host cmocka tests
# (tests/unit/test_*.c), compiled unchanged with the firmware's flags for
# Cortex-M4F against a cmocka subset (tests/target/unit/cmocka/), linked
# with the core compiled for the target and newlib's semihosting library,
# and run under qemu-system-arm -M netduinoplus2.
#
#   make test-target-unit         build and run every image, aggregate result
#   make target-float-crosscheck  host vs target bit comparison (report only)
TGT          := $(BUILD)/target
TGT_DIR      := tests/target/unit
TGT_QEMU     := qemu-system-arm
# Per image, wall time: it only catches a hang. QEMU emulates in one thread, so the
# slowest image (test_control, about 2 minutes quiet) takes several times that on a
# loaded machine.
TGT_TIMEOUT  ?= 900

# Tests that cannot run on the target, with the reason (names without .c):
#   (none so far)
TARGET_UNIT_EXCLUDE :=

# The firmware's flags, plus the cmocka subset ahead of the host's header.
TGT_CFLAGS   := $(CFLAGS_ARM) -I$(TGT_DIR)/cmocka
TGT_LDFLAGS  := $(ARM_FLAGS) --specs=rdimon.specs -nostartfiles \
                -T $(TGT_DIR)/target_image.ld -Wl,--gc-sections
# The unit images run only under QEMU, whose STM32F405 maps 192 KiB of SRAM
# (the chip has 128 KiB): test_speed_pid keeps 2 x 64000 B of step-response
# samples in .bss, which does not fit in 128 KiB.
TGT_UNIT_RAM := 192K
TGT_LDLIBS   := -lm

TGT_CORE_OBJ := $(CORE_SRC:src/%.c=$(TGT)/core/%.o)
TGT_RT_OBJ   := $(TGT)/rt/startup.o $(TGT)/rt/cmocka.o
TGT_SUP_OBJ  := $(patsubst tests/unit/support/%.c,$(TGT)/support/%.o,\
                  $(wildcard tests/unit/support/*.c))
TGT_UNIT_SRC := $(filter-out $(TARGET_UNIT_EXCLUDE:%=tests/unit/%.c),\
                  $(wildcard tests/unit/test_*.c))
TGT_UNIT_ELF := $(TGT_UNIT_SRC:tests/unit/%.c=$(TGT)/unit/%.elf)

DEPFILES     += $(patsubst %.o,%.d,$(TGT_CORE_OBJ) $(TGT_RT_OBJ) $(TGT_SUP_OBJ) \
                  $(TGT_UNIT_SRC:tests/unit/%.c=$(TGT)/unit/%.o) $(TGT)/unit/crosscheck.o)

.PHONY: test-target-unit

$(TGT)/core/%.o: src/%.c | $(TGT)/core
	$(ARM_CC) $(TGT_CFLAGS) $(DEPFLAGS) -c $< -o $@
$(TGT)/rt/%.o: $(TGT_DIR)/%.c | $(TGT)/rt
	$(ARM_CC) $(TGT_CFLAGS) $(DEPFLAGS) -c $< -o $@
$(TGT)/rt/%.o: $(TGT_DIR)/cmocka/%.c | $(TGT)/rt
	$(ARM_CC) $(TGT_CFLAGS) $(DEPFLAGS) -c $< -o $@
$(TGT)/support/%.o: tests/unit/support/%.c | $(TGT)/support
	$(ARM_CC) $(TGT_CFLAGS) -Itests/unit $(DEPFLAGS) -c $< -o $@
$(TGT)/unit/%.o: tests/unit/%.c | $(TGT)/unit
	$(ARM_CC) $(TGT_CFLAGS) -Itests/unit $(DEPFLAGS) -c $< -o $@
$(TGT)/unit/%.elf: $(TGT)/unit/%.o $(TGT_SUP_OBJ) $(TGT_RT_OBJ) $(TGT_CORE_OBJ) \
                   $(TGT_DIR)/target_image.ld
	$(ARM_CC) $(TGT_LDFLAGS) -Wl,--defsym=RAM_SIZE=$(TGT_UNIT_RAM) $(filter %.o,$^) \
	  $(TGT_LDLIBS) -o $@

# Keep the objects (they are only reached through pattern rules).
.SECONDARY: $(TGT_CORE_OBJ) $(TGT_RT_OBJ) $(TGT_SUP_OBJ) \
            $(TGT_UNIT_SRC:tests/unit/%.c=$(TGT)/unit/%.o)

## test-target-unit: the core's unit tests on the Cortex-M4F under QEMU
test-target-unit: $(TGT_UNIT_ELF)
	@$(PY) $(TGT_DIR)/run_target.py --timeout $(TGT_TIMEOUT) --qemu $(TGT_QEMU) $^

# Host-versus-target float comparison (informational: prints differences,
# fails only if a run fails). Same source, host libm versus newlib.
$(eval $(call host_program,host,target/crosscheck-host,$(TGT_DIR)/crosscheck.c,$(CORE_LIB),-lm))
$(TGT)/unit/crosscheck.o: $(TGT_DIR)/crosscheck.c | $(TGT)/unit
	$(ARM_CC) $(TGT_CFLAGS) $(DEPFLAGS) -c $< -o $@
$(TGT)/unit/crosscheck.elf: $(TGT)/unit/crosscheck.o $(TGT)/rt/startup.o $(TGT_CORE_OBJ) \
                            $(TGT_DIR)/target_image.ld
	$(ARM_CC) $(TGT_LDFLAGS) $(filter %.o,$^) $(TGT_LDLIBS) -o $@

.PHONY: target-float-crosscheck
## target-float-crosscheck: the same float code on host and M4F, bit for bit (report only)
target-float-crosscheck: $(HOST)/target/crosscheck-host $(TGT)/unit/crosscheck.elf
	@$(PY) $(TGT_DIR)/crosscheck.py --qemu $(TGT_QEMU) $^

$(TGT)/core $(TGT)/rt $(TGT)/support $(TGT)/unit:
	@mkdir -p $@

TEST_SUITES += test-target-unit
