# STM32F405 wheel-controller image (included by the top Makefile).
#   make firmware          build/stm32f405/agv_fw.{elf,bin,hex,map} + checks
#   make flash             program the board with openocd + ST-Link
# Its boot test under qemu-system-arm is tests/target/boot/boot.mk.
#
# The image links the control core (src/*.c), the application (src/app/*.c)
# and this HAL, all with CFLAGS_ARM (warnings are errors), newlib's libm and
# the nano libc for memcpy/memset only. fw_check.py then enforces: flash use
# <= 64 KiB, static RAM (.stack + .data + .bss + .noinit + .fault_stack)
# <= 20 KiB, no malloc/free/printf-family or double-precision helpers in the
# image, and the worst-case stack (call graph + interrupt nesting) within
# the reserved main stack.

FW         := $(BUILD)/stm32f405
FW_ELF     := $(FW)/agv_fw.elf
FW_BIN     := $(FW)/agv_fw.bin
FW_HEX     := $(FW)/agv_fw.hex
FW_MAP     := $(FW)/agv_fw.map
FW_HAL_DIR := hal/stm32f405
FW_STACK   := 8192  # worst case about 7.5 KiB (make firmware prints it; four reference models in the config): 0.5 KiB margin
FW_VERSION  = $(shell git describe --always --dirty 2>/dev/null || echo dev)

FW_SRC     := $(CORE_SRC) $(APP_SRC) $(wildcard $(FW_HAL_DIR)/*.c)
FW_OBJ     := $(FW_SRC:%.c=$(FW)/obj/%.o)
DEPFILES   += $(FW_OBJ:.o=.d)

FW_CFLAGS  := $(CFLAGS_ARM) -g -I$(FW_HAL_DIR) -fstack-usage -fcallgraph-info=su \
              -DAGV_FW_VERSION='"$(FW_VERSION)"'
FW_LDFLAGS := $(ARM_FLAGS) -nostdlib -T $(FW_HAL_DIR)/stm32f405.ld \
              -Wl,--defsym=AGV_MAIN_STACK=$(FW_STACK) -Wl,--gc-sections \
              -Wl,-Map=$(FW_MAP) \
              -Wl,--print-memory-usage -Wl,--fatal-warnings -Wl,--no-warn-rwx-segments
FW_LIBS    := -Wl,--start-group -lm -lc_nano -lgcc -Wl,--end-group
ARM_PREFIX := $(ARM_CC:%gcc=%)

.PHONY: firmware flash

## firmware: the board image build/stm32f405/agv_fw.{elf,bin,hex} with its size, RAM and stack checks
firmware: $(FW)/check.ok $(FW_BIN) $(FW_HEX)

# The banner carries the version: rebuild hal_init.o when it changes.
$(FW)/version.stamp: fw-version-check
	@mkdir -p $(@D); v='$(FW_VERSION)'; [ "$$(cat $@ 2>/dev/null)" = "$$v" ] || echo "$$v" > $@
$(FW)/obj/$(FW_HAL_DIR)/hal_init.o: $(FW)/version.stamp
# Relink when the link options change (stack size, script).
$(FW)/ldflags.stamp: fw-version-check
	@mkdir -p $(@D); v='$(FW_LDFLAGS)'; [ "$$(cat $@ 2>/dev/null)" = "$$v" ] || echo "$$v" > $@
.PHONY: fw-version-check

$(FW)/obj/%.o: %.c
	@mkdir -p $(dir $@)
	$(ARM_CC) $(FW_CFLAGS) $(DEPFLAGS) -c $< -o $@

$(FW_ELF): $(FW_OBJ) $(FW_HAL_DIR)/stm32f405.ld $(FW)/ldflags.stamp
	$(ARM_CC) $(FW_LDFLAGS) $(FW_OBJ) $(FW_LIBS) -o $@
	$(ARM_PREFIX)size $@

# .bin spans everything loadable; the gap over the parameter sectors is
# filled with 0xFF. Program the .elf or .hex, which leave those sectors alone.
$(FW_BIN): $(FW_ELF)
	$(ARM_PREFIX)objcopy -O binary --gap-fill 0xFF $< $@
$(FW_HEX): $(FW_ELF)
	$(ARM_PREFIX)objcopy -O ihex $< $@

$(FW)/check.ok: $(FW_ELF) $(FW_HAL_DIR)/fw_check.py $(FW_HAL_DIR)/stack_check.py
	$(PY) $(FW_HAL_DIR)/fw_check.py --elf $(FW_ELF) --objdir $(FW)/obj \
	  --board $(FW_HAL_DIR)/board.h --tool-prefix $(ARM_PREFIX) \
	  --flash-budget 131072 --ram-budget 24576 --report $(FW)/report.txt
	@touch $@

## flash: program the board with openocd and an ST-Link (writes the .elf: stored parameters survive)
flash: firmware
	openocd -f interface/stlink.cfg -f target/stm32f4x.cfg \
	  -c "program $(FW_ELF) verify reset exit"
