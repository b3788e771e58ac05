# Host tools over SocketCAN: agvctl (sim_host/agvctl/agvctl.c) with the SocketCAN
# adapter and the scenarios. Included by the top Makefile (uses HOST,
# CFLAGS_HOST, CORE_HDR).
#
# SIM_SOCKETCAN_SRC / SIM_SCENARIO_SRC: for other host programs (agv_sim)
# that link the same adapter and scenarios; compile them with -Isim_host.

SIM_SOCKETCAN_SRC := sim_host/board/socketcan.c
SIM_SCENARIO_SRC  := sim_host/scenario/scenario.c
SIM_TOOLS_HDR     := sim_host/board/socketcan.h sim_host/scenario/scenario.h

AGVCTL_SRC := sim_host/agvctl/agvctl.c $(SIM_SOCKETCAN_SRC) $(SIM_SCENARIO_SRC)
AGVCTL_OBJ := $(AGVCTL_SRC:sim_host/%.c=$(HOST)/hosttools/%.o)

$(HOST)/hosttools/%.o: sim_host/%.c $(SIM_TOOLS_HDR) $(CORE_HDR)
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_HOST) -Isim_host -c $< -o $@

$(HOST)/agvctl: $(AGVCTL_OBJ) $(HOST)/libagvcore.a
	$(CC) $(CFLAGS_HOST) $(AGVCTL_OBJ) $(HOST)/libagvcore.a -lm -o $@

$(HOST)/hosttools:
	@mkdir -p $@

all: $(HOST)/agvctl
