/*
 * The simulated wheel-controller board: the host implementation of
 * hal/agv_hal.h (sim_host/board/sim_board.c) plus the controls a simulator needs
 * around it. The firmware application links against the HAL functions and
 * cannot tell it is not on the board; agv_sim configures the board, then
 * calls agv_app_main().
 *
 * Time is virtual and owned by the board: every hal_wait_tick() advances the
 * plant by one control period (plant step -> sensors latched -> injected
 * faults -> hooks -> application step -> actuators latched for the next
 * period). In lock-step
 * the loop runs as fast as the host allows and is deterministic; in real
 * time each tick is additionally paced to an absolute wall-clock deadline.
 *
 * CAN: either a SocketCAN interface (sim_host/board/socketcan.c) or an in-process
 * bus where the simulator injects frames and observes what the node sends.
 *
 * The board also has what a board has around the firmware: an independent
 * watchdog that resets it when the main loop stops kicking it, a brown-out
 * detector that holds it in reset while the supply is too low for its logic,
 * and a reset after which the application boots again (sim_board_run), with
 * the cause in hal_boot_status(). Injected timing faults make ticks late,
 * jittered or missing (docs/simulation.md, "Overload, timing and resets").
 */
#ifndef SIM_BOARD_H
#define SIM_BOARD_H

#include <stdbool.h>
#include <stdint.h>

#include "agv/can_frame.h"
#include "faults/faults.h"
#include "plant/plant.h"

/* The simulated board's supervision, as on hal/stm32f405 (fault.c): */
#define SIM_BOARD_IWDG_TIMEOUT_S 0.075   /* LSI / 4, reload 599, at the LSI's nominal 32 kHz */
/* The logic supply comes from the motor supply through the board's
 * regulators: below this the MCU is held in reset (brown-out), and it
 * boots again once the supply is back above the release level. */
#define SIM_BOARD_BROWNOUT_V 7.0
#define SIM_BOARD_BROWNOUT_RELEASE_V 7.5
#define SIM_BOARD_RX_QUEUE 32u           /* received frames waiting for the application */

typedef struct {
    sim_plant_params_t plant;
    sim_support_t support;
    bool lockstep;
    double duration_s;              /* <= 0: until stopped by a signal */
    const char *can_iface;          /* NULL: in-process bus */
    const char *nv_path;            /* NULL: storage lives in memory only */
    const uint8_t *nv_initial;      /* image placed in slot 0 when storage is empty */
    uint32_t nv_initial_len;
    sim_fault_schedule_t *faults;   /* injected faults (NULL: none); the board applies
                                       the plant's each tick and asks about its own */
} sim_board_config_t;

typedef struct {
    uint64_t ticks;
    uint64_t overruns;              /* real time: ticks that started late */
    uint64_t rx_frames, tx_frames;
    uint64_t rx_dropped_fault, rx_corrupted_fault;
    uint64_t watchdog_kicks;
    uint64_t ticks_missed;          /* ticks the application was too late for */
    uint64_t resets_watchdog, resets_brownout;
    uint64_t flood_frames;          /* frames of a flooding node that reached the queue */
    uint64_t flood_blocked;         /* host frames and node frames that lost to the flood */
    uint64_t nv_writes;             /* storage writes (torn ones included) */
    double max_lateness_s;
    double wall_s;
} sim_board_stats_t;

/* Called once per tick after the plant step, before the application step,
 * with the virtual time of the tick. */
typedef void (*sim_tick_hook_t)(void *ctx, double t_s);
/* Sees every frame the node receives (to_node true) or sends. */
typedef void (*sim_frame_observer_t)(void *ctx, double t_s, const agv_can_frame_t *frame,
                                     bool to_node);

/* Returns 0 or -errno (with a message on stderr). */
int sim_board_configure(const sim_board_config_t *cfg);
void sim_board_set_tick_hook(sim_tick_hook_t hook, void *ctx);
void sim_board_set_frame_observer(sim_frame_observer_t observer, void *ctx);

/* Queues a frame as if it had arrived from the bus (in-process bus or in
 * addition to SocketCAN). Returns 0 or -EAGAIN when the queue is full. */
int sim_board_inject_rx(const agv_can_frame_t *frame);
/* Sends a frame onto the bus as another node would (in-process: straight
 * into the node's queue; SocketCAN: onto the interface). */
int sim_board_host_send(const agv_can_frame_t *frame);

/* Runs the firmware application (agv_app_main) on the board, again after
 * every reset, until the run ends. Returns agv_app_main's result. */
int sim_board_run(void);

/* Ends the run at the next tick (signal handlers may call it). */
void sim_board_request_stop(void);

sim_plant_t *sim_board_plant(void);
double sim_board_time_s(void);
void sim_board_stats(sim_board_stats_t *stats);
/* Releases the socket and flushes storage. */
void sim_board_shutdown(void);

#endif /* SIM_BOARD_H */
