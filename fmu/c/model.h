/* What the version-neutral FMU core (fmu_core.c) needs from a model.
 *
 * A model is described by its generated model_info.h: the sizes below and VARIABLES, the value-reference
 * layout table (one row per value reference, in value-reference order), which the builder emits from the
 * same table as modelDescription.xml. A model kind implements the functions below: ode_model.c does it for
 * the CasADi-generated ODEs of the Modelica plants; sns_model.c does it for a model with discrete states
 * only (no NX), the SNS controller, whose model_do_step is its discrete update and whose derivative
 * functions are empty.
 *
 * Sizes (macros of model_info.h): NX continuous states, NXD discrete states, NU inputs, NP parameters,
 * NPC calculated parameters, NZ algebraic variables (outputs and locals), N_VARIABLES rows of VARIABLES;
 * HAS_MODEL_EXCHANGE is 1 when the model offers the model-exchange interface (0: co-simulation only). */
#ifndef BALANCE_MODEL_H
#define BALANCE_MODEL_H

#include <stddef.h>

/* The linkage of the functions that the core, the model kinds and the integrator offer each other. An FMU's
 * sources are compiled as one translation unit, sources/fmu_unity.c, which defines this as `static`: the FMI
 * functions are then its only symbols with external linkage, and the sources of several FMUs link into one
 * program when each is compiled with its own FMI2_FUNCTION_PREFIX / FMI3_FUNCTION_PREFIX (docs/plant.md).
 * Any other file that includes this header (a test driver reading model_info.h) sees plain declarations. */
#ifndef FMU_INTERNAL
#define FMU_INTERNAL
#endif

#define LEN(n) ((n) > 0 ? (n) : 1)

/* Where a variable's value lives. */
typedef enum {
    KIND_STATE,          /* x[index]: a continuous state */
    KIND_DERIVATIVE,     /* xdot[index]: the time derivative of x[index] */
    KIND_DISCRETE_STATE, /* xd[index]: a state updated once per communication step */
    KIND_INPUT,          /* u[index] */
    KIND_PARAMETER,      /* p[index], settable before initialization ends, within [min, max] */
    KIND_CALCULATED,     /* pc[index]: a function of the parameters */
    KIND_ALGEBRAIC,      /* z[index]: a function of time, states, inputs and parameters */
    KIND_TIME            /* the independent variable */
} VariableKind;

/* The base type the importer sees; every value is stored as a double. */
typedef enum { TYPE_REAL, TYPE_INTEGER } VariableType;

typedef struct {
    const char *name;
    VariableKind kind;
    VariableType type;
    int index;      /* into the storage of its kind */
    double min, max; /* the range a parameter is checked against */
} ModelVariable;

/* The model kind's evaluation memory, allocated through the core's allocator. */
typedef struct ModelWork ModelWork;
typedef void *(*AllocateFn)(size_t count, size_t size);
typedef void (*ReleaseFn)(void *block);

FMU_INTERNAL ModelWork *model_work_new(AllocateFn allocate, ReleaseFn release);
FMU_INTERNAL void model_work_free(ModelWork *work, ReleaseFn release);

/* The values the model functions read and write. */
typedef struct {
    double time;
    double *x;        /* NX continuous states */
    double *xd;       /* NXD discrete states */
    const double *u;  /* NU inputs */
    const double *p;  /* NP parameters */
    const double *pc; /* NPC calculated parameters, valid */
} ModelValues;

/* Each evaluation returns 0 on success, nonzero when the model cannot be evaluated. */
FMU_INTERNAL int model_calculated_parameters(ModelWork *work, const double *p, double *pc);
FMU_INTERNAL int model_derivatives(ModelWork *work, const ModelValues *v, double *xdot);
FMU_INTERNAL int model_algebraics(ModelWork *work, const ModelValues *v, double *z);
/* d(xdot, z)/d(x, u), column-major, (NX + NZ) x (NX + NU) */
FMU_INTERNAL int model_full_jacobian(ModelWork *work, const ModelValues *v, double *jac);

/* Initialization: the discrete states that initialization determines, computed in place in v->xd from the
 * inputs and parameters, with the values in v->xd (the states' start values) as the starting point of any
 * iteration. Returns NULL, or a message (a static string) saying why they cannot be computed. A model whose
 * start values are its initial states leaves v->xd as it is. */
FMU_INTERNAL const char *model_initialize(ModelWork *work, ModelValues *v);

/* Co-simulation: what model_do_step reads and writes besides the values. */
typedef struct {
    double rtol;         /* relative tolerance */
    const double *atol;  /* absolute tolerances, NX values */
    double h_next;       /* in: the integrator's step suggestion from the last step (0 when unknown); out: the next */
    double *xdot, *z;    /* NX and NZ values: out, the derivatives and algebraic variables at the end point ... */
    int end_values;      /* ... when this is set to 1 (the kind evaluated them on the way) */
    double failed_at;    /* out, on failure: the time reached */
    long internal_steps; /* out: the work done, either way */
} ModelStep;

/* Co-simulation: advance v->x and v->xd from v->time to t_end, a communication step of h, with the inputs
 * held. Returns NULL, or a message (a static string) saying why the step failed, with step->failed_at the
 * time it reached. The core restores the states after a failure. A message is a static string or lives in
 * the work memory (valid until the next call). The result depends on the values, t_end, h and the step
 * suggestion only: a kind keeps nothing else between steps. */
FMU_INTERNAL const char *model_do_step(ModelWork *work, ModelValues *v, double t_end, double h, ModelStep *step);

#endif
