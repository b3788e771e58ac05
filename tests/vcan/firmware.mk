# The firmware over a real SocketCAN vcan (User-Mode Linux when the kernel
# has no CAN): one guest boot runs every firmware bus test.
.PHONY: test-vcan-firmware
test-vcan-firmware: $(HOST)/agv_sim $(HOST)/agvctl
	@sim_host/vcan/with-vcan tests/vcan/run_firmware_suite.sh
TEST_SUITES += test-vcan-firmware
