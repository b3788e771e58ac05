# CANopen (docs/canopen.md): the EDS files against the firmware's object
# dictionaries and against CiA 306, and the firmware on a real vcan0 driven
# by a CANopen master written in Python from CiA 301 / 402 (no CANopen
# library: independent of the firmware's C).
#   make test-canopen-eds    docs/canopen/*.eds: CiA 306 syntax and rules, and
#                            the same objects as od_cli prints, both directions
#   make test-canopen-vcan   the master against agv_sim --can vcan0 (with-vcan)

$(eval $(call host_program,host,od_cli,tests/canopen/od_cli.c,$(CORE_LIB),-lm))
OD_CLI := $(HOST)/od_cli
all: $(OD_CLI)

.PHONY: test-canopen-eds test-canopen-vcan
## test-canopen-eds: the EDS files against CiA 306 and the firmware's dictionaries
test-canopen-eds: $(OD_CLI)
	@$(PY) tests/canopen/test_eds.py --od-cli $(OD_CLI) docs/canopen/vehicle.eds docs/canopen/drive.eds
## test-canopen-vcan: a CANopen master (Python, from the standard) against agv_sim on vcan0
test-canopen-vcan: $(AGV_SIM) $(AGVCTL)
	@sim_host/vcan/with-vcan /usr/bin/python3 tests/canopen/test_canopen_vcan.py
TEST_SUITES += test-canopen-eds test-canopen-vcan
