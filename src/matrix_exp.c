/* Matrix exponential for ZOH discretisation (see agv/matrix_exp.h). */
#include "agv/matrix_exp.h"

#include <errno.h>
#include <math.h>

/* After scaling to ||X||_inf < 0.5 the Taylor remainder is below
 * 0.5^11 / 11! ~ 1e-11, far under float epsilon. */
#define TAYLOR_TERMS 10
#define MAX_SQUARINGS 40

static agv_mat4_t mat4_mul(const agv_mat4_t *a, const agv_mat4_t *b)
{
    agv_mat4_t out;
    for (int r = 0; r < AGV_MAT4_N; ++r) {
        for (int c = 0; c < AGV_MAT4_N; ++c) {
            float acc = 0.0f;
            for (int k = 0; k < AGV_MAT4_N; ++k) {
                acc += a->m[r][k] * b->m[k][c];
            }
            out.m[r][c] = acc;
        }
    }
    return out;
}

int agv_mat4_exp(const agv_mat4_t *m, float h_s, agv_mat4_t *out)
{
    /* Scaling: X = M h / 2^s with ||X||_inf < 0.5. */
    float norm = 0.0f;
    for (int r = 0; r < AGV_MAT4_N; ++r) {
        float row = 0.0f;
        for (int c = 0; c < AGV_MAT4_N; ++c) {
            row += fabsf(m->m[r][c]);
        }
        norm = row > norm ? row : norm;
    }
    norm *= h_s;
    if (!isfinite(norm)) {
        return -EINVAL;
    }
    int squarings = 0;
    float scale = h_s;
    while (norm >= 0.5f) {
        if (squarings >= MAX_SQUARINGS) {
            return -EINVAL;
        }
        norm *= 0.5f;
        scale *= 0.5f;
        ++squarings;
    }
    agv_mat4_t x;
    for (int r = 0; r < AGV_MAT4_N; ++r) {
        for (int c = 0; c < AGV_MAT4_N; ++c) {
            x.m[r][c] = m->m[r][c] * scale;
        }
    }

    /* Horner form: F = X (I + X/2 (I + X/3 (... (I + X/N)))). */
    agv_mat4_t f;
    for (int r = 0; r < AGV_MAT4_N; ++r) {
        for (int c = 0; c < AGV_MAT4_N; ++c) {
            f.m[r][c] = (r == c) ? 1.0f : 0.0f;
        }
    }
    for (int k = TAYLOR_TERMS; k >= 2; --k) {
        const agv_mat4_t xf = mat4_mul(&x, &f);
        const float inv_k = 1.0f / (float)k;
        for (int r = 0; r < AGV_MAT4_N; ++r) {
            for (int c = 0; c < AGV_MAT4_N; ++c) {
                f.m[r][c] = ((r == c) ? 1.0f : 0.0f) + xf.m[r][c] * inv_k;
            }
        }
    }
    f = mat4_mul(&x, &f);

    /* Squaring: (I + F)^2 = I + (2 F + F^2), so exp(M h) = I + F after s
     * doublings. */
    for (int k = 0; k < squarings; ++k) {
        const agv_mat4_t ff = mat4_mul(&f, &f);
        for (int r = 0; r < AGV_MAT4_N; ++r) {
            for (int c = 0; c < AGV_MAT4_N; ++c) {
                f.m[r][c] = 2.0f * f.m[r][c] + ff.m[r][c];
            }
        }
    }
    for (int r = 0; r < AGV_MAT4_N; ++r) {
        for (int c = 0; c < AGV_MAT4_N; ++c) {
            const float v = f.m[r][c] + ((r == c) ? 1.0f : 0.0f);
            if (!isfinite(v)) {
                return -EINVAL;
            }
            out->m[r][c] = v;
        }
    }
    return 0;
}
