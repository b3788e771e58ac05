# agv_sim: the firmware application with the simulated board as its HAL.
# Included by the top Makefile.

SIM_APP_SRC := src/app/app.c sim_host/board/sim_board.c sim_host/agv_sim/sim_log.c sim_host/agv_sim/main.c \
               sim_host/board/socketcan.c sim_host/scenario/scenario.c
SIM_APP_HDR := $(wildcard sim_host/*/*.h) include/agv/app.h

$(HOST)/agv_sim: $(SIM_APP_SRC) $(SIM_APP_HDR) $(HOST)/libagvsim.a $(HOST)/libagvcore.a $(CORE_HDR)
	$(CC) $(CFLAGS_HOST) -Isim_host $(SIM_APP_SRC) $(HOST)/libagvsim.a $(HOST)/libagvcore.a \
	  -lm -o $@
$(ASAN)/agv_sim: $(SIM_APP_SRC) $(SIM_APP_HDR) $(ASAN)/libagvsim.a $(ASAN)/libagvcore.a $(CORE_HDR)
	$(CC) $(CFLAGS_ASAN) -Isim_host $(SIM_APP_SRC) $(ASAN)/libagvsim.a $(ASAN)/libagvcore.a \
	  -lm -o $@

all: $(HOST)/agv_sim
