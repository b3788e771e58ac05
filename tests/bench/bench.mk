# make bench: host micro-benchmark of the control step (prints ns per step).
.PHONY: bench
$(HOST)/bench_host: tests/bench/bench_host.c $(HOST)/libagvcore.a $(CORE_HDR) | $(HOST)/tests
	$(CC) $(CFLAGS_HOST) $< $(HOST)/libagvcore.a -lm -o $@
bench: $(HOST)/bench_host
	@$<
all: $(HOST)/bench_host
