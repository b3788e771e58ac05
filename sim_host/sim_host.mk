# The host simulation and host tools (sim_host/). Rooms:
#   plant/     the simulated physics: libagvplant.a
#   board/     the simulated board (the host HAL) and the SocketCAN adapter
#   faults/    fault injection: one spec syntax, one schedule
#   scenario/  motion scenarios (commanded twists as functions of time)
#   common/    code the programs share (telemetry decoder, random numbers)
#   agv_sim/   agv_sim: the firmware application on the simulated board
#   agvctl/    agvctl: the CLI for people on a real or virtual CAN bus
#   sweep/     agv_sim --summary: the run metrics of the robustness sweeps
#   vcan/      with-vcan: a real SocketCAN vcan0, through User-Mode Linux if needed
#   tools/     report generators, the demo script, setup-deps

PLANT_SRC    := $(wildcard sim_host/plant/*.c) sim_host/common/rng.c
BOARD_SRC    := sim_host/board/sim_board.c sim_host/board/socketcan.c
FAULTS_SRC   := $(wildcard sim_host/faults/*.c)
SCENARIO_SRC := sim_host/scenario/scenario.c
COMMON_SRC   := $(filter-out sim_host/common/rng.c,$(wildcard sim_host/common/*.c))

# The fast integrator's loops have small fixed sizes: unrolled they run ~15 %
# faster (same results: no reassociation, no FMA contraction on x86-64).
$(BUILD)/host/obj/sim_host/plant/dynamics_fast.o: CFLAGS_host += -O3 -funroll-loops

$(eval $(call host_library,host,libagvplant.a,$(PLANT_SRC)))
$(eval $(call host_library,asan,libagvplant.a,$(PLANT_SRC)))
PLANT_LIB      := $(HOST)/libagvplant.a
PLANT_LIB_ASAN := $(ASAN)/libagvplant.a

# The firmware application, unchanged, with the simulated board as its HAL.
AGV_SIM_SRC := $(APP_SRC) $(BOARD_SRC) $(FAULTS_SRC) $(SCENARIO_SRC) $(COMMON_SRC) \
               $(wildcard sim_host/agv_sim/*.c) $(wildcard sim_host/sweep/*.c)
$(eval $(call host_program,host,agv_sim,$(AGV_SIM_SRC),$(PLANT_LIB) $(CORE_LIB),-lm))

AGVCTL_SRC := $(wildcard sim_host/agvctl/*.c) sim_host/board/socketcan.c $(SCENARIO_SRC) \
              $(COMMON_SRC)
$(eval $(call host_program,host,agvctl,$(AGVCTL_SRC),$(CORE_LIB),-lm))

AGV_SIM := $(HOST)/agv_sim
AGVCTL  := $(HOST)/agvctl
all: $(PLANT_LIB) $(AGV_SIM) $(AGVCTL)

.PHONY: demo
## demo: the main job: firmware on vcan0 in real time, driven by agvctl (out/demo/)
demo: setup $(AGV_SIM) $(AGVCTL)
	@sim_host/vcan/with-vcan sim_host/tools/demo.sh
	@$(PY) sim_host/tools/plot_run.py out/demo/sim.csv out/demo --title "demo over vcan0" >/dev/null
	@$(PY) sim_host/tools/summary.py out/demo/sim.csv
	@$(PY) sim_host/tools/busload.py out/demo/candump.log
	@echo "demo: results in out/demo/: candump.log (bus, candump -L), telemetry.csv (decoded"
	@echo "      by agvctl monitor), sim.csv (telemetry + plant truth), path.png,"
	@echo "      wheel_speeds.png, torques.png, forces.png, agv_sim.log, drive.log"

SWEEP_RUNS ?= 1000
SWEEP_OUT  ?= out/sweep
.PHONY: sweep
## sweep: the full robustness sweep: 1000 randomised lock-step turning runs on every core (out/sweep/)
sweep: $(AGV_SIM)
	@$(PY) sim_host/tools/sweep.py --sim $(AGV_SIM) --runs $(SWEEP_RUNS) --profile wide --out $(SWEEP_OUT) \
	  --figdir docs/figures
