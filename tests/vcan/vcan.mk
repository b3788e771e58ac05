# Tests on a real SocketCAN bus: vcan0 on the host kernel, or inside
# User-Mode Linux when the kernel has no CAN (sim_host/vcan/with-vcan).
#   make test-with-vcan         with-vcan itself: vcan up, exit status and output passed back
#   make test-agvctl-loopback   agvctl's frames checked with candump as the only peer
#   make test-vcan-firmware     the firmware (agv_sim) on vcan0 driven by a Python host
#                               built from the DBC and by agvctl, the CAN controller
#                               error frames, agvctl identify against a mismatched
#                               plant (one guest boot)

.PHONY: test-with-vcan test-agvctl-loopback test-vcan-firmware
## test-with-vcan: sim_host/vcan/with-vcan itself
test-with-vcan:
	@bash tests/vcan/test_with_vcan.sh
## test-agvctl-loopback: agvctl's frames on vcan0, checked with candump
test-agvctl-loopback: $(AGVCTL)
	@AGVCTL=$(AGVCTL) PY=$(PY) bash tests/vcan/test_agvctl_loopback.sh
## test-vcan-firmware: the firmware on vcan0, end to end
test-vcan-firmware: $(AGV_SIM) $(AGVCTL)
	@sim_host/vcan/with-vcan tests/vcan/run_firmware_suite.sh
TEST_SUITES += test-with-vcan test-agvctl-loopback test-vcan-firmware
