# make bench: host micro-benchmark of the control step (prints ns per step;
# the Cortex-M4F figure is make bench-target).

$(eval $(call host_program,host,bench_host,tests/bench/bench_host.c,$(CORE_LIB),-lm))
all: $(HOST)/bench_host

.PHONY: bench
## bench: ns per control step on this host
bench: $(HOST)/bench_host
	@$<
