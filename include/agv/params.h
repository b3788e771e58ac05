/*
 * The parameter table: every tunable value of the controller, in one place.
 *
 * AGV_PARAM_TABLE(X) is the single list. It generates the agv_params_t
 * struct, the descriptor table the CAN parameter service walks (id, name,
 * unit, type, range, both presets, flags), and the storage image. The
 * `default` preset is the datasheet-consistent motor on the assumed vehicle
 * (docs/model.md, "Parameters"); `paper` is the paper's Table 1 motor with
 * the textbook PID and the paper's estimator, for reproducing its analysis.
 *
 * X(id, field, type, unit, min, max, default, paper, flags, description)
 *   type:  F32 (float), U32 (unsigned integer), BOOL (0/1), ENUM (integer
 *          code within [min, max]); all travel over CAN as float32.
 *   flags: AGV_PF_LIVE: may change while the motors are enabled.
 *          AGV_PF_UNSET0: 0 is accepted besides [min, max] and means "not set"
 *          (the per-wheel rows: the common row applies).
 */
#ifndef AGV_PARAMS_H
#define AGV_PARAMS_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "agv/wheels.h"

#define AGV_PF_NONE 0u
#define AGV_PF_LIVE 1u /* writable while the motors are enabled */
#define AGV_PF_UNSET0 2u /* 0 is valid too: "not set" (a per-wheel row: the common row applies) */

/* The datasheet rows of the paper's Table 1 (24 V, 3000 rpm, 24:1 gearbox),
 * referred to the wheel shaft, and the motor constants they imply for the
 * `default` preset (docs/model.md, Table 1): at stall (W = 0) all of Vs
 * drops across R and Kt converts the current; at no load the back-EMF takes
 * what R leaves and the no-load current covers only the viscous loss
 * (Kt / Ke = 0.70 is the gear efficiency). Float constant expressions: the
 * table holds exactly what the same float arithmetic gives at run time. */
#define AGV_DS_SUPPLY_V            24.0f
#define AGV_DS_STALL_CURRENT_A     136.6f
#define AGV_DS_STALL_TORQUE_NM     174.3f
#define AGV_DS_NO_LOAD_CURRENT_A   1.68f
#define AGV_DS_NO_LOAD_SPEED_RAD_S 13.09f
#define AGV_DS_R_OHM      (AGV_DS_SUPPLY_V / AGV_DS_STALL_CURRENT_A)
#define AGV_DS_KT_NM_A    (AGV_DS_STALL_TORQUE_NM / AGV_DS_STALL_CURRENT_A)
#define AGV_DS_KE_V_S_RAD \
    ((AGV_DS_SUPPLY_V - AGV_DS_R_OHM * AGV_DS_NO_LOAD_CURRENT_A) / AGV_DS_NO_LOAD_SPEED_RAD_S)
#define AGV_DS_B_NM_S_RAD (AGV_DS_KT_NM_A * AGV_DS_NO_LOAD_CURRENT_A / AGV_DS_NO_LOAD_SPEED_RAD_S)

/* Where each value comes from, and how the derived motor constants are
 * computed: docs/model.md, "Parameters". */
#define AGV_PARAM_TABLE(X)                                                                   \
    /* vehicle geometry and mass (paper layout; assumed values, docs/model.md) */            \
    X(0x0101, wheel_radius_m,      F32, "m",       0.01f, 1.0f,    0.0762f, 0.0762f, AGV_PF_NONE, "wheel radius r") \
    X(0x0102, half_wheelbase_m,    F32, "m",       0.01f, 5.0f,    0.30f,   0.30f,   AGV_PF_NONE, "half wheelbase a (centre to axle)") \
    X(0x0103, half_track_m,        F32, "m",       0.01f, 5.0f,    0.25f,   0.25f,   AGV_PF_NONE, "half track b (centre to wheel)") \
    X(0x0104, body_mass_kg,        F32, "kg",      1.0f,  5000.0f, 100.0f,  100.0f,  AGV_PF_LIVE, "platform mass incl. payload m_b") \
    X(0x0105, wheel_mass_kg,       F32, "kg",      0.01f, 100.0f,  2.0f,    2.0f,    AGV_PF_NONE, "mass of one wheel m_w") \
    X(0x0106, rolling_mu,          F32, "1",       0.0f,  1.0f,    0.05f,   0.05f,   AGV_PF_LIVE, "rolling-resistance coefficient mu (Eq 7)") \
    X(0x0107, traction_mu,         F32, "1",       0.01f, 2.0f,    0.5f,    0.5f,    AGV_PF_LIVE, "grip coefficient for the traction margin") \
    X(0x0108, wheel_polarity_mask, U32, "bits",    0.0f,  15.0f,   0.0f,    0.0f,    AGV_PF_NONE, "bit i: wheel i+1 motor and encoder wired reversed") \
    X(0x0109, motor_polarity_mask, U32, "bits",    0.0f,  15.0f,   0.0f,    0.0f,    AGV_PF_NONE, "bit i: wheel i+1 motor leads reversed against its encoder (duty and current only; set by identification)") \
    X(0x010A, body_yaw_inertia_kg_m2, F32, "kg m^2", 0.0f, 10000.0f, 9.417f, 9.417f, AGV_PF_LIVE, "yaw inertia of the body about its centre I_b (the payload estimate's prior; 0 = from mass and lever)") \
    /* controller's motor model, at the wheel shaft (gearbox included) */                    \
    X(0x0201, motor_r_ohm,         F32, "ohm",     1e-3f, 100.0f,  AGV_DS_R_OHM, 1.0f, AGV_PF_NONE, "armature resistance R") \
    X(0x0202, motor_l_h,           F32, "H",       1e-6f, 10.0f,   0.5e-3f, 0.5f,    AGV_PF_NONE, "armature inductance L") \
    X(0x0203, motor_kt_nm_a,       F32, "N m/A",   1e-4f, 100.0f,  AGV_DS_KT_NM_A, 0.01f, AGV_PF_NONE, "torque constant Kt") \
    X(0x0204, motor_ke_v_s_rad,    F32, "V s/rad", 1e-4f, 100.0f,  AGV_DS_KE_V_S_RAD, 0.01f, AGV_PF_NONE, "back-emf constant Ke") \
    X(0x0205, motor_j_kg_m2,       F32, "kg m^2",  1e-6f, 100.0f,  0.0576f, 0.01f,   AGV_PF_NONE, "inertia J") \
    X(0x0206, motor_b_nm_s_rad,    F32, "N m s/rad", 0.0f, 100.0f, AGV_DS_B_NM_S_RAD, 0.1f, AGV_PF_NONE, "viscous friction b") \
    X(0x0207, supply_nominal_v,    F32, "V",       1.0f,  100.0f,  AGV_DS_SUPPLY_V, 24.0f, AGV_PF_NONE, "nominal supply Vs") \
    X(0x0208, wheel_no_load_rad_s, F32, "rad/s",   0.1f,  1000.0f, AGV_DS_NO_LOAD_SPEED_RAD_S, 13.09f, AGV_PF_NONE, "datasheet no-load speed Wmax (Eq 22)") \
    /* per-wheel motor model (0 = the common row 0x0201..0x0206 applies; set by identification) */ \
    X(0x0211, w1_motor_r_ohm, F32, "ohm", 1e-3f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 1: armature resistance R (0 = motor_r_ohm)") \
    X(0x0212, w1_motor_l_h, F32, "H", 1e-6f, 10.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 1: armature inductance L (0 = motor_l_h)") \
    X(0x0213, w1_motor_kt_nm_a, F32, "N m/A", 1e-4f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 1: torque constant Kt (0 = motor_kt_nm_a)") \
    X(0x0214, w1_motor_ke_v_s_rad, F32, "V s/rad", 1e-4f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 1: back-emf constant Ke (0 = motor_ke_v_s_rad)") \
    X(0x0215, w1_motor_j_kg_m2, F32, "kg m^2", 1e-6f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 1: inertia J (0 = motor_j_kg_m2)") \
    X(0x0216, w1_motor_b_nm_s_rad, F32, "N m s/rad", 0.0f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 1: viscous friction b (0 = motor_b_nm_s_rad)") \
    X(0x0221, w2_motor_r_ohm, F32, "ohm", 1e-3f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 2: armature resistance R (0 = motor_r_ohm)") \
    X(0x0222, w2_motor_l_h, F32, "H", 1e-6f, 10.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 2: armature inductance L (0 = motor_l_h)") \
    X(0x0223, w2_motor_kt_nm_a, F32, "N m/A", 1e-4f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 2: torque constant Kt (0 = motor_kt_nm_a)") \
    X(0x0224, w2_motor_ke_v_s_rad, F32, "V s/rad", 1e-4f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 2: back-emf constant Ke (0 = motor_ke_v_s_rad)") \
    X(0x0225, w2_motor_j_kg_m2, F32, "kg m^2", 1e-6f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 2: inertia J (0 = motor_j_kg_m2)") \
    X(0x0226, w2_motor_b_nm_s_rad, F32, "N m s/rad", 0.0f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 2: viscous friction b (0 = motor_b_nm_s_rad)") \
    X(0x0231, w3_motor_r_ohm, F32, "ohm", 1e-3f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 3: armature resistance R (0 = motor_r_ohm)") \
    X(0x0232, w3_motor_l_h, F32, "H", 1e-6f, 10.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 3: armature inductance L (0 = motor_l_h)") \
    X(0x0233, w3_motor_kt_nm_a, F32, "N m/A", 1e-4f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 3: torque constant Kt (0 = motor_kt_nm_a)") \
    X(0x0234, w3_motor_ke_v_s_rad, F32, "V s/rad", 1e-4f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 3: back-emf constant Ke (0 = motor_ke_v_s_rad)") \
    X(0x0235, w3_motor_j_kg_m2, F32, "kg m^2", 1e-6f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 3: inertia J (0 = motor_j_kg_m2)") \
    X(0x0236, w3_motor_b_nm_s_rad, F32, "N m s/rad", 0.0f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 3: viscous friction b (0 = motor_b_nm_s_rad)") \
    X(0x0241, w4_motor_r_ohm, F32, "ohm", 1e-3f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 4: armature resistance R (0 = motor_r_ohm)") \
    X(0x0242, w4_motor_l_h, F32, "H", 1e-6f, 10.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 4: armature inductance L (0 = motor_l_h)") \
    X(0x0243, w4_motor_kt_nm_a, F32, "N m/A", 1e-4f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 4: torque constant Kt (0 = motor_kt_nm_a)") \
    X(0x0244, w4_motor_ke_v_s_rad, F32, "V s/rad", 1e-4f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 4: back-emf constant Ke (0 = motor_ke_v_s_rad)") \
    X(0x0245, w4_motor_j_kg_m2, F32, "kg m^2", 1e-6f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 4: inertia J (0 = motor_j_kg_m2)") \
    X(0x0246, w4_motor_b_nm_s_rad, F32, "N m s/rad", 0.0f, 100.0f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 4: viscous friction b (0 = motor_b_nm_s_rad)") \
    /* encoders */                                                                           \
    X(0x0301, enc_counts_per_rev,  U32, "counts",  4.0f,  1048576.0f, 4096.0f, 4096.0f, AGV_PF_NONE, "counts per motor revolution after x4 decoding") \
    X(0x0302, gear_ratio,          F32, "1",       1.0f,  1000.0f, 24.0f,   24.0f,   AGV_PF_NONE, "motor revolutions per wheel revolution") \
    X(0x0303, enc_counter_bits,    ENUM, "bits",   16.0f, 32.0f,   16.0f,   16.0f,   AGV_PF_NONE, "hardware counter width (16 or 32; 16 on the wheel-controller board: TIM3/TIM4 are 16-bit)") \
    X(0x0304, enc_observer_bw_rad_s, F32, "rad/s", 0.0f,  5000.0f, 1000.0f, 150.0f,  AGV_PF_NONE, "speed observer bandwidth; 0 = count difference") \
    /* speed controller */                                                                   \
    X(0x0401, pid_kp,              F32, "V s/rad", 0.0f,  1000.0f, 1.0f,    100.0f,  AGV_PF_LIVE, "proportional gain Kp") \
    X(0x0402, pid_ki,              F32, "V/rad",   0.0f,  10000.0f, 200.0f, 200.0f,  AGV_PF_LIVE, "integral gain Ki") \
    X(0x0403, pid_kd,              F32, "V s^2/rad", 0.0f, 100.0f, 0.0f,    10.0f,   AGV_PF_LIVE, "derivative gain Kd") \
    X(0x0404, pid_d_tau_s,         F32, "s",       0.0f,  1.0f,    0.002f,  0.0f,    AGV_PF_LIVE, "derivative filter time constant") \
    X(0x0405, pid_d_on_error,      BOOL, "bool",   0.0f,  1.0f,    0.0f,    1.0f,    AGV_PF_NONE, "derivative on error (1) or on measurement (0)") \
    X(0x0406, pid_antiwindup,      ENUM, "enum",   0.0f,  2.0f,    1.0f,    1.0f,    AGV_PF_NONE, "0 none, 1 clamp, 2 back-calculation") \
    X(0x0407, pid_backcalc_tt_s,   F32, "s",       1e-4f, 10.0f,   0.05f,   0.05f,   AGV_PF_LIVE, "back-calculation tracking time") \
    X(0x0408, pid_feedforward,     ENUM, "enum",   0.0f,  3.0f,    3.0f,    0.0f,    AGV_PF_NONE, "0 none, 1 Eq 22, 2 motor-model static inverse, 3 dynamic (reference model)") \
    X(0x0409, control_period_us,   U32, "us",      250.0f, 10000.0f, 1000.0f, 1000.0f, AGV_PF_NONE, "control tick period") \
    X(0x040A, ff_v_margin,         F32, "1",       0.5f,  1.0f,    0.9f,    0.9f,    AGV_PF_NONE, "dynamic feed-forward: share of the voltage clamp its reference model uses") \
    X(0x040B, ff_horizon_s,        F32, "s",       1e-4f, 0.1f,    0.002f,  0.002f,  AGV_PF_NONE, "dynamic feed-forward: deadbeat horizon (two model steps)") \
    X(0x040C, ff_follow_w,         F32, "1",       0.0f,  1.0f,    0.5f,    0.0f,    AGV_PF_NONE, "dynamic feed-forward: share of the wheel-speed difference the model takes per tick in a large transient (0 = off)") \
    X(0x040D, ff_follow_i,         F32, "1",       0.0f,  1.0f,    0.3f,    0.0f,    AGV_PF_NONE, "dynamic feed-forward: share of the current difference the model takes per tick in a large transient (0 = off)") \
    X(0x040E, tune_bw_rad_s,       F32, "rad/s",   0.0f,  2000.0f, 100.0f,  100.0f,  AGV_PF_LIVE, "self-tuning: speed-loop bandwidth the identified model's gains are designed for (0: identification writes the model only)") \
    /* per-wheel speed-loop tuning (0 = the common row applies; set by self-tuning) */ \
    X(0x0411, w1_pid_kp, F32, "V s/rad", 0.0f, 1000.0f, 0.0f, 0.0f, AGV_PF_LIVE | AGV_PF_UNSET0, "wheel 1: proportional gain Kp (0 = pid_kp)") \
    X(0x0412, w1_pid_ki, F32, "V/rad", 0.0f, 10000.0f, 0.0f, 0.0f, AGV_PF_LIVE | AGV_PF_UNSET0, "wheel 1: integral gain Ki (0 = pid_ki)") \
    X(0x0413, w1_ff_horizon_s, F32, "s", 1e-4f, 0.1f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 1: dynamic feed-forward deadbeat horizon (0 = ff_horizon_s)") \
    X(0x0421, w2_pid_kp, F32, "V s/rad", 0.0f, 1000.0f, 0.0f, 0.0f, AGV_PF_LIVE | AGV_PF_UNSET0, "wheel 2: proportional gain Kp (0 = pid_kp)") \
    X(0x0422, w2_pid_ki, F32, "V/rad", 0.0f, 10000.0f, 0.0f, 0.0f, AGV_PF_LIVE | AGV_PF_UNSET0, "wheel 2: integral gain Ki (0 = pid_ki)") \
    X(0x0423, w2_ff_horizon_s, F32, "s", 1e-4f, 0.1f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 2: dynamic feed-forward deadbeat horizon (0 = ff_horizon_s)") \
    X(0x0431, w3_pid_kp, F32, "V s/rad", 0.0f, 1000.0f, 0.0f, 0.0f, AGV_PF_LIVE | AGV_PF_UNSET0, "wheel 3: proportional gain Kp (0 = pid_kp)") \
    X(0x0432, w3_pid_ki, F32, "V/rad", 0.0f, 10000.0f, 0.0f, 0.0f, AGV_PF_LIVE | AGV_PF_UNSET0, "wheel 3: integral gain Ki (0 = pid_ki)") \
    X(0x0433, w3_ff_horizon_s, F32, "s", 1e-4f, 0.1f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 3: dynamic feed-forward deadbeat horizon (0 = ff_horizon_s)") \
    X(0x0441, w4_pid_kp, F32, "V s/rad", 0.0f, 1000.0f, 0.0f, 0.0f, AGV_PF_LIVE | AGV_PF_UNSET0, "wheel 4: proportional gain Kp (0 = pid_kp)") \
    X(0x0442, w4_pid_ki, F32, "V/rad", 0.0f, 10000.0f, 0.0f, 0.0f, AGV_PF_LIVE | AGV_PF_UNSET0, "wheel 4: integral gain Ki (0 = pid_ki)") \
    X(0x0443, w4_ff_horizon_s, F32, "s", 1e-4f, 0.1f, 0.0f, 0.0f, AGV_PF_UNSET0, "wheel 4: dynamic feed-forward deadbeat horizon (0 = ff_horizon_s)") \
    /* limits */                                                                             \
    X(0x0501, wheel_limit_rad_s,   F32, "rad/s",   0.1f,  1000.0f, 12.5f,   2.3f,    AGV_PF_LIVE, "wheel speed limit for kinematic saturation") \
    X(0x0502, accel_x_m_s2,        F32, "m/s^2",   0.0f,  50.0f,   1.0f,    0.0f,    AGV_PF_LIVE, "acceleration limit on vx while |vx| grows (0 = none)") \
    X(0x0503, accel_y_m_s2,        F32, "m/s^2",   0.0f,  50.0f,   1.0f,    0.0f,    AGV_PF_LIVE, "acceleration limit on vy while |vy| grows (0 = none)") \
    X(0x0504, accel_wz_rad_s2,     F32, "rad/s^2", 0.0f,  100.0f,  2.0f,    0.0f,    AGV_PF_LIVE, "acceleration limit on wz while |wz| grows (0 = none)") \
    X(0x0505, stop_decel_m_s2,     F32, "m/s^2",   0.01f, 50.0f,   1.5f,    1.5f,    AGV_PF_LIVE, "deceleration to standstill on command timeout (vx, vy; per wheel / r)") \
    X(0x0506, stop_decel_rad_s2,   F32, "rad/s^2", 0.01f, 100.0f,  3.0f,    3.0f,    AGV_PF_LIVE, "yaw deceleration on command timeout") \
    X(0x0507, current_limit_a,     F32, "A",       0.0f,  500.0f,  60.0f,   0.0f,    AGV_PF_LIVE, "model-based current limit per motor (0 = off)") \
    X(0x0508, max_duty,            F32, "1",       0.1f,  1.0f,    1.0f,    1.0f,    AGV_PF_LIVE, "largest PWM duty magnitude") \
    X(0x0509, decel_x_m_s2,        F32, "m/s^2",   0.0f,  50.0f,   1.5f,    0.0f,    AGV_PF_LIVE, "deceleration limit on vx while |vx| falls (0 = none)") \
    X(0x050A, decel_y_m_s2,        F32, "m/s^2",   0.0f,  50.0f,   1.5f,    0.0f,    AGV_PF_LIVE, "deceleration limit on vy while |vy| falls (0 = none)") \
    X(0x050B, decel_wz_rad_s2,     F32, "rad/s^2", 0.0f,  100.0f,  3.0f,    0.0f,    AGV_PF_LIVE, "deceleration limit on wz while |wz| falls (0 = none)") \
    X(0x050C, jerk_x_m_s3,         F32, "m/s^3",   0.0f,  1000.0f, 5.0f,    0.0f,    AGV_PF_LIVE, "jerk limit on vx (0 = none)") \
    X(0x050D, jerk_y_m_s3,         F32, "m/s^3",   0.0f,  1000.0f, 5.0f,    0.0f,    AGV_PF_LIVE, "jerk limit on vy (0 = none)") \
    X(0x050E, jerk_wz_rad_s3,      F32, "rad/s^3", 0.0f,  2000.0f, 10.0f,   0.0f,    AGV_PF_LIVE, "jerk limit on wz (0 = none)") \
    X(0x050F, wheel_accel_rad_s2,  F32, "rad/s^2", 0.0f,  1000.0f, 13.0f,   0.0f,    AGV_PF_LIVE, "WHEEL_CMD: acceleration limit per wheel while |W| grows (0 = none)") \
    X(0x0510, wheel_decel_rad_s2,  F32, "rad/s^2", 0.0f,  1000.0f, 20.0f,   0.0f,    AGV_PF_LIVE, "WHEEL_CMD: deceleration limit per wheel while |W| falls (0 = none)") \
    X(0x0511, wheel_jerk_rad_s3,   F32, "rad/s^3", 0.0f,  20000.0f, 65.0f,  0.0f,    AGV_PF_LIVE, "WHEEL_CMD: jerk limit per wheel (0 = none)") \
    X(0x0512, cmd_smoothing,       BOOL, "bool",   0.0f,  1.0f,    1.0f,    0.0f,    AGV_PF_LIVE, "interpolate command samples over the measured command period") \
    /* estimator */                                                                          \
    X(0x0601, est_variant,         ENUM, "enum",   0.0f,  1.0f,    1.0f,    0.0f,    AGV_PF_LIVE, "0 paper Eq 4-8 as printed, 1 physical") \
    X(0x0602, est_sign_speed_rad_s, F32, "rad/s",  1e-4f, 10.0f,   0.01f,   0.05f,   AGV_PF_LIVE, "physical: a wheel slower than this is at rest (held by static friction)") \
    X(0x0603, slip_warn_rad_s,     F32, "rad/s",   0.0f,  100.0f,  0.5f,    0.5f,    AGV_PF_LIVE, "FK residual above which SLIP is warned") \
    X(0x0604, tracking_fault_rad_s, F32, "rad/s",  0.0f,  100.0f,  2.0f,    0.0f,    AGV_PF_LIVE, "wheel off its reference by more than this for 0.5 s: FAULT (0 = off)") \
    X(0x0605, est_observer_bw_rad_s, F32, "rad/s", 0.1f, 500.0f,  16.0f,   16.0f,   AGV_PF_LIVE, "physical: traction observer bandwidth of the x, y and internal modes") \
    X(0x0606, est_observer_bw_yaw_rad_s, F32, "rad/s", 0.1f, 500.0f, 3.0f,  3.0f,    AGV_PF_LIVE, "physical: traction observer bandwidth of the yaw mode") \
    X(0x0607, est_static_ratio,    F32, "1",       1.0f,  10.0f,   1.5f,    1.5f,    AGV_PF_LIVE, "physical: break-away / Coulomb level of the rolling friction (stiction)") \
    X(0x0608, est_stribeck_speed_rad_s, F32, "rad/s", 1e-3f, 100.0f, 0.5f,  0.5f,    AGV_PF_LIVE, "physical: Stribeck speed of the friction's drop from break-away to Coulomb") \
    X(0x0609, est_adapt,           BOOL, "bool",   0.0f,  1.0f,    1.0f,    0.0f,    AGV_PF_LIVE, "physical: estimate the payload (mass, yaw inertia) and the friction levels online") \
    X(0x060A, est_accel_min_m_s2,  F32, "m/s^2",   1e-3f, 10.0f,   0.05f,   0.05f,   AGV_PF_LIVE, "payload: body acceleration below which the mass is not updated") \
    X(0x060B, est_current_sigma_a, F32, "A",       0.0f,  100.0f,  0.05f,   0.05f,   AGV_PF_LIVE, "payload: current-measurement noise (1-sigma) the estimate assumes") \
    X(0x060C, est_load_rate_kg,    F32, "kg",      0.0f,  10000.0f, 500.0f, 500.0f,  AGV_PF_LIVE, "payload: load change (1-sigma) the estimate allows per second of standstill") \
    X(0x060D, est_current_bw_rad_s, F32, "rad/s",  0.0f,  300.0f,  0.0f,    0.0f,    AGV_PF_LIVE, "physical: bandwidth of the current filter (voltage model corrected by the measurement); 0 = the measured current") \
    X(0x060E, est_rigid_base,      BOOL, "bool",   0.0f,  1.0f,    0.0f,    0.0f,    AGV_PF_LIVE, "physical: the body modes' observers model the base's inertia (from the payload estimate)") \
    /* command interface and watchdog */                                                     \
    X(0x0701, node_id,             U32, "1",       0.0f,  7.0f,    1.0f,    1.0f,    AGV_PF_NONE, "CAN node id") \
    X(0x0702, can_bitrate_kbps,    ENUM, "kbit/s", 125.0f, 1000.0f, 500.0f, 500.0f,  AGV_PF_NONE, "125, 250, 500 or 1000 (applies after save and reboot)") \
    X(0x0703, e2e_enable,          BOOL, "bool",   0.0f,  1.0f,    1.0f,    1.0f,    AGV_PF_NONE, "check alive counter and CRC on commands") \
    X(0x0704, e2e_counter_window,  U32, "1",       1.0f,  14.0f,   3.0f,    3.0f,    AGV_PF_LIVE, "largest accepted alive-counter step") \
    X(0x0705, cmd_timeout_ms,      U32, "ms",      5.0f,  10000.0f, 100.0f, 100.0f,  AGV_PF_LIVE, "command watchdog timeout") \
    X(0x0706, timeout_latches,     BOOL, "bool",   0.0f,  1.0f,    0.0f,    0.0f,    AGV_PF_LIVE, "1: timeout latches FAULT; 0: ramp to stop, resume on fresh command") \
    /* supply and current protection */                                                      \
    X(0x0801, undervoltage_v,      F32, "V",       0.0f,  100.0f,  18.0f,   18.0f,   AGV_PF_LIVE, "supply below this: FAULT") \
    X(0x0802, overvoltage_v,       F32, "V",       1.0f,  120.0f,  30.0f,   30.0f,   AGV_PF_LIVE, "supply above this: FAULT") \
    X(0x0803, overcurrent_a,       F32, "A",       1.0f,  1000.0f, 120.0f,  60.0f,   AGV_PF_LIVE, "measured current above this: FAULT") \
    /* telemetry periods (0 = off) */                                                        \
    X(0x0901, period_heartbeat_ms, U32, "ms",      10.0f, 1000.0f, 100.0f,  100.0f,  AGV_PF_LIVE, "HEARTBEAT period") \
    X(0x0902, period_wheel_ref_ms, U32, "ms",      0.0f,  1000.0f, 10.0f,   10.0f,   AGV_PF_LIVE, "WHEEL_REF period") \
    X(0x0903, period_wheel_speed_ms, U32, "ms",    0.0f,  1000.0f, 10.0f,   10.0f,   AGV_PF_LIVE, "WHEEL_SPEED period") \
    X(0x0904, period_wheel_torque_ms, U32, "ms",   0.0f,  1000.0f, 10.0f,   10.0f,   AGV_PF_LIVE, "WHEEL_TORQUE period") \
    X(0x0905, period_motor_voltage_ms, U32, "ms",  0.0f,  1000.0f, 10.0f,   10.0f,   AGV_PF_LIVE, "MOTOR_VOLTAGE period") \
    X(0x0906, period_motor_current_ms, U32, "ms",  0.0f,  1000.0f, 10.0f,   10.0f,   AGV_PF_LIVE, "MOTOR_CURRENT period") \
    X(0x0907, period_body_twist_ms, U32, "ms",     0.0f,  1000.0f, 10.0f,   10.0f,   AGV_PF_LIVE, "BODY_TWIST period") \
    X(0x0908, period_body_force_ms, U32, "ms",     0.0f,  1000.0f, 10.0f,   10.0f,   AGV_PF_LIVE, "BODY_FORCE period") \
    X(0x0909, period_odom_ms,      U32, "ms",      0.0f,  1000.0f, 10.0f,   10.0f,   AGV_PF_LIVE, "ODOM_POSE period") \
    X(0x090A, period_bus_status_ms, U32, "ms",     0.0f,  1000.0f, 100.0f,  100.0f,  AGV_PF_LIVE, "BUS_STATUS period") \
    X(0x090B, period_diag_ms,      U32, "ms",      0.0f,  1000.0f, 100.0f,  100.0f,  AGV_PF_LIVE, "DIAG period") \
    X(0x090C, period_traction_ms,  U32, "ms",      0.0f,  1000.0f, 100.0f,  100.0f,  AGV_PF_LIVE, "TRACTION period") \
    X(0x090D, period_traction_margin_ms, U32, "ms", 0.0f, 1000.0f, 100.0f,  100.0f,  AGV_PF_LIVE, "TRACTION_MARGIN period") \
    X(0x090E, period_payload_ms,   U32, "ms",      0.0f,  1000.0f, 100.0f,  100.0f,  AGV_PF_LIVE, "PAYLOAD period") \
    /* CANopen next to protocol v1 (docs/canopen.md) */                                      \
    X(0x0A01, canopen_enable,      BOOL, "bool",   0.0f,  1.0f,    1.0f,    1.0f,    AGV_PF_NONE, "CANopen interface on (applies after save and reboot)") \
    X(0x0A02, canopen_node_id,     U32, "1",       1.0f,  107.0f,  32.0f,   32.0f,   AGV_PF_NONE, "CANopen node-id of the vehicle node; the drives of W1..W4 are +1..+4 (applies after save and reboot)") \
    /* motor identification (jack stand; docs/identification.md) */                         \
    X(0x0B01, ident_current_a,     F32, "A",       0.5f,  500.0f,  30.0f,   10.0f,   AGV_PF_NONE, "identification: bound on each motor current") \
    X(0x0B02, ident_speed_rad_s,   F32, "rad/s",   0.1f,  1000.0f, 10.0f,   2.0f,    AGV_PF_NONE, "identification: bound on each wheel speed") \
    X(0x0B03, ident_lock_angle_rad, F32, "rad",    1e-3f, 1.0f,    0.02f,   0.02f,   AGV_PF_NONE, "identification: wheel turn that aborts the locked-rotor step")

typedef enum {
    AGV_PT_F32 = 0,
    AGV_PT_U32 = 1,
    AGV_PT_BOOL = 2,
    AGV_PT_ENUM = 3
} agv_param_type_t;

/* All values are held as float: integers up to 2^24 are exact, which covers
 * every integer parameter's range. */
typedef struct {
#define AGV_PARAM_FIELD(id, field, type, unit, min, max, def, paper, flags, desc) float field;
    AGV_PARAM_TABLE(AGV_PARAM_FIELD)
#undef AGV_PARAM_FIELD
} agv_params_t;

typedef struct {
    uint16_t id;
    agv_param_type_t type;
    uint8_t flags;
    float min;
    float max;
    float default_value;
    float paper_value;
    uint16_t offset; /* byte offset of the field in agv_params_t */
    const char *name;
    const char *unit;
    const char *description;
} agv_param_desc_t;

typedef enum {
    AGV_PRESET_DEFAULT = 0,
    AGV_PRESET_PAPER = 1
} agv_preset_t;

/* Result of a checked write. */
typedef enum {
    AGV_PARAM_OK = 0,
    AGV_PARAM_UNKNOWN = 1,
    AGV_PARAM_OUT_OF_RANGE = 2,
    AGV_PARAM_NOT_LIVE = 3,   /* not writable while enabled */
    AGV_PARAM_NOT_A_NUMBER = 6
} agv_param_status_t;

size_t agv_param_count(void);
const agv_param_desc_t *agv_param_desc_at(size_t index);
const agv_param_desc_t *agv_param_find(uint16_t id);
const agv_param_desc_t *agv_param_find_name(const char *name);

void agv_params_load_preset(agv_params_t *p, agv_preset_t preset);
float agv_param_get(const agv_params_t *p, const agv_param_desc_t *d);

/* Validates (finite, in range, integral for non-F32, 16/32 for counter
 * bits, one of 125/250/500/1000 for the bit rate, live flag when enabled)
 * and writes only if valid. */
agv_param_status_t agv_param_set(agv_params_t *p, uint16_t id, float value,
                                 bool motors_enabled);

/* Checks every entry: returns 0 when the whole set is valid, else -EINVAL
 * and *bad_id (if non-NULL) names the first offender. Used on load from
 * storage so a corrupt image never becomes the running configuration. */
int agv_params_validate(const agv_params_t *p, uint16_t *bad_id);

/* The per-wheel rows (AGV_PF_UNSET0): wheel k's value of a quantity that has
 * a common row and a row per wheel; 0 in the wheel's row = the common row. */
typedef enum {
    AGV_WP_MOTOR_R = 0,   /* motor_r_ohm,       wK_motor_r_ohm */
    AGV_WP_MOTOR_L,       /* motor_l_h,         wK_motor_l_h */
    AGV_WP_MOTOR_KT,      /* motor_kt_nm_a,     wK_motor_kt_nm_a */
    AGV_WP_MOTOR_KE,      /* motor_ke_v_s_rad,  wK_motor_ke_v_s_rad */
    AGV_WP_MOTOR_J,       /* motor_j_kg_m2,     wK_motor_j_kg_m2 */
    AGV_WP_MOTOR_B,       /* motor_b_nm_s_rad,  wK_motor_b_nm_s_rad */
    AGV_WP_PID_KP,        /* pid_kp,            wK_pid_kp */
    AGV_WP_PID_KI,        /* pid_ki,            wK_pid_ki */
    AGV_WP_FF_HORIZON,    /* ff_horizon_s,      wK_ff_horizon_s */
    AGV_WP_COUNT
} agv_wheel_param_t;

/* Wheel `wheel` (0..3)'s value: its own row if set (non-zero), else the
 * common row. */
float agv_param_wheel(const agv_params_t *p, agv_wheel_param_t q, int wheel);
/* The row itself: wheel 0..3's own, or the common row for wheel -1 (NULL
 * for an index out of range). */
float *agv_param_wheel_row(agv_params_t *p, agv_wheel_param_t q, int wheel);

#endif /* AGV_PARAMS_H */
