/* Timing loop for an `auvsym codegen` folder: ns per <prefix>_step, and ns per step of a minimal
 * arithmetic kernel of the same operations (no API checks, no argument arrays) on the same data.
 *
 * Build (run.py does this): cc -std=c99 -O2 -DBENCH_HEADER='"auvsym_ctrl.h"' -DBENCH_P=auvsym_ctrl
 *     -DBENCH_PU=AUVSYM_CTRL -DBENCH_G1=2000 -DBENCH_G2=500 [-DBENCH_FLOAT]
 *     -I DIR bench.c DIR/auvsym_ctrl.c DIR/auvsym_ctrl_gen.c -lm
 * usage: ./bench vectors.bin [steps [repeats]]
 * Inputs: the first samples of vectors.bin (up to 2000). A pass replays them from the recorded
 * initial state (reset and init are not timed), so the state follows the recorded run; passes
 * are repeated until `steps` steps are timed. Prints the best of `repeats` for the API and for
 * the kernel, and the largest difference of the kernel's tau, e2 and state from the API's over
 * one pass (relative to their largest entry): the kernel must compute the same step.
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include BENCH_HEADER

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define API(name) CAT(BENCH_P, name)
#define T(name) CAT(BENCH_P, name)
#define M(name) CAT(BENCH_PU, name)

#define N_MAX 2000

typedef T(_real) real;
#ifdef BENCH_FLOAT
#define RSIN sinf
#define RCOS cosf
#define RTANH tanhf
#define RSQRT sqrtf
#else
#define RSIN sin
#define RCOS cos
#define RTANH tanh
#define RSQRT sqrt
#endif

#define NH M(_N_HIDDEN)
#define NW (NH + 1)
#define NI 19
#define NO 6

static T(_state) state;
static T(_params) params;
static T(_work) work;
static T(_input) inputs[N_MAX];
static T(_output) out;
static T(_output) outs[N_MAX];
static real x_api[N_MAX][M(_N_STATE)];

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

/* The minimal kernel: J(eta)^-1 (ZYX Euler angles), e1, e2, the NN forward pass, tau, the Euler
 * steps of v, W_hat, V_hat (rank-one updates) and the radial projection, written directly with
 * the partial sums in registers (N2 = 5 written out: the paper's network). */
#if NH != 5
#error "the minimal kernel is written for N2 = 5 (the paper's network)"
#endif
#define J5(X) X(0) X(1) X(2) X(3) X(4)
#define J6(X) X(0) X(1) X(2) X(3) X(4) X(5)
static void kernel(const real *restrict x, real *restrict xn, const T(_input) *restrict in,
                   const T(_params) *restrict p, const real *restrict e2_0, real *restrict tau,
                   real *restrict e2)
{
    const real *W = x + M(_OFFSET_W), *V = x + M(_OFFSET_V), *v = x + M(_OFFSET_v);
    real *Wn = xn + M(_OFFSET_W), *Vn = xn + M(_OFFSET_V), *vn = xn + M(_OFFSET_v);
    real q[6], g[NI], gd[NI], sig[NW], c[NW], d[NH], n2w, n2v;
    real cf = RCOS(in->eta[3]), sf = RSIN(in->eta[3]), ct = RCOS(in->eta[4]);
    real st = RSIN(in->eta[4]), cp = RCOS(in->eta[5]), sp = RSIN(in->eta[5]);
    const real dt = (real)M(_DT);
    int i, k;
    for (i = 0; i < 6; ++i) {
        q[i] = p->k1[i] * (in->eta_d[i] - in->eta[i]) + in->eta_d_dot[i];
    }
    e2[0] = cp * ct * q[0] + sp * ct * q[1] - st * q[2] - in->nu[0];
    e2[1] = (cp * st * sf - sp * cf) * q[0] + (sp * st * sf + cp * cf) * q[1] + ct * sf * q[2]
            - in->nu[1];
    e2[2] = (cp * st * cf + sp * sf) * q[0] + (sp * st * cf - cp * sf) * q[1] + ct * cf * q[2]
            - in->nu[2];
    e2[3] = q[3] - st * q[5] - in->nu[3];
    e2[4] = cf * q[4] + ct * sf * q[5] - in->nu[4];
    e2[5] = -sf * q[4] + ct * cf * q[5] - in->nu[5];
    g[0] = 1;
    gd[0] = 0;
    for (i = 0; i < 6; ++i) {
        g[1 + i] = in->eta_d[i];
        g[7 + i] = gd[1 + i] = in->eta_d_dot[i];
        g[13 + i] = gd[7 + i] = in->eta_d_ddot[i];
        gd[13 + i] = in->eta_d_dddot[i];
    }
    {
#define DECL(j) real a##j = 0, b##j = 0;
        J5(DECL)
#undef DECL
        for (i = 0; i < NI; ++i) {
#define ACC(j) a##j += V[NI * j + i] * g[i]; b##j += V[NI * j + i] * gd[i];
            J5(ACC)
#undef ACC
        }
        sig[0] = 1;
        c[0] = 0;
#define ACT(j) sig[1 + j] = (real)0.5 * (1 + RTANH(a##j / 2)); \
        c[1 + j] = (real)BENCH_G1 * dt * (sig[1 + j] * (1 - sig[1 + j])) * b##j;
        J5(ACT)
#undef ACT
    }
    {
#define DECL(k) real f##k = 0;
        J6(DECL)
#undef DECL
        for (i = 0; i < NW; ++i) {
#define ACC(k) f##k += W[NW * k + i] * sig[i];
            J6(ACC)
#undef ACC
        }
#define TAU(k) tau[k] = f##k + (p->ks[k] + 1) * (e2[k] - e2_0[k]) + v[k];
        J6(TAU)
#undef TAU
    }
    for (k = 0; k < NO; ++k) {
        vn[k] = v[k] + dt * ((p->ks[k] + 1) * p->alpha[k] * e2[k]
                             + p->beta[k] * (real)((e2[k] > 0) - (e2[k] < 0)));
    }
    {
#define DECL(j) real t##j = 0;
        J5(DECL)
#undef DECL
        for (k = 0; k < NO; ++k) {
#define ACC(j) t##j += W[NW * k + 1 + j] * e2[k];
            J5(ACC)
#undef ACC
        }
#define OUT(j) d[j] = t##j * ((real)BENCH_G2 * dt * (sig[1 + j] * (1 - sig[1 + j])));
        J5(OUT)
#undef OUT
    }
    {
#define DECL(i) real s##i = 0;
        J6(DECL)
#undef DECL
        for (k = 0; k < NO; ++k) {
#define UPD(i) { real y = W[NW * k + i] + c[i] * e2[k]; Wn[NW * k + i] = y; s##i += y * y; }
            J6(UPD)
#undef UPD
        }
        n2w = s0 + s1 + s2 + s3 + s4 + s5;
    }
    {
#define DECL(j) real s##j = 0;
        J5(DECL)
#undef DECL
        for (i = 0; i < NI; ++i) {
#define UPD(j) { real y = V[NI * j + i] + gd[i] * d[j]; Vn[NI * j + i] = y; s##j += y * y; }
            J5(UPD)
#undef UPD
        }
        n2v = s0 + s1 + s2 + s3 + s4;
    }
    if (n2w > (real)M(_W_B)) {
        real s = RSQRT((real)M(_W_B) / n2w);
        for (i = 0; i < NW * NO; ++i) {
            Wn[i] *= s;
        }
    }
    if (n2v > (real)M(_V_B)) {
        real s = RSQRT((real)M(_V_B) / n2v);
        for (i = 0; i < NI * NH; ++i) {
            Vn[i] *= s;
        }
    }
}

static real kx[2][M(_N_STATE)], ktau[NO], ke2[NO];

static double rel_diff(const real *a, const real *b, int n, double *scale)
{
    double num = 0.0;
    int i;
    for (i = 0; i < n; ++i) {
        double dd = fabs((double)a[i] - (double)b[i]);
        if (!(dd <= num)) {
            num = dd;
        }
        if (fabs((double)b[i]) > *scale) {
            *scale = fabs((double)b[i]);
        }
    }
    return num;
}

int main(int argc, char **argv)
{
    double head[8], skip[4 + 6], rec[54], best = 1e300, best_k = 1e300, sink = 0.0;
    double dtau = 0, de2 = 0, dx = 0, stau = 0, se2 = 0, sx = 0;
    char magic[8];
    long n, k, steps = argc > 2 ? atol(argv[2]) : 200000, repeats = argc > 3 ? atol(argv[3]) : 7;
    long r, i, done;
    int j, failures = 0;
    FILE *f = fopen(argc > 1 ? argv[1] : "vectors.bin", "rb");
    if (!f || fread(magic, 1, 8, f) != 8 || fread(head, sizeof(double), 8, f) != 8
        || fread(skip, sizeof(double), 10, f) != 10) {
        fprintf(stderr, "cannot read the vector file\n");
        return 2;
    }
    {   /* skip x_c0 */
        double x;
        for (i = 0; i < (long)head[4]; ++i) {
            if (fread(&x, sizeof(double), 1, f) != 1) {
                return 2;
            }
        }
    }
    n = (long)head[1];
    if (n > N_MAX) {
        n = N_MAX;
    }
    if (n > (long)head[5]) {
        n = (long)head[5]; /* stay before the first checkpoint record */
    }
    for (k = 0; k < n; ++k) {
        if (fread(rec, sizeof(double), 54, f) != 54) {
            return 2;
        }
        for (j = 0; j < 6; ++j) {
            inputs[k].eta[j] = (real)rec[j];
            inputs[k].nu[j] = (real)rec[6 + j];
            inputs[k].eta_d[j] = (real)rec[12 + j];
            inputs[k].eta_d_dot[j] = (real)rec[18 + j];
            inputs[k].eta_d_ddot[j] = (real)rec[24 + j];
            inputs[k].eta_d_dddot[j] = (real)rec[30 + j];
        }
    }
    fclose(f);
    API(_params_default)(&params);
    /* one pass of the API, recorded, for the kernel's check */
    API(_state_reset)(&state);
    API(_init)(&state, &params, &inputs[0], &work);
    for (k = 0; k < n; ++k) {
        failures += API(_step)(&state, &params, &inputs[k], &outs[k], &work) != 0;
        memcpy(x_api[k], API(_state_x_c)(&state), sizeof x_api[k]);
    }
    for (r = 0; r < repeats; ++r) {
        double t = 0, tk = 0, t0;
        for (done = 0; done < steps; done += n) {
            API(_state_reset)(&state);
            API(_init)(&state, &params, &inputs[0], &work);
            t0 = now_ns();
            for (k = 0; k < n; ++k) {
                failures += API(_step)(&state, &params, &inputs[k], &out, &work) != 0;
            }
            t += now_ns() - t0;
            sink += (double)out.tau[0];
        }
        for (done = 0; done < steps; done += n) {
            API(_state_reset)(&state);
            memcpy(kx[0], API(_state_x_c)(&state), sizeof kx[0]);
            t0 = now_ns();
            for (k = 0; k < n; ++k) {
                kernel(kx[k & 1], kx[1 - (k & 1)], &inputs[k], &params, state.e2_0, ktau, ke2);
            }
            tk += now_ns() - t0;
            sink += (double)ktau[0];
        }
        if (t / (double)(done) < best) {
            best = t / (double)done;
        }
        if (tk / (double)(done) < best_k) {
            best_k = tk / (double)done;
        }
    }
    /* the kernel computes the same step: one pass against the recorded API outputs */
    API(_state_reset)(&state);
    API(_init)(&state, &params, &inputs[0], &work);
    memcpy(kx[0], API(_state_x_c)(&state), sizeof kx[0]);
    for (k = 0; k < n; ++k) {
        kernel(kx[k & 1], kx[1 - (k & 1)], &inputs[k], &params, state.e2_0, ktau, ke2);
        double a = rel_diff(ktau, outs[k].tau, NO, &stau), b = rel_diff(ke2, outs[k].e2, NO, &se2);
        double c = rel_diff(kx[1 - (k & 1)], x_api[k], M(_N_STATE), &sx);
        dtau = a > dtau ? a : dtau;
        de2 = b > de2 ? b : de2;
        dx = c > dx ? c : dx;
    }
    printf("ns_per_step %.2f kernel_ns_per_step %.2f steps %ld repeats %ld failures %d "
           "kernel_diff %.3g %.3g %.3g sink %g\n", best, best_k, steps, repeats, failures,
           dtau / stau, de2 / se2, dx / sx, sink);
    return failures != 0;
}
