# The soak: the firmware on the simulated board for a simulated day, lock-step,
# with a random host, random faults, parameter writes and saves, and probes at
# every wrap of the 32-bit microsecond clock (docs/simulation.md, "Soak").
#   make soak        24.5 simulated hours (20 clock wraps); prints its figures
#   make test-soak   the same for 75 simulated minutes (one wrap), in make test:
#                    about 30 s of wall time (1 min on a loaded 2-core machine)

SOAK := $(HOST)/soak/agv_soak
$(eval $(call host_program,host,soak/agv_soak,\
    tests/soak/soak.c $(APP_SRC) $(BOARD_SRC) $(FAULTS_SRC) $(COMMON_SRC),\
    $(PLANT_LIB) $(CORE_LIB),-lm))
all: $(SOAK)

SOAK_HOURS ?= 24.5
SOAK_SEED  ?= 1
# The plant: the fast integrator (one 1 ms ROS4 sub-step per tick, split where
# it must) by default; SOAK_ARGS="--integrator reference" for the reference
# one (50 us sub-steps, about 15 times slower).
SOAK_ARGS  ?=

.PHONY: soak test-soak
## soak: 24.5 simulated hours of random commands, faults, parameter writes and saves (about 8 min)
soak: $(SOAK)
	@mkdir -p out/soak
	@$(SOAK) --hours $(SOAK_HOURS) --seed $(SOAK_SEED) $(SOAK_ARGS) \
	  >out/soak/soak.txt 2>out/soak/firmware.log; rc=$$?; cat out/soak/soak.txt; exit $$rc
## test-soak: the soak shortened to 75 simulated minutes (one wrap of the microsecond clock, about 30 s)
test-soak: $(SOAK)
	@$(SOAK) --hours 1.25 --reset-phase-min 4 --seed 2 $(SOAK_ARGS) 2>/dev/null
TEST_SUITES += test-soak
