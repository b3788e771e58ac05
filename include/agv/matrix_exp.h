/*
 * The matrix exponential of a small augmented system, for exact
 * zero-order-hold discretisation at configuration time (motor_model.c,
 * speed_ff.c). Pure, single precision, bounded work.
 */
#ifndef AGV_MATRIX_EXP_H
#define AGV_MATRIX_EXP_H

#define AGV_MAT4_N 4

typedef struct {
    float m[AGV_MAT4_N][AGV_MAT4_N];
} agv_mat4_t;

/*
 * out = exp(M h) by scaling and squaring of a truncated Taylor series. It
 * works with F = exp(X) - I rather than exp(X): the entries of a ZOH that
 * matter are small corrections to I, and keeping I out of the sums avoids
 * rounding them against 1 at every stage. Returns 0, or -EINVAL when M h is
 * not finite, needs more than 40 halvings, or the result is not finite (out
 * is then unspecified).
 */
int agv_mat4_exp(const agv_mat4_t *m, float h_s, agv_mat4_t *out);

#endif /* AGV_MATRIX_EXP_H */
