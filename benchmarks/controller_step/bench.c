/* Timing loop for an `auvsym codegen` folder: ns per <prefix>_step.
 *
 * Build (run.py does this): cc -std=c99 -O2 -DBENCH_HEADER='"auvsym_ctrl.h"' -DBENCH_P=auvsym_ctrl
 *     -I DIR bench.c DIR/auvsym_ctrl.c DIR/auvsym_ctrl_gen.c -lm
 * usage: ./bench vectors.bin [steps [repeats]]
 * Inputs: the first samples of vectors.bin (up to 2000), cycled; prints the best repeat.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include BENCH_HEADER

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define API(name) CAT(BENCH_P, name)
#define T(name) CAT(BENCH_P, name)

#define N_MAX 2000

static T(_state) state;
static T(_params) params;
static T(_work) work;
static T(_input) inputs[N_MAX];
static T(_output) out;

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

int main(int argc, char **argv)
{
    double head[8], skip[4 + 6], rec[54], best = 1e300, sink = 0.0;
    char magic[8];
    long n, k, steps = argc > 2 ? atol(argv[2]) : 200000, repeats = argc > 3 ? atol(argv[3]) : 7;
    long r, i;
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
            inputs[k].eta[j] = (T(_real))rec[j];
            inputs[k].nu[j] = (T(_real))rec[6 + j];
            inputs[k].eta_d[j] = (T(_real))rec[12 + j];
            inputs[k].eta_d_dot[j] = (T(_real))rec[18 + j];
            inputs[k].eta_d_ddot[j] = (T(_real))rec[24 + j];
            inputs[k].eta_d_dddot[j] = (T(_real))rec[30 + j];
        }
    }
    fclose(f);
    API(_params_default)(&params);
    for (r = 0; r < repeats; ++r) {
        double t0, t1;
        API(_state_reset)(&state);
        API(_init)(&state, &params, &inputs[0], &work);
        t0 = now_ns();
        for (i = 0; i < steps; ++i) {
            failures += API(_step)(&state, &params, &inputs[i % n], &out, &work) != 0;
        }
        t1 = now_ns();
        sink += (double)out.tau[0];
        if ((t1 - t0) / (double)steps < best) {
            best = (t1 - t0) / (double)steps;
        }
    }
    printf("ns_per_step %.2f steps %ld repeats %ld failures %d sink %g\n", best, steps, repeats,
           failures, sink);
    return failures != 0;
}
