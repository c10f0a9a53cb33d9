/* Adaptive Rosenbrock integrator for stiff ODEs x' = f(t, x): the L-stable second-order method with a
 * third-order error estimate of Shampine & Reichelt (1997), the method of MATLAB's ode23s.
 * It needs the Jacobian df/dx and the time derivative df/dt, which the generated model code supplies, and
 * evaluates them at every step's starting point (a rejected step retries from the same point with them).
 * Nothing is kept between calls but the step suggestion the caller passes back, so a call's result is a
 * function of its arguments alone (docs/plant.md: why the Jacobian is not held across steps).
 * Each step factors one small dense matrix; no Newton iteration is needed, so there is no convergence
 * failure to handle, only step rejection by the error test. */
#ifndef BALANCE_ROSENBROCK_H
#define BALANCE_ROSENBROCK_H

#include <stddef.h>

/* the linkage of the functions below: internal in the FMU's one translation unit (model.h says why) */
#ifndef FMU_INTERNAL
#define FMU_INTERNAL
#endif

/* Evaluate f(t, x) into xdot. Return 0 on success, nonzero when the model cannot be evaluated. */
typedef int (*ros_rhs_fn)(void *ctx, double t, const double *x, double *xdot);
/* Evaluate f(t, x) into xdot with dfdx (column-major, n x n) and dfdt (n) at the same point, in one
 * evaluation (a step starts with all three). Return 0 on success. */
typedef int (*ros_jac_fn)(void *ctx, double t, const double *x, double *xdot, double *dfdx, double *dfdt);

typedef struct {
    ros_rhs_fn rhs;
    ros_jac_fn jac;
    /* optional: f at the end of the interval (t_end, x), used instead of rhs there, so that a model can
     * evaluate what it needs at the end point with the derivatives (its outputs) in one pass */
    ros_rhs_fn rhs_end;
    void *ctx;
    double rtol;            /* relative tolerance */
    const double *atol;     /* absolute tolerance per state (n values) */
    double h_max;           /* largest internal step; <= 0 means no limit */
    long max_steps;         /* attempted steps per call before giving up */
} RosProblem;

/* Scratch, ROS_WORK_DOUBLES(n) doubles and n size_t pivots owned by the caller: eight vectors, the
 * factorization of W = I - h d df/dx, and the Jacobian df/dx (n x n) with df/dt (n). */
#define ROS_WORK_DOUBLES(n) (8 * (n) + 2 * (n) * (n) + (n))
typedef struct {
    double *work;
    size_t *pivots;
} RosWorkspace;

enum {
    ROS_OK = 0,
    ROS_MODEL_FAILED = 1,     /* the model returned an error or a non-finite value */
    ROS_STEP_TOO_SMALL = 2,   /* the step size fell below the resolution of t */
    ROS_TOO_MANY_STEPS = 3,   /* max_steps exceeded */
    ROS_SINGULAR = 4          /* the iteration matrix I - h*d*J is singular */
};

/* Integrate the n states x from *t to t_end, updating x and *t (a caller that passes a constant n gets code
 * specialized for it). *h is the initial step guess on entry and the suggested next step on return (an
 * interval below the resolution of time leaves it alone: it is taken as one explicit Euler step). On
 * failure *t and x hold the last accepted point. *end_evaluated is set to 1 when the last call of rhs_end
 * was at the returned point (t_end, x), 0 otherwise. */
FMU_INTERNAL int ros_integrate(size_t n, const RosProblem *prob, RosWorkspace *ws, double *t, double t_end,
                               double *x, double *h, long *steps_taken, int *end_evaluated);

FMU_INTERNAL const char *ros_message(int code);

/* 1 when all n values are finite. */
FMU_INTERNAL int ros_all_finite(const double *v, size_t n);

#endif
