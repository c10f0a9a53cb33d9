#include "rosenbrock.h"

#include <math.h>
#include <string.h>

/* the substitutions of a small solve, unrolled completely where the compiler knows n (it does not unroll
 * triangular loops on its own) */
#if defined(__GNUC__)
#define UNROLLED _Pragma("GCC unroll 8")
#else
#define UNROLLED
#endif

const char *ros_message(int code) {
    switch (code) {
    case ROS_OK: return "ok";
    case ROS_MODEL_FAILED: return "the model equations returned a non-finite value";
    case ROS_STEP_TOO_SMALL: return "the step size fell below the resolution of time";
    case ROS_TOO_MANY_STEPS: return "too many internal steps";
    case ROS_SINGULAR: return "singular iteration matrix";
    default: return "unknown integrator failure";
    }
}

int ros_all_finite(const double *v, size_t n) {
    for (size_t i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* LU factorization with partial pivoting of the column-major n x n matrix a, in place, with the reciprocals
 * of U's diagonal stored on the diagonal (the solves multiply by them: a division's latency is most of a
 * small solve's). Inline, so that the compiler specializes it for the caller's n, a constant in the FMU. */
static inline int lu_factor(double *a, size_t n, size_t *piv) {
    for (size_t k = 0; k < n; k++) {
        size_t p = k;
        double big = fabs(a[k * n + k]);
        for (size_t i = k + 1; i < n; i++) {
            double v = fabs(a[k * n + i]);
            if (v > big) { big = v; p = i; }
        }
        piv[k] = p;
        if (big == 0.0) return -1;
        if (p != k)
            for (size_t j = 0; j < n; j++) {
                double tmp = a[j * n + k];
                a[j * n + k] = a[j * n + p];
                a[j * n + p] = tmp;
            }
        const double pivot = 1.0 / a[k * n + k];
        a[k * n + k] = pivot;
        for (size_t i = k + 1; i < n; i++) a[k * n + i] *= pivot;
        for (size_t j = k + 1; j < n; j++) {
            double akj = a[j * n + k];
            if (akj != 0.0)
                for (size_t i = k + 1; i < n; i++) a[j * n + i] -= a[k * n + i] * akj;
        }
    }
    return 0;
}

static inline void lu_solve(const double *a, size_t n, const size_t *piv, double *b) {
    /* the factorization swapped whole rows, so apply every interchange before the substitutions */
    for (size_t k = 0; k < n; k++) {
        size_t p = piv[k];
        if (p != k) { double tmp = b[k]; b[k] = b[p]; b[p] = tmp; }
    }
    UNROLLED
    for (size_t k = 0; k < n; k++)
        UNROLLED
        for (size_t i = k + 1; i < n; i++) b[i] -= a[k * n + i] * b[k];
    UNROLLED
    for (size_t k = n; k-- > 0;) {
        b[k] *= a[k * n + k];
        UNROLLED
        for (size_t i = 0; i < k; i++) b[i] -= a[k * n + i] * b[k];
    }
}

/* the smallest step the method takes between t and t_end: below it, t + h rounds to a few values only */
#define RESOLUTION(t, t_end) (16.0 * 2.220446049250313e-16 * fmax(fabs(t), fabs(t_end)))

static int finish(int code, double h_suggest, double *h, long steps, long *steps_taken) {
    *h = h_suggest;
    if (steps_taken) *steps_taken += steps;
    return code;
}

int ros_integrate(const size_t n, const RosProblem *prob, RosWorkspace *ws, double *t, double t_end, double *x,
                  double *h, long *steps_taken, int *end_evaluated) {
    const double d = 1.0 / (2.0 + sqrt(2.0));
    const double e32 = 6.0 + sqrt(2.0);
    double *f0 = ws->work, *f1 = f0 + n, *f2 = f1 + n, *k1 = f2 + n, *k2 = k1 + n, *k3 = k2 + n;
    double *xnew = k3 + n, *tmp = xnew + n;
    double *lu = tmp + n;       /* W = I - hh d J, factored */
    double *jac = lu + n * n;   /* J = df/dx, n x n column-major, then df/dt */
    double *dfdt = jac + n * n;
    long steps = 0;
    double h_suggest = *h;

    *end_evaluated = 0;
    if (!(t_end > *t)) return ROS_OK;
    if (!(h_suggest > 0.0) || !isfinite(h_suggest)) h_suggest = t_end - *t;
    if (prob->h_max > 0.0 && h_suggest > prob->h_max) h_suggest = prob->h_max;
    if (t_end - *t <= RESOLUTION(*t, t_end)) {
        /* an interval at or below the resolution of time (a master's last step that lands a few ulps short
         * of its end): one explicit Euler step, whose error h^2*|x''|/2 lies far below the rounding of x */
        const double hh = t_end - *t;
        if (prob->rhs(prob->ctx, *t, x, f0) != 0 || !ros_all_finite(f0, n))
            return finish(ROS_MODEL_FAILED, h_suggest, h, 0, steps_taken);
        for (size_t i = 0; i < n; i++) xnew[i] = x[i] + hh * f0[i];
        if (!ros_all_finite(xnew, n)) return finish(ROS_MODEL_FAILED, h_suggest, h, 0, steps_taken);
        memcpy(x, xnew, n * sizeof(double));
        *t = t_end;
        return finish(ROS_OK, h_suggest, h, 1, steps_taken);
    }

    while (*t < t_end) {
        /* f, df/dx and df/dt at the step's start in one evaluation, which costs little more than the
         * Jacobian alone: a doStep's first step cannot reuse an earlier f (the inputs changed), and a later
         * internal step recomputes f with its Jacobian rather than keep the previous step's end value */
        if (prob->jac(prob->ctx, *t, x, f0, jac, dfdt) != 0 || !ros_all_finite(f0, n) || !ros_all_finite(jac, n * n) ||
            !ros_all_finite(dfdt, n))
            return finish(ROS_MODEL_FAILED, h_suggest, h, steps, steps_taken);
        for (;;) {
            if (steps >= prob->max_steps) return finish(ROS_TOO_MANY_STEPS, h_suggest, h, steps, steps_taken);
            const double remaining = t_end - *t;
            const double resolution = RESOLUTION(*t, t_end);
            /* take the rest of the interval when the suggested step reaches (or nearly reaches) its end */
            const int last = h_suggest >= remaining - resolution;
            const double hh = last ? remaining : h_suggest;
            if (hh <= resolution) return finish(ROS_STEP_TOO_SMALL, h_suggest, h, steps, steps_taken);
            steps++;

            for (size_t j = 0; j < n; j++)
                for (size_t i = 0; i < n; i++) lu[j * n + i] = (i == j ? 1.0 : 0.0) - hh * d * jac[j * n + i];
            if (lu_factor(lu, n, ws->pivots) != 0) {
                h_suggest = 0.5 * hh;
                continue;
            }
            for (size_t i = 0; i < n; i++) k1[i] = f0[i] + hh * d * dfdt[i];
            lu_solve(lu, n, ws->pivots, k1);
            for (size_t i = 0; i < n; i++) tmp[i] = x[i] + 0.5 * hh * k1[i];
            int ok = prob->rhs(prob->ctx, *t + 0.5 * hh, tmp, f1) == 0 && ros_all_finite(f1, n);
            if (ok) {
                for (size_t i = 0; i < n; i++) k2[i] = f1[i] - k1[i];
                lu_solve(lu, n, ws->pivots, k2);
                for (size_t i = 0; i < n; i++) {
                    k2[i] += k1[i];
                    xnew[i] = x[i] + hh * k2[i];
                }
                /* at the end of the interval, the model may evaluate its outputs with the derivatives */
                if (last && prob->rhs_end != NULL)
                    ok = prob->rhs_end(prob->ctx, t_end, xnew, f2) == 0 && ros_all_finite(f2, n);
                else
                    ok = prob->rhs(prob->ctx, *t + hh, xnew, f2) == 0 && ros_all_finite(f2, n);
            }
            double err = INFINITY;
            if (ok) {
                for (size_t i = 0; i < n; i++)
                    k3[i] = f2[i] - e32 * (k2[i] - f1[i]) - 2.0 * (k1[i] - f0[i]) + hh * d * dfdt[i];
                lu_solve(lu, n, ws->pivots, k3);
                err = 0.0;
                for (size_t i = 0; i < n; i++) {
                    const double scale = prob->atol[i] + prob->rtol * fmax(fabs(x[i]), fabs(xnew[i]));
                    const double e = fabs(hh / 6.0 * (k1[i] - 2.0 * k2[i] + k3[i])) / scale;
                    if (!(e <= err)) err = e; /* also propagates NaN */
                }
                if (!isfinite(err)) err = INFINITY;
            }
            /* the local error behaves like h^3: the classic safety factor 0.8 and growth limits 0.1 and 5
             * (below an error of (0.8 / 5)^3 the factor is the limit, without the cube root) */
            double factor = 5.0;
            if (!isfinite(err))
                factor = 0.1;
            else if (err > 0.004096)
                factor = fmax(0.1, fmin(5.0, 0.8 / cbrt(err)));
            if (err <= 1.0) {
                memcpy(x, xnew, n * sizeof(double));
                *t = last ? t_end : *t + hh;
                *end_evaluated = last && prob->rhs_end != NULL;
                /* a step shortened to hit t_end says little about a larger one: keep the suggestion */
                if (!(last && hh < h_suggest && factor >= 1.0)) h_suggest = hh * factor;
                if (prob->h_max > 0.0 && h_suggest > prob->h_max) h_suggest = prob->h_max;
                break;
            }
            h_suggest = hh * factor; /* rejected: retry from the same point; the Jacobian stays valid */
        }
    }
    return finish(ROS_OK, h_suggest, h, steps, steps_taken);
}
