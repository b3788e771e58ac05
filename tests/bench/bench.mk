# make bench: host micro-benchmark of the control step (prints ns per step;
# the Cortex-M4F figure is make bench-target), the plant's fast integrator
# against its reference in one process, and agv_sim's lock-step turning run
# with either integrator, back to back (lockstep_ratio.py).

$(eval $(call host_program,host,bench_host,tests/bench/bench_host.c $(SCENARIO_SRC),\
    $(PLANT_LIB) $(CORE_LIB),-lm))
all: $(HOST)/bench_host

.PHONY: bench
## bench: ns per control step on this host; the plant's integrators and agv_sim lock-step, fast against reference
bench: $(HOST)/bench_host $(AGV_SIM)
	@$<
	@$(PY) tests/bench/lockstep_ratio.py $(AGV_SIM)
