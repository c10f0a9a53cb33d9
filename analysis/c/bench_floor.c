/* The physical limit of a closed-loop trial: the arithmetic of each communication step with no FMI layer,
 * no master and no bookkeeping, in one tight loop over P runs. Compiled with the plant FMU's own generated
 * equations (model_equations.c, model_info.h, rosenbrock.c from its sources/) and the SNS communication step
 * over lanes (sns_comm_lanes, pipeline/cosim/lanes.py); analysis/bench_floor.py builds and times it.
 *
 * Per communication step: every run's plant advances one step of h, then every run's SNS advances with the
 * outputs from the step's start (the compiled path's scheme). Two plant variants:
 *   FLOOR_BARE        the integration formula's own arithmetic only: one Rosenbrock-W step of h (the
 *                     right-hand side with the Jacobian at the start and once more at the midpoint, W
 *                     factored once, two solves: the FMU's integrator evaluates the Jacobian at the start
 *                     of every communication step) and the outputs at its end;
 *   FLOOR_INTEGRATOR  the FMU's adaptive integrator (ros_integrate: error estimate, step-size control) and
 *                     the outputs evaluated with the end point's derivatives, as the FMU does. */
#define _POSIX_C_SOURCE 199309L /* clock_gettime */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "model_equations.h"
#include "model_info.h"
#include "rosenbrock.h"

enum { FLOOR_BARE = 0, FLOOR_INTEGRATOR = 1 };

void sns_comm_lanes(const double *const *in, double *const *out, long stride, long n);

typedef int (*CasadiFn)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);

typedef struct {
    const casadi_real *arg[WORK_ARG];
    casadi_real *res[WORK_RES];
    casadi_int iw[WORK_IW];
    casadi_real w[WORK_W];
    const double *u, *p;
    double *z;
} Plant;

static int call(Plant *m, CasadiFn fn, double t, const double *x, double *out0, double *out1, double *out2) {
    m->arg[0] = &t;
    m->arg[1] = x;
    m->arg[2] = m->u;
    m->arg[3] = m->p;
    m->res[0] = out0;
    m->res[1] = out1;
    m->res[2] = out2;
    return fn(m->arg, m->res, m->iw, m->w, 0);
}

static int rhs(void *ctx, double t, const double *x, double *xdot) {
    return call(ctx, eq_ode, t, x, xdot, NULL, NULL);
}

static int rhs_end(void *ctx, double t, const double *x, double *xdot) {
    Plant *m = ctx;
    return call(m, eq_ode_algebraic, t, x, xdot, m->z, NULL);
}

static int jac(void *ctx, double t, const double *x, double *xdot, double *dfdx, double *dfdt) {
    return call(ctx, eq_ode_jacobian, t, x, xdot, dfdx, dfdt);
}

/* W = I - h d J factored in place (no pivoting: W is close to I at these steps), then solve W y = b */
static void factor(double *w, const double *j, double hd) {
    for (int c = 0; c < NX; c++)
        for (int r = 0; r < NX; r++) w[c * NX + r] = (r == c) - hd * j[c * NX + r];
    for (int k = 0; k < NX; k++) {
        w[k * NX + k] = 1.0 / w[k * NX + k];
        for (int r = k + 1; r < NX; r++) w[k * NX + r] *= w[k * NX + k];
        for (int c = k + 1; c < NX; c++)
            for (int r = k + 1; r < NX; r++) w[c * NX + r] -= w[k * NX + r] * w[c * NX + k];
    }
}

static void solve(const double *w, double *b) {
    for (int k = 0; k < NX; k++)
        for (int r = k + 1; r < NX; r++) b[r] -= w[k * NX + r] * b[k];
    for (int k = NX - 1; k >= 0; k--) {
        b[k] *= w[k * NX + k];
        for (int r = 0; r < k; r++) b[r] -= w[k * NX + r] * b[k];
    }
}

static int row_of(const char *name) {
    for (int r = 0; r < N_VARIABLES; r++)
        if (VARIABLES[r].kind == KIND_ALGEBRAIC && strcmp(VARIABLES[r].name, name) == 0) return VARIABLES[r].index;
    return -1;
}

/* CPU seconds of n_steps communication steps of h for P runs (negative: a bad argument or a failure).
 * x0 (NX), p (NP): the plant's initial state and parameters, the same for every run; outputs: the n_y plant
 * outputs the SNS reads, by name. V (P x n_neurons), params (P x n_params), numbers (P x n_numbers),
 * motor (P x 2): the SNS's state and numbers and the motor voltages at t = 0, y0 (n_y): the outputs then.
 * checksum: the sum of the final body angles' magnitudes, so that nothing is optimized away. */
double floor_run(int variant, int P, long n_steps, double h, double rtol, const double *x0, const double *p,
                 const char *const *outputs, int n_y, const double *y0, const double *V, int n_neurons,
                 const double *params, int n_params, const double *numbers, int n_numbers, const double *motor,
                 double *checksum) {
    const long stride = (P + 7) / 8 * 8;
    const double d = 1.0 / (2.0 + sqrt(2.0));
    int out_index[16];
    if (n_y > 16) return -1.0;
    for (int j = 0; j < n_y; j++)
        if ((out_index[j] = row_of(outputs[j])) < 0) return -1.0;
    double *x = malloc(sizeof(double) * NX * P), *u = malloc(sizeof(double) * 2 * P);
    double *z = malloc(sizeof(double) * LEN(NZ) * P);
    double *jacobian = malloc(sizeof(double) * (NX * NX + NX) * P), *w = malloc(sizeof(double) * NX * NX * P);
    /* the integrator's workspace and step suggestion per run, as each FMU instance has its own */
    double *ros_work = calloc((size_t)ROS_WORK_DOUBLES(NX) * P, sizeof(double)), *h_next = malloc(sizeof(double) * P);
    size_t *pivots = malloc(sizeof(size_t) * LEN(NX) * P);
    double *lanes = malloc(sizeof(double) * stride * (2 * n_neurons + n_y + n_params + n_numbers + 2));
    Plant *plant = malloc(sizeof(Plant));
    if (!x || !u || !z || !jacobian || !w || !ros_work || !h_next || !pivots || !lanes || !plant)
        return -2.0;
    double *V_lanes = lanes, *V_next = V_lanes + stride * n_neurons, *y_lanes = V_next + stride * n_neurons;
    double *p_lanes = y_lanes + stride * n_y, *q_lanes = p_lanes + stride * n_params;
    double *m_lanes = q_lanes + stride * n_numbers;
    for (long l = 0; l < stride; l++) {
        const long i = l < P ? l : 0;
        for (int j = 0; j < n_neurons; j++) V_lanes[j * stride + l] = V[i * n_neurons + j];
        for (int j = 0; j < n_params; j++) p_lanes[j * stride + l] = params[i * n_params + j];
        for (int j = 0; j < n_numbers; j++) q_lanes[j * stride + l] = numbers[i * n_numbers + j];
        for (int j = 0; j < n_y; j++) y_lanes[j * stride + l] = y0[j];
    }
    for (int i = 0; i < P; i++) {
        memcpy(x + i * NX, x0, sizeof(double) * NX);
        u[2 * i] = motor[2 * i];
        u[2 * i + 1] = motor[2 * i + 1];
        h_next[i] = 0.0;
    }
    plant->p = p;
    double atol[LEN(NX)];
    for (int i = 0; i < NX; i++) atol[i] = rtol * X_NOMINAL[i];
    RosProblem prob = {rhs, jac, rhs_end, plant, rtol, atol, h, MAX_STEPS_PER_COMMUNICATION_STEP};
    int failed = 0;
    struct timespec start, end;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &start);
    for (long k = 0; k < n_steps && !failed; k++) {
        const double t = k * h;
        for (int i = 0; i < P; i++) {
            double *xi = x + i * NX, *zi = z + i * LEN(NZ);
            plant->u = u + 2 * i;
            plant->z = zi;
            if (variant == FLOOR_BARE) {
                double *ji = jacobian + i * (NX * NX + NX), *wi = w + i * NX * NX;
                double f[NX], k1[NX], k2[NX], mid[NX];
                failed |= jac(plant, t, xi, f, ji, ji + NX * NX);
                factor(wi, ji, h * d);
                for (int r = 0; r < NX; r++) k1[r] = f[r] + h * d * ji[NX * NX + r];
                solve(wi, k1);
                for (int r = 0; r < NX; r++) mid[r] = xi[r] + 0.5 * h * k1[r];
                failed |= rhs(plant, t + 0.5 * h, mid, f);
                for (int r = 0; r < NX; r++) k2[r] = f[r] - k1[r];
                solve(wi, k2);
                for (int r = 0; r < NX; r++) xi[r] += h * (k2[r] + k1[r]);
                failed |= call(plant, eq_algebraic, t + h, xi, zi, NULL, NULL);
            } else {
                RosWorkspace ws = {ros_work + i * ROS_WORK_DOUBLES(NX), pivots + i * LEN(NX)};
                double ti = t;
                long steps = 0;
                int end_evaluated = 0;
                failed |= ros_integrate(NX, &prob, &ws, &ti, t + h, xi, h_next + i, &steps,
                                        &end_evaluated) != ROS_OK;
                if (!end_evaluated) failed |= call(plant, eq_algebraic, t + h, xi, zi, NULL, NULL);
            }
        }
        const double *in[] = {V_lanes, y_lanes, p_lanes, q_lanes};
        double *out[] = {V_next, m_lanes};
        sns_comm_lanes(in, out, stride, stride);
        double *swap = V_lanes;
        V_lanes = V_next;
        V_next = swap;
        for (int i = 0; i < P; i++) {
            u[2 * i] = m_lanes[i];
            u[2 * i + 1] = m_lanes[stride + i];
            for (int j = 0; j < n_y; j++) y_lanes[j * stride + i] = z[i * LEN(NZ) + out_index[j]];
        }
    }
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &end);
    *checksum = 0.0;
    for (int i = 0; i < P; i++) *checksum += fabs(x[i * NX]);
    free(x), free(u), free(z), free(jacobian), free(w), free(ros_work), free(h_next), free(pivots);
    free(lanes), free(plant);
    if (failed || !isfinite(*checksum)) return -3.0;
    return (end.tv_sec - start.tv_sec) + 1e-9 * (end.tv_nsec - start.tv_nsec);
}
