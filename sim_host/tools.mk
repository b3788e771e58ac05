# Host tools over SocketCAN: agvctl (sim_host/agvctl/, one file per command
# group) with the SocketCAN adapter, the scenarios and the telemetry decoder.
# Included by the top Makefile (uses HOST, CFLAGS_HOST, CORE_HDR).
#
# SIM_SOCKETCAN_SRC / SIM_SCENARIO_SRC / SIM_TELEMETRY_SRC: for other host
# programs (agv_sim) that link the same adapter, scenarios and decoder;
# compile them with -Isim_host.

SIM_SOCKETCAN_SRC := sim_host/board/socketcan.c
SIM_SCENARIO_SRC  := sim_host/scenario/scenario.c
SIM_TELEMETRY_SRC := sim_host/common/telemetry.c
SIM_TOOLS_HDR     := sim_host/board/socketcan.h sim_host/scenario/scenario.h \
                     sim_host/common/telemetry.h sim_host/agvctl/agvctl.h

AGVCTL_SRC := $(addprefix sim_host/agvctl/,main.c args.c util.c bus.c cmd_mode.c \
                cmd_motion.c cmd_param.c cmd_monitor.c cmd_drive.c cmd_rest.c cmd_raw.c) \
              $(SIM_SOCKETCAN_SRC) $(SIM_SCENARIO_SRC) $(SIM_TELEMETRY_SRC)
AGVCTL_OBJ := $(AGVCTL_SRC:sim_host/%.c=$(HOST)/hosttools/%.o)

$(HOST)/hosttools/%.o: sim_host/%.c $(SIM_TOOLS_HDR) $(CORE_HDR)
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_HOST) -Isim_host -c $< -o $@

$(HOST)/agvctl: $(AGVCTL_OBJ) $(HOST)/libagvcore.a
	$(CC) $(CFLAGS_HOST) $(AGVCTL_OBJ) $(HOST)/libagvcore.a -lm -o $@

$(HOST)/hosttools:
	@mkdir -p $@

all: $(HOST)/agvctl
