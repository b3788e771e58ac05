/*
 * The application layer: identical on the board and in the host simulation.
 * It owns the tick loop (drain CAN, read sensors, supervise, control, write
 * outputs, telemetry) and is the only code that calls the HAL.
 */
#ifndef AGV_APP_H
#define AGV_APP_H

/* Initialises the HAL and the application, then runs the tick loop. On the
 * board it never returns. In the host simulation it returns 0 when the HAL
 * reports the end of the run (hal_wait_tick() == -ECANCELED). */
int agv_app_main(void);

#endif /* AGV_APP_H */
