/*
 * Fault injection for the host simulation: one spec syntax, one schedule,
 * one place where every injected fault enters the simulated world.
 *
 * Spec: KIND[:WHEEL][:VALUE][@START[+DURATION]]   (times in s, wheel 1..4)
 *
 *   encoder-dead:W@T[+D]         wheel W's counter freezes
 *   stall:W@T[+D]                wheel W's rotor is locked
 *   encoder-glitch:W:N@T         W's counter jumps by N counts (once)
 *   encoder-jitter:W:N@T[+D]     each sample of W gets a uniform error of +-N counts
 *   current-spike:W:A@T+D        A amperes added to W's current samples
 *   load:W:NM@T[+D]              an external load torque on W's wheel
 *   supply-sag:V@T+D             the source drops to V volts
 *   payload:KG@T[+D]             KG kilograms put on the body (at its centre)
 *   can-drop:P[@T[+D]]           each received frame is lost with probability P
 *   can-corrupt:P[@T[+D]]        ... or gets one payload bit flipped
 *   bus-off@T+D                  the CAN controller is bus-off
 *   estop@T+D                    the e-stop input is asserted
 *   nv-tear:N                    the N-th storage write is torn half way (power loss)
 * Counts (N of the encoder faults) are limited to +-1e9, write numbers to INT_MAX.
 *
 * Without @START a fault is active from the start; without +DURATION it
 * stays (a glitch is an event, so it has none). The window is [START,
 * START + DURATION) in simulated time. The table in faults.c is the single
 * list of kinds: the parser, agv_sim's usage text and docs/simulation.md
 * follow it.
 *
 * Plant faults are applied by sim_faults_tick() through the plant's fault
 * API; the simulated board asks the schedule about its own (CAN, e-stop,
 * storage) when its HAL functions run.
 */
#ifndef SIM_FAULTS_H
#define SIM_FAULTS_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "agv/can_frame.h"
#include "common/rng.h"
#include "plant/plant.h"

#define SIM_FAULTS_MAX 32

typedef enum {
    SIM_FAULT_ENCODER_DEAD = 0,
    SIM_FAULT_STALL,
    SIM_FAULT_ENCODER_GLITCH,
    SIM_FAULT_ENCODER_JITTER,
    SIM_FAULT_CURRENT_SPIKE,
    SIM_FAULT_LOAD,
    SIM_FAULT_SUPPLY_SAG,
    SIM_FAULT_PAYLOAD,
    SIM_FAULT_CAN_DROP,
    SIM_FAULT_CAN_CORRUPT,
    SIM_FAULT_BUS_OFF,
    SIM_FAULT_ESTOP,
    SIM_FAULT_NV_TEAR,
    SIM_FAULT_KIND_COUNT
} sim_fault_kind_t;

typedef struct {
    sim_fault_kind_t kind;
    int wheel;        /* 0..3, or -1 */
    double value;     /* amperes, volts, N m, kg, counts, probability, write number */
    double start_s;
    double duration_s; /* INFINITY: until the end */
} sim_fault_t;

typedef struct {
    sim_fault_t fault[SIM_FAULTS_MAX];
    uint8_t state[SIM_FAULTS_MAX]; /* plant faults: 0 pending, 1 applied, 2 ended */
    int count;
    sim_rng_t rng;                 /* CAN drop and corruption draws */
    uint64_t rx_dropped;
    uint64_t rx_corrupted;
} sim_fault_schedule_t;

/* An empty schedule; `seed` drives the CAN fault draws (independent of the
 * plant's noise). */
void sim_faults_init(sim_fault_schedule_t *s, uint64_t seed);

/* Parses one spec into *f. Returns 0, or -EINVAL with a one-line reason in
 * err (if err != NULL and n > 0). */
int sim_fault_parse(const char *spec, sim_fault_t *f, char *err, size_t n);

/* Parses and appends. Returns 0, -EINVAL (bad spec, reason in err) or
 * -ENOSPC (more than SIM_FAULTS_MAX faults). */
int sim_faults_add(sim_fault_schedule_t *s, const char *spec, char *err, size_t n);

/* Writes the list of kinds, one line each with its syntax and meaning. */
void sim_faults_usage(char *buf, size_t n);

/* Once per tick, after the plant step, at simulated time t_s: starts and
 * ends the plant faults whose windows begin or end. */
void sim_faults_tick(sim_fault_schedule_t *s, sim_plant_t *plant, double t_s);

/* The board's faults. */
bool sim_faults_estop(const sim_fault_schedule_t *s, double t_s);
bool sim_faults_bus_off(const sim_fault_schedule_t *s, double t_s);
/* For a frame arriving at t_s: false when it is lost; may flip one bit of
 * *frame (corruption). */
bool sim_faults_can_rx(sim_fault_schedule_t *s, double t_s, agv_can_frame_t *frame);
/* True when storage write number `write_number` (1-based) is torn. */
bool sim_faults_nv_tear(const sim_fault_schedule_t *s, int write_number);

#endif /* SIM_FAULTS_H */
