# The simulated plant (sim_host/plant/) against analytic solutions and
# physical invariants, plain and under ASan + UBSan.

$(eval $(call host_program,host,plant/test_plant,tests/plant/test_plant.c $(SUPPORT_SRC),\
    $(PLANT_LIB) $(CORE_LIB),-lcmocka -lm))
$(eval $(call host_program,asan,plant/test_plant,tests/plant/test_plant.c $(SUPPORT_SRC),\
    $(PLANT_LIB_ASAN) $(CORE_LIB_ASAN),-lcmocka -lm))
all: $(HOST)/plant/test_plant

.PHONY: test-plant test-plant-asan
## test-plant: the simulated plant against analytic solutions
test-plant: $(HOST)/plant/test_plant
	@$(PY) tests/run_unit.py $<
## test-plant-asan: the same under ASan + UBSan
test-plant-asan: $(ASAN)/plant/test_plant
	@$(ASAN_ENV) $(PY) tests/run_unit.py $<
TEST_SUITES += test-plant test-plant-asan
