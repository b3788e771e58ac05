# The simulated plant (sim_host/plant/) against analytic solutions and
# physical invariants, with either integrator, plain and under ASan + UBSan;
# the fast integrator against the reference over the turning scenario
# (test_equivalence, plain only).

$(eval $(call host_program,host,plant/test_plant,tests/plant/test_plant.c $(SUPPORT_SRC),\
    $(PLANT_LIB) $(CORE_LIB),-lcmocka -lm))
$(eval $(call host_program,asan,plant/test_plant,tests/plant/test_plant.c $(SUPPORT_SRC),\
    $(PLANT_LIB_ASAN) $(CORE_LIB_ASAN),-lcmocka -lm))
$(eval $(call host_program,host,plant/test_equivalence,tests/plant/test_equivalence.c \
    $(SCENARIO_SRC) $(SUPPORT_SRC),$(PLANT_LIB) $(CORE_LIB),-lcmocka -lm))
all: $(HOST)/plant/test_plant $(HOST)/plant/test_equivalence

.PHONY: test-plant test-plant-asan
## test-plant: the simulated plant against analytic solutions (both integrators), the fast against the reference
test-plant: $(HOST)/plant/test_plant $(HOST)/plant/test_equivalence
	@$(PY) tests/run_unit.py $^
## test-plant-asan: the same under ASan + UBSan
test-plant-asan: $(ASAN)/plant/test_plant
	@$(ASAN_ENV) $(PY) tests/run_unit.py $<
TEST_SUITES += test-plant test-plant-asan
