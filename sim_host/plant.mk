# Simulated plant (sim_host/plant/plant.c): host library libagvsim.a and its tests.
# Included by the top Makefile; tests/plant/ is outside the generic
# tests/unit/test_*.c wildcard, so test_plant is built only by these rules.

SIM_PLANT_SRC  := sim_host/plant/plant.c
SIM_PLANT_HDR  := sim_host/plant/plant.h
SIM_PLANT_TEST := tests/plant/test_plant.c
SIM_CFLAGS     := -Isim_host

$(HOST)/plant/plant.o: $(SIM_PLANT_SRC) $(SIM_PLANT_HDR) $(CORE_HDR) | $(HOST)/plant
	$(CC) $(CFLAGS_HOST) $(SIM_CFLAGS) -c $< -o $@
$(HOST)/libagvsim.a: $(HOST)/plant/plant.o
	$(AR) rcs $@ $^

$(ASAN)/plant/plant.o: $(SIM_PLANT_SRC) $(SIM_PLANT_HDR) $(CORE_HDR) | $(ASAN)/plant
	$(CC) $(CFLAGS_ASAN) $(SIM_CFLAGS) -c $< -o $@
$(ASAN)/libagvsim.a: $(ASAN)/plant/plant.o
	$(AR) rcs $@ $^

# The plant library comes before the core library it calls (presets).
$(HOST)/plant/test_plant: $(SIM_PLANT_TEST) $(SUPPORT_SRC) $(HOST)/libagvsim.a $(HOST)/libagvcore.a | $(HOST)/plant
	$(CC) $(CFLAGS_HOST) $(SIM_CFLAGS) -Itests/unit $< $(SUPPORT_SRC) \
	  $(HOST)/libagvsim.a $(HOST)/libagvcore.a -lcmocka -lm -o $@
$(ASAN)/plant/test_plant: $(SIM_PLANT_TEST) $(SUPPORT_SRC) $(ASAN)/libagvsim.a $(ASAN)/libagvcore.a | $(ASAN)/plant
	$(CC) $(CFLAGS_ASAN) $(SIM_CFLAGS) -Itests/unit $< $(SUPPORT_SRC) \
	  $(ASAN)/libagvsim.a $(ASAN)/libagvcore.a -lcmocka -lm -o $@

$(HOST)/plant $(ASAN)/plant:
	@mkdir -p $@

.PHONY: test-plant test-plant-asan
all: $(HOST)/libagvsim.a $(HOST)/plant/test_plant

test-plant: $(HOST)/plant/test_plant
	@$(PY) tests/run_unit.py $<
test-plant-asan: $(ASAN)/plant/test_plant
	@ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
	  $(PY) tests/run_unit.py $<

TEST_SUITES += test-plant test-plant-asan
