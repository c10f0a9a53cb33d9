/* The version-neutral core of our FMUs: one instance of a model (model.h), whatever FMI version wraps it.
 *
 * The core owns the instance's data, its evaluation caches, the live-instance registry, the logger, the
 * state machine's modes, value access through the value-reference table, FMU states and their
 * serialization, directional and adjoint derivatives, the co-simulation step and the model-exchange
 * evaluations. It knows nothing of FMI: fmi2_functions.c and fmi3_functions.c are thin adapters that map
 * each FMI function onto one core call with the function's name and the modes in which that FMI version
 * allows it (their per-function masks).
 *
 * Every refused call is logged through the instance's logger, puts the instance in MODE_ERROR and changes
 * nothing else; a co-simulation step the model cannot complete returns CORE_DISCARD and keeps the values of
 * the last communication point. */
#ifndef BALANCE_FMU_CORE_H
#define BALANCE_FMU_CORE_H

#include <stddef.h>

#include "model.h"

/* Numbered as fmi2Status and fmi3Status (OK 0, Warning 1, Discard 2, Error 3, Fatal 4). */
typedef enum { CORE_OK = 0, CORE_WARNING = 1, CORE_DISCARD = 2, CORE_ERROR = 3 } CoreStatus;

typedef enum { CORE_MODEL_EXCHANGE, CORE_CO_SIMULATION } CoreInterface;

/* The modes of the state machine; a function's mask is the union of the modes it is allowed in. */
enum {
    MODE_INSTANTIATED = 1 << 0,
    MODE_INIT = 1 << 1,
    MODE_EVENT = 1 << 2,
    MODE_CONTINUOUS = 1 << 3,
    MODE_STEP = 1 << 4,        /* FMI 2.0 stepComplete, FMI 3.0 Step Mode */
    MODE_STEP_FAILED = 1 << 5, /* after a discarded co-simulation step */
    MODE_TERMINATED = 1 << 6,
    MODE_ERROR = 1 << 7,
    MODES_ALL = (1 << 8) - 1,
    /* flags of a mask for the functions of one interface only */
    ONLY_ME = 1 << 16,
    ONLY_CS = 1 << 17
};

/* What the core calls back. `log` passes one formatted message on to the importer's logger, which the
 * adapter keeps in importer_logger (cast back to its own type) with its environment `env`. */
typedef struct CoreCallbacks CoreCallbacks;
typedef void (*CoreLogFn)(const CoreCallbacks *cb, const char *instance_name, CoreStatus status,
                          const char *category, const char *message);
struct CoreCallbacks {
    CoreLogFn log;
    void (*importer_logger)(void); /* NULL: no messages */
    void *env;
    AllocateFn allocate; /* calloc-like */
    ReleaseFn release;   /* free-like */
};

/* Format a message and pass it to cb's logger (for refusals before an instance exists). */
FMU_INTERNAL void core_log_to(const CoreCallbacks *cb, const char *name, CoreStatus status,
                              const char *category, const char *fmt, ...);

typedef struct {
    const char *name;        /* the instance name (copied) */
    const char *token;       /* the GUID / instantiation token the importer read from modelDescription.xml */
    CoreInterface interface;
    int logging_on;
    const char *function;    /* the instantiating FMI function, for messages */
    const char *const *mode_names; /* the FMI version's names of the modes, indexed by bit position */
} CoreSetup;

typedef struct Instance Instance;

/* A new instance, or NULL after logging the reason to cb->log. */
FMU_INTERNAL Instance *core_instantiate(const CoreSetup *setup, const CoreCallbacks *cb);
/* Frees inst and every FMU state it made; a pointer that is no live instance is ignored. */
FMU_INTERNAL void core_free(Instance *inst, const char *fn);

/* Nonzero (logged; the instance goes to MODE_ERROR) when fn may not be called on c: no live instance, a
 * mode outside mask, or a function of the other interface. c is never dereferenced unless it is live. */
FMU_INTERNAL int core_refuse(Instance *c, const char *fn, int mask);
FMU_INTERNAL CoreStatus core_fail(Instance *inst, const char *fmt, ...);
FMU_INTERNAL void core_log(Instance *inst, CoreStatus status, const char *category, const char *fmt, ...);
/* Nonzero (logged, MODE_ERROR) when p is NULL although n > 0 elements are expected. */
FMU_INTERNAL int core_null_argument(Instance *inst, const char *fn, const char *arg, const void *p, size_t n);

FMU_INTERNAL int core_mode(const Instance *inst);
FMU_INTERNAL void core_set_mode(Instance *inst, int mode);
FMU_INTERNAL CoreInterface core_interface(const Instance *inst);
FMU_INTERNAL double core_time(const Instance *inst);

/* lifecycle */
FMU_INTERNAL CoreStatus core_set_debug_logging(Instance *inst, const char *fn, int on, size_t n, const char *const categories[]);
FMU_INTERNAL CoreStatus core_setup_experiment(Instance *inst, const char *fn, int tolerance_defined,
                                              double tolerance, double start_time, int stop_time_defined,
                                              double stop_time);
/* evaluates the calculated parameters and the derivatives at the initial point */
FMU_INTERNAL CoreStatus core_exit_initialization(Instance *inst, const char *fn);
FMU_INTERNAL void core_reset(Instance *inst);

/* values, by value reference; a refused call writes nothing */
FMU_INTERNAL CoreStatus core_get_real(Instance *inst, const char *fn, const unsigned vr[], size_t n, double values[]);
FMU_INTERNAL CoreStatus core_set_real(Instance *inst, const char *fn, const unsigned vr[], size_t n, const double values[]);
FMU_INTERNAL CoreStatus core_get_integer(Instance *inst, const char *fn, const unsigned vr[], size_t n, int values[]);
FMU_INTERNAL CoreStatus core_set_integer(Instance *inst, const char *fn, const unsigned vr[], size_t n, const int values[]);
/* refuses any value reference: the model has no variable of the base type `type` */
FMU_INTERNAL CoreStatus core_no_variables(Instance *inst, const char *fn, const char *type, const unsigned vr[], size_t n);

/* FMU states: opaque pointers owned by the instance that made them */
FMU_INTERNAL CoreStatus core_get_state(Instance *inst, const char *fn, void **state);
FMU_INTERNAL CoreStatus core_set_state(Instance *inst, const char *fn, const void *state);
FMU_INTERNAL CoreStatus core_free_state(Instance *inst, const char *fn, void **state);
FMU_INTERNAL CoreStatus core_serialized_size(Instance *inst, const char *fn, const void *state, size_t *size);
FMU_INTERNAL CoreStatus core_serialize(Instance *inst, const char *fn, const void *state, unsigned char *bytes, size_t size);
FMU_INTERNAL CoreStatus core_deserialize(Instance *inst, const char *fn, const unsigned char *bytes, size_t size, void **state);

/* partial derivatives of the derivatives and algebraic variables (unknowns) by the states and inputs
 * (knowns): directional J*seed (n_unknowns values) or adjoint J^T*seed (n_knowns values) */
FMU_INTERNAL CoreStatus core_derivatives_product(Instance *inst, const char *fn, int adjoint,
                                                 const unsigned unknowns[], size_t n_unknowns,
                                                 const unsigned knowns[], size_t n_knowns, const double seed[],
                                                 size_t n_seed, double sensitivity[], size_t n_sensitivity);

/* co-simulation: one communication step of h from t (which must be the instance's time) */
FMU_INTERNAL CoreStatus core_do_step(Instance *inst, const char *fn, double t, double h);

/* model exchange */
FMU_INTERNAL CoreStatus core_set_time(Instance *inst, const char *fn, double time);
FMU_INTERNAL CoreStatus core_set_continuous_states(Instance *inst, const char *fn, const double x[], size_t nx);
FMU_INTERNAL CoreStatus core_get_derivatives(Instance *inst, const char *fn, double dx[], size_t nx);
FMU_INTERNAL CoreStatus core_get_continuous_states(Instance *inst, const char *fn, double x[], size_t nx);
FMU_INTERNAL CoreStatus core_get_nominals(Instance *inst, const char *fn, double nominals[], size_t nx);
FMU_INTERNAL CoreStatus core_get_event_indicators(Instance *inst, const char *fn, size_t ni);

#endif
