# The board image (hal/stm32f405/firmware.mk) booted under qemu-system-arm
# (netduinoplus2 = STM32F405), plus two host builds of board code: the CAN
# bit-timing search compared with the reference-manual table, and the
# bounded waits of nv.c and can.c on a register model (hal_waits.c).

$(eval $(call host_program,host,target/can_timing_table,\
    tests/target/boot/can_timing_table.c hal/stm32f405/can_timing.c,,))
$(eval $(call host_program,host,target/hal_waits,\
    tests/target/boot/hal_waits.c hal/stm32f405/can_timing.c,,))
$(HOST)/obj/tests/target/boot/%.o $(HOST)/obj/hal/stm32f405/%.o: INC := -Iinclude -Ihal -Ihal/stm32f405

.PHONY: test-target-boot
## test-target-boot: the board image boots under QEMU; CAN bit timing
test-target-boot: firmware $(HOST)/target/can_timing_table $(HOST)/target/hal_waits
	$(HOST)/target/hal_waits
	$(PY) tests/target/boot/test_boot.py --elf $(FW_ELF) --seconds 20 \
	  --timing-table $(HOST)/target/can_timing_table
TEST_SUITES += test-target-boot
