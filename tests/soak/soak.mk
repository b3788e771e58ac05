# The soak: the firmware on the simulated board for a simulated day, lock-step,
# with a random host, random faults, parameter writes and saves, and probes at
# every wrap of the 32-bit microsecond clock (docs/simulation.md, "Soak").
#   make soak        24.5 simulated hours (20 clock wraps); prints its figures
#   make test-soak   the same for 75 simulated minutes (one wrap), in make test

SOAK := $(HOST)/soak/agv_soak
$(eval $(call host_program,host,soak/agv_soak,\
    tests/soak/soak.c $(APP_SRC) $(BOARD_SRC) $(FAULTS_SRC) $(COMMON_SRC),\
    $(PLANT_LIB) $(CORE_LIB),-lm))
all: $(SOAK)

SOAK_HOURS ?= 24.5
SOAK_SEED  ?= 1
# The reduced plant: 4 sub-steps of 250 us per tick instead of 20 of 50 us
# (4.3 times faster; the truth the criteria need is all there). 50 = full.
SOAK_SUBSTEP_US ?= 250

.PHONY: soak test-soak
## soak: 24.5 simulated hours of random commands, faults, parameter writes and saves (10-15 min)
soak: $(SOAK)
	@mkdir -p out/soak
	@$(SOAK) --hours $(SOAK_HOURS) --seed $(SOAK_SEED) --substep-us $(SOAK_SUBSTEP_US) \
	  >out/soak/soak.txt 2>out/soak/firmware.log; rc=$$?; cat out/soak/soak.txt; exit $$rc
## test-soak: the soak shortened to 75 simulated minutes (one wrap of the microsecond clock)
test-soak: $(SOAK)
	@$(SOAK) --hours 1.25 --reset-phase-min 4 --seed 2 --substep-us $(SOAK_SUBSTEP_US) 2>/dev/null
TEST_SUITES += test-soak
