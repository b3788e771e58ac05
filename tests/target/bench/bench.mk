# Executed instructions per control tick on Cortex-M4F, counted exactly
# under QEMU (-icount shift=0: TIM2 advances once per instruction on the
# netduinoplus2 model; calibrated against known instruction blocks).
#
#   make bench-target       -Os (the firmware's CFLAGS_ARM) and -O2 numbers,
#                           plus a per-function profile of one tick and a
#                           cycle estimate of it (cycles.py: the model is in
#                           its docstring and in docs/performance.md)
#   make test-bench-target  fails when the -Os full-tick median exceeds
#                           BENCH_TICK_BUDGET or the calibration is off
# Uses the target unit tests' objects and flags (tests/target/unit/unit.mk,
# included before this file).

# Budget for the -Os full-tick median (decode TWIST_CMD + agv_control_step +
# encode WHEEL_SPEED): measured median 4106 instructions (was 9110 before
# the hot-path work: precomputed observer and filter gains, table CRC,
# word-wise codec, inline min/max/floor), +25 % headroom. Then the default
# became the reference generator (interpolation and limits, +450) and the
# dynamic feed-forward loop with plant following (+650): 5294, +6 %.
# Then straight-line codec paths for the per-tick messages, the prepared
# encoder geometry, per-wheel code written out, fewer libc calls: 4462, +5 % (4424 after main's estimator rework).
# Then the bench itself was fixed: the decoded command now reaches the
# controller (cmd_new), so the wheels move and the limiter works: 5652 for
# the same code (with the per-wheel motor models). Encoder, PID and
# feed-forward inline in the control tick, the limiter unrolled for its four
# coordinates, one sin/cos pair: 4425, +5 %.
# Then count matching in the speed loop (docs/speed-loop.md, design item 4;
# a behaviour change: the wheel's jerk within its limit): 4724. Then the
# second round (per-tick checks once per tick, the busy tick's specialised
# wheel loop, limiter, interpolator, kinematics, codec, the payload close
# split), bit-identical: 3955. Then the third round (docs/performance.md:
# the busy tick's preconditions, the encoder's angle count, prepared
# limits, the interpolator, kinematics and odometry inline, the node's
# one-call TWIST_CMD receive, the payload close over two ticks): 3149, +5 %.
# The project goal is <= 2000; lower this as the core gets faster.
BENCH_TICK_BUDGET ?= 3310

BENCH_DIR    := tests/target/bench
BENCH_OUT    := $(TGT)/bench
BENCH_QEMU   := timeout 120 $(TGT_QEMU) -M netduinoplus2 -icount shift=0 \
                -semihosting-config enable=on,target=native \
                -nographic -monitor none -serial null
# The bench images respect the chip's 128 KiB of SRAM (the linker default).
BENCH_LDFLAGS:= $(TGT_LDFLAGS)
BENCH_O2_CORE:= $(CORE_SRC:src/%.c=$(BENCH_OUT)/o2/core/%.o)
# The -Os profiling image: the firmware's flags plus -g (the same code; the
# line table lets profile.py --by-file count inlined code where it is written).
BENCH_G_CORE := $(CORE_SRC:src/%.c=$(BENCH_OUT)/osg/core/%.o)

.PHONY: bench-target test-bench-target
DEPFILES     += $(patsubst %.o,%.d,$(BENCH_O2_CORE) $(BENCH_G_CORE) $(foreach o,os o2,$(BENCH_OUT)/$(o)/bench.o \
                  $(BENCH_OUT)/$(o)/bench_prof.o))

# -Os: the firmware's flags exactly (core objects shared with test-target-unit).
$(BENCH_OUT)/os/bench.o: $(BENCH_DIR)/bench.c | $(BENCH_OUT)/os
	$(ARM_CC) $(CFLAGS_ARM) -DBENCH_OPT='"-Os"' $(DEPFLAGS) -c $< -o $@
$(BENCH_OUT)/os/bench_prof.o: $(BENCH_DIR)/bench.c | $(BENCH_OUT)/os
	$(ARM_CC) $(CFLAGS_ARM) -g -DBENCH_OPT='"-Os"' -DBENCH_PROFILE $(DEPFLAGS) -c $< -o $@
$(BENCH_OUT)/osg/core/%.o: src/%.c | $(BENCH_OUT)/osg/core
	$(ARM_CC) $(CFLAGS_ARM) -g $(DEPFLAGS) -c $< -o $@
# -O2: the same flags with -O2 last (it overrides -Os), core rebuilt too.
$(BENCH_OUT)/o2/core/%.o: src/%.c | $(BENCH_OUT)/o2/core
	$(ARM_CC) $(CFLAGS_ARM) -O2 $(DEPFLAGS) -c $< -o $@
$(BENCH_OUT)/o2/bench.o: $(BENCH_DIR)/bench.c | $(BENCH_OUT)/o2
	$(ARM_CC) $(CFLAGS_ARM) -O2 -DBENCH_OPT='"-O2"' $(DEPFLAGS) -c $< -o $@
$(BENCH_OUT)/o2/bench_prof.o: $(BENCH_DIR)/bench.c | $(BENCH_OUT)/o2
	$(ARM_CC) $(CFLAGS_ARM) -O2 -DBENCH_OPT='"-O2"' -DBENCH_PROFILE $(DEPFLAGS) -c $< -o $@

$(BENCH_OUT)/bench-os.elf: $(BENCH_OUT)/os/bench.o $(TGT)/rt/startup.o $(TGT_CORE_OBJ) \
                           $(TGT_DIR)/target_image.ld
	$(ARM_CC) $(BENCH_LDFLAGS) $(filter %.o,$^) $(TGT_LDLIBS) -o $@
$(BENCH_OUT)/bench-prof-os.elf: $(BENCH_OUT)/os/bench_prof.o $(TGT)/rt/startup.o \
                                $(BENCH_G_CORE) $(TGT_DIR)/target_image.ld
	$(ARM_CC) $(BENCH_LDFLAGS) $(filter %.o,$^) $(TGT_LDLIBS) -o $@
$(BENCH_OUT)/bench-o2.elf: $(BENCH_OUT)/o2/bench.o $(TGT)/rt/startup.o $(BENCH_O2_CORE) \
                           $(TGT_DIR)/target_image.ld
	$(ARM_CC) $(BENCH_LDFLAGS) $(filter %.o,$^) $(TGT_LDLIBS) -o $@
$(BENCH_OUT)/bench-prof-o2.elf: $(BENCH_OUT)/o2/bench_prof.o $(TGT)/rt/startup.o \
                                $(BENCH_O2_CORE) $(TGT_DIR)/target_image.ld
	$(ARM_CC) $(BENCH_LDFLAGS) $(filter %.o,$^) $(TGT_LDLIBS) -o $@

.SECONDARY: $(BENCH_O2_CORE) $(BENCH_G_CORE)

BENCH_ELF := $(BENCH_OUT)/bench-os.elf $(BENCH_OUT)/bench-o2.elf \
             $(BENCH_OUT)/bench-prof-os.elf $(BENCH_OUT)/bench-prof-o2.elf
## bench-target: instructions per control tick on the Cortex-M4F (QEMU), with a profile
bench-target: $(BENCH_ELF)
	@$(BENCH_QEMU) -kernel $(BENCH_OUT)/bench-os.elf 2>&1
	@$(BENCH_QEMU) -kernel $(BENCH_OUT)/bench-o2.elf 2>&1
	@$(PY) $(BENCH_DIR)/profile.py --qemu $(TGT_QEMU) --label=-Os --by-file $(BENCH_OUT)/bench-prof-os.elf
	@$(PY) $(BENCH_DIR)/profile.py --qemu $(TGT_QEMU) --label=-O2 $(BENCH_OUT)/bench-prof-o2.elf
	@$(PY) $(BENCH_DIR)/cycles.py --qemu $(TGT_QEMU) --label=-Os $(BENCH_OUT)/bench-prof-os.elf
	@$(PY) $(BENCH_DIR)/cycles.py --qemu $(TGT_QEMU) --label=-O2 $(BENCH_OUT)/bench-prof-o2.elf

## test-bench-target: fails when the -Os tick median exceeds BENCH_TICK_BUDGET
test-bench-target: $(BENCH_OUT)/bench-os.elf
	@$(BENCH_QEMU) -kernel $< > $(BENCH_OUT)/bench-os.txt 2>&1; rc=$$?; \
	  cat $(BENCH_OUT)/bench-os.txt; \
	  if [ $$rc -ne 0 ]; then echo "test-bench-target: FAILED (image exit $$rc:" \
	    "calibration or codec errors)"; exit 1; fi; \
	  med=$$(sed -n 's/.*full-tick-median=\([0-9]*\).*/\1/p' $(BENCH_OUT)/bench-os.txt); \
	  if [ -z "$$med" ]; then echo "test-bench-target: FAILED (no median)"; exit 1; fi; \
	  if [ $$med -gt $(BENCH_TICK_BUDGET) ]; then \
	    echo "test-bench-target: FAILED: median $$med > budget $(BENCH_TICK_BUDGET) instructions"; \
	    exit 1; fi; \
	  echo "test-bench-target: median $$med <= budget $(BENCH_TICK_BUDGET) instructions: OK"

$(BENCH_OUT)/os $(BENCH_OUT)/o2 $(BENCH_OUT)/o2/core $(BENCH_OUT)/osg/core:
	@mkdir -p $@

TEST_SUITES += test-bench-target
