# agvctl on a real (virtual) CAN bus: tests/vcan/test_agvctl_loopback.sh
# re-invokes itself once inside sim_host/vcan/with-vcan (one UML boot) and checks
# agvctl's frames with candump as the only peer. Included by the top Makefile.

.PHONY: test-agvctl-loopback

test-agvctl-loopback: $(HOST)/agvctl
	@AGVCTL=$(HOST)/agvctl PY=$(PY) bash tests/vcan/test_agvctl_loopback.sh

TEST_SUITES += test-agvctl-loopback

# sim_host/vcan/with-vcan itself: vcan up, exit status and output passed back.
.PHONY: test-with-vcan
test-with-vcan:
	@bash tests/vcan/test_with_vcan.sh
TEST_SUITES += test-with-vcan
