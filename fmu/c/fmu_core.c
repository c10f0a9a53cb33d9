/* The version-neutral FMU core (fmu_core.h). Compiled in one translation unit with the generated
 * model_info.h (sizes, value-reference table, start values), a model kind (ode_model.c) and one FMI
 * adapter.
 *
 * Process-wide state: exactly one, the registry of live instances (a small hash table and its lock). Every
 * function looks its instance up there before touching it, so a NULL, freed or foreign pointer is refused
 * without being dereferenced. The registry holds pointers only; no instance reads another one's data, so
 * instances cannot influence each other's results. FMU states are owned by the instance that created
 * them and kept in a per-instance list for the same reason. */
#include "fmu_core.h"

#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "model_info.h"

#if defined(_WIN32)
#define WIN32_LEAN_AND_MEAN
#include <windows.h>
typedef SRWLOCK RegistryLock;
#define REGISTRY_LOCK_INIT SRWLOCK_INIT
#define registry_lock_acquire(l) AcquireSRWLockExclusive(l)
#define registry_lock_release(l) ReleaseSRWLockExclusive(l)
#else
#include <pthread.h>
typedef pthread_mutex_t RegistryLock;
#define REGISTRY_LOCK_INIT PTHREAD_MUTEX_INITIALIZER
#define registry_lock_acquire(l) pthread_mutex_lock(l)
#define registry_lock_release(l) pthread_mutex_unlock(l)
#endif

#define STATE_MAGIC "BALFMUS2"
#define TOKEN_SIZE 64

/* Everything that defines the simulation state: what an FMU state saves and serializes. */
typedef struct {
    char magic[8];
    char token[TOKEN_SIZE];
    int mode;
    double time;
    double rtol;
    double h_next;
    double x[LEN(NX)];
    double xd[LEN(NXD)];
    double u[LEN(NU)];
    double p[LEN(NP)];
} ModelData;

/* An FMU state handed out by core_get_state/core_deserialize: a node of its instance's list. */
typedef struct SavedState {
    struct SavedState *next;
    ModelData d;
} SavedState;

struct Instance {
    ModelData d;
    struct Instance *next_live; /* the registry's link; read and written under the registry lock only */
    SavedState *states;         /* the FMU states this instance created and has not freed */
    CoreInterface interface;
    char *name;
    CoreCallbacks cb;
    const char *const *mode_names;
    int logging_on;
    int log_calls;
    double atol[LEN(NX)];
    double pc[LEN(NPC)];
    double z[LEN(NZ)];
    double xdot[LEN(NX)];
    double x_backup[LEN(NX)];
    double xd_backup[LEN(NXD)];
    double xd_initial[LEN(NXD)]; /* Initialization Mode: the discrete states initialization determines */
    int pc_valid, z_valid, xdot_valid, initial_valid;
    ModelWork *work;
};

/* ------------------------------------------------------------------------------------------------ */
/* the registry of live instances (the only process-wide state)                                      */

/* Live instances hashed by address into buckets of linked lists, so that a lookup stays a few
 * comparisons however many instances a process holds. */
#define REGISTRY_BITS 8
static RegistryLock registry_lock = REGISTRY_LOCK_INIT;
static Instance *registry[1 << REGISTRY_BITS];

static Instance **registry_bucket(const void *c) {
    /* Fibonacci hashing of the address; the low bits are alignment and carry no information */
    const uint64_t h = ((uint64_t)(uintptr_t)c >> 4) * UINT64_C(0x9E3779B97F4A7C15);
    return &registry[h >> (64 - REGISTRY_BITS)];
}

static void registry_add(Instance *inst) {
    registry_lock_acquire(&registry_lock);
    Instance **bucket = registry_bucket(inst);
    inst->next_live = *bucket;
    *bucket = inst;
    registry_lock_release(&registry_lock);
}

/* The hot path: each thread remembers the pointers it found live, tagged with the registry's generation,
 * which every removal advances (under the lock, before the instance is released). A remembered pointer
 * of the current generation is live without taking the lock: nothing was freed since it was looked up. A
 * pointer freed since then meets a newer generation and is looked up under the lock, and not found. (A
 * free racing with a call on the same instance is the importer's error, with or without the cache.) Where
 * the compiler offers no thread-local storage and atomics, every lookup takes the lock. */
#if defined(__GNUC__)
#define REGISTRY_CACHE 1
#define REGISTRY_CACHE_BITS 6
static unsigned long registry_generation; /* written under the lock, read atomically */
static __thread const void *registry_cache[1 << REGISTRY_CACHE_BITS];
static __thread unsigned long registry_cache_generation;

static const void **registry_cache_slot(const void *c) {
    const uint64_t h = ((uint64_t)(uintptr_t)c >> 4) * UINT64_C(0x9E3779B97F4A7C15);
    return &registry_cache[h >> (64 - REGISTRY_CACHE_BITS)];
}
#else
#define REGISTRY_CACHE 0
#endif

/* 1 when c is a live instance. Only pointer values are compared: c itself is never dereferenced. */
static int registry_contains(const void *c) {
#if REGISTRY_CACHE
    const unsigned long generation = __atomic_load_n(&registry_generation, __ATOMIC_ACQUIRE);
    if (c != NULL && registry_cache_generation == generation && *registry_cache_slot(c) == c) return 1;
#endif
    int found = 0;
    registry_lock_acquire(&registry_lock);
    for (const Instance *i = *registry_bucket(c); i != NULL && !found; i = i->next_live) found = (const void *)i == c;
#if REGISTRY_CACHE
    if (found) {
        const unsigned long now = registry_generation; /* the lock holds off removals */
        if (registry_cache_generation != now) {
            memset((void *)registry_cache, 0, sizeof registry_cache);
            registry_cache_generation = now;
        }
        *registry_cache_slot(c) = c;
    }
#endif
    registry_lock_release(&registry_lock);
    return found;
}

/* Unlink c when it is live; 1 when it was. Check and removal are one step, so only one free can win. */
static int registry_remove(const void *c) {
    int found = 0;
    registry_lock_acquire(&registry_lock);
    for (Instance **link = registry_bucket(c); *link != NULL; link = &(*link)->next_live)
        if ((const void *)*link == c) {
            *link = (*link)->next_live;
            found = 1;
            break;
        }
#if REGISTRY_CACHE
    /* every thread's remembered pointers become stale before the instance can be released */
    if (found) __atomic_store_n(&registry_generation, registry_generation + 1, __ATOMIC_RELEASE);
#endif
    registry_lock_release(&registry_lock);
    return found;
}

/* ------------------------------------------------------------------------------------------------ */
/* the logger: every message of the FMU is formatted here, once                                      */

static void vlog_to(const CoreCallbacks *cb, const char *name, CoreStatus status, const char *category,
                    const char *fmt, va_list args) {
    if (cb->importer_logger == NULL) return;
    char message[1024];
    vsnprintf(message, sizeof message, fmt, args);
    cb->log(cb, name, status, category, message);
}

void core_log_to(const CoreCallbacks *cb, const char *name, CoreStatus status, const char *category,
                 const char *fmt, ...) {
    va_list args;
    va_start(args, fmt);
    vlog_to(cb, name, status, category, fmt, args);
    va_end(args);
}

void core_log(Instance *inst, CoreStatus status, const char *category, const char *fmt, ...) {
    if (status == CORE_OK && !inst->log_calls) return;
    va_list args;
    va_start(args, fmt);
    vlog_to(&inst->cb, inst->name, status, category, fmt, args);
    va_end(args);
}

CoreStatus core_fail(Instance *inst, const char *fmt, ...) {
    va_list args;
    va_start(args, fmt);
    vlog_to(&inst->cb, inst->name, CORE_ERROR, "logStatusError", fmt, args);
    va_end(args);
    inst->d.mode = MODE_ERROR;
    return CORE_ERROR;
}

/* ------------------------------------------------------------------------------------------------ */
/* checks                                                                                            */

static const char *mode_name(const Instance *inst, int mode) {
    for (int bit = 0; bit < 8; bit++)
        if (mode == 1 << bit) return inst->mode_names[bit];
    return "an unknown mode";
}

static const char *interface_name(CoreInterface interface) {
    return interface == CORE_MODEL_EXCHANGE ? "model-exchange" : "co-simulation";
}

int core_refuse(Instance *inst, const char *fn, int mask) {
    if (!registry_contains(inst)) return 1;
    const int wrong_interface = ((mask & ONLY_ME) && inst->interface != CORE_MODEL_EXCHANGE) ||
                                ((mask & ONLY_CS) && inst->interface != CORE_CO_SIMULATION);
    if (wrong_interface || !(inst->d.mode & mask)) {
        char reason[256];
        if (wrong_interface)
            snprintf(reason, sizeof reason, "%s is not a function of a %s instance", fn,
                     interface_name(inst->interface));
        else
            snprintf(reason, sizeof reason, "%s is not allowed in %s", fn, mode_name(inst, inst->d.mode));
        core_fail(inst, "%s", reason);
        return 1;
    }
    core_log(inst, CORE_OK, "logCalls", "%s", fn);
    return 0;
}

int core_null_argument(Instance *inst, const char *fn, const char *arg, const void *p, size_t n) {
    if (n > 0 && p == NULL) {
        core_fail(inst, "%s: argument %s is NULL", fn, arg);
        return 1;
    }
    return 0;
}

int core_mode(const Instance *inst) { return inst->d.mode; }
void core_set_mode(Instance *inst, int mode) { inst->d.mode = mode; }
CoreInterface core_interface(const Instance *inst) { return inst->interface; }
double core_time(const Instance *inst) { return inst->d.time; }

/* ------------------------------------------------------------------------------------------------ */
/* model evaluation, cached until a value it depends on changes                                      */

static void invalidate(Instance *inst) { inst->z_valid = inst->xdot_valid = inst->initial_valid = 0; }

/* The values the model sees. In Initialization Mode the discrete states are those that initialization
 * determines from the start values, inputs and parameters (update_initial), so that what an importer reads
 * then is the initial point; d.xd keeps the start values until initialization ends. */
static ModelValues values_of(Instance *inst) {
    double *xd = inst->d.mode == MODE_INIT ? inst->xd_initial : inst->d.xd;
    ModelValues v = {inst->d.time, inst->d.x, xd, inst->d.u, inst->d.p, inst->pc};
    return v;
}

/* Index of the first non-finite value, or -1. */
static int first_non_finite(const double *v, int n) {
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i])) return i;
    return -1;
}

/* The name of the row of VARIABLES of the given kind and index (for messages). */
static const char *name_of(VariableKind kind, int index) {
    for (int r = 0; r < N_VARIABLES; r++)
        if (VARIABLES[r].kind == kind && VARIABLES[r].index == index) return VARIABLES[r].name;
    return "?";
}

/* fn names the FMI function that needed the values, for the message. */
static CoreStatus update_calculated(Instance *inst, const char *fn) {
    if (inst->pc_valid) return CORE_OK;
    const int rc = model_calculated_parameters(inst->work, inst->d.p, inst->pc);
    const int bad = rc != 0 ? 0 : first_non_finite(inst->pc, NPC);
    if (rc != 0 || bad >= 0)
        return core_fail(inst, "%s: the calculated parameter '%s' is not finite; check the parameter values", fn,
                         name_of(KIND_CALCULATED, bad));
    inst->pc_valid = 1;
    return CORE_OK;
}

/* In Initialization Mode: the initial discrete states from the start values (model_initialize). */
static CoreStatus update_initial(Instance *inst, const char *fn) {
    if (inst->d.mode != MODE_INIT || inst->initial_valid) return CORE_OK;
    memcpy(inst->xd_initial, inst->d.xd, sizeof inst->xd_initial);
    ModelValues v = values_of(inst);
    const char *failure = model_initialize(inst->work, &v);
    const int bad = failure != NULL ? 0 : first_non_finite(inst->xd_initial, NXD);
    if (failure != NULL || bad >= 0)
        return core_fail(inst, "%s: the initial state cannot be computed (%s); check the parameters and inputs", fn,
                         failure != NULL ? failure : name_of(KIND_DISCRETE_STATE, bad));
    inst->initial_valid = 1;
    return CORE_OK;
}

static CoreStatus update_derivatives(Instance *inst, const char *fn) {
    if (update_initial(inst, fn) != CORE_OK) return CORE_ERROR;
    if (inst->xdot_valid) return CORE_OK;
    const ModelValues v = values_of(inst);
    const int rc = model_derivatives(inst->work, &v, inst->xdot);
    const int bad = rc != 0 ? 0 : first_non_finite(inst->xdot, NX);
    if (rc != 0 || bad >= 0)
        return core_fail(inst, "%s: '%s' is not finite at t = %.17g; check the parameters, states and inputs", fn,
                         name_of(KIND_DERIVATIVE, bad), inst->d.time);
    inst->xdot_valid = 1;
    return CORE_OK;
}

static CoreStatus update_algebraics(Instance *inst, const char *fn) {
    if (update_initial(inst, fn) != CORE_OK) return CORE_ERROR;
    if (inst->z_valid) return CORE_OK;
    const ModelValues v = values_of(inst);
    const int rc = model_algebraics(inst->work, &v, inst->z);
    const int bad = rc != 0 ? 0 : first_non_finite(inst->z, NZ);
    if (rc != 0 || bad >= 0)
        return core_fail(inst, "%s: '%s' is not finite at t = %.17g; check the parameters, states and inputs", fn,
                         name_of(KIND_ALGEBRAIC, bad), inst->d.time);
    inst->z_valid = 1;
    return CORE_OK;
}

static void set_start_values(Instance *inst) {
    ModelData *d = &inst->d;
    d->time = 0.0;
    d->rtol = DEFAULT_TOLERANCE;
    d->h_next = 0.0;
    for (int i = 0; i < NX; i++) d->x[i] = X_START[i];
    for (int i = 0; i < NXD; i++) d->xd[i] = XD_START[i];
    for (int i = 0; i < NU; i++) d->u[i] = U_START[i];
    for (int i = 0; i < NP; i++) d->p[i] = P_START[i];
    inst->pc_valid = 0;
    invalidate(inst);
}

static void update_tolerances(Instance *inst) {
    for (int i = 0; i < NX; i++) inst->atol[i] = inst->d.rtol * X_NOMINAL[i];
}

/* ------------------------------------------------------------------------------------------------ */
/* instance lifecycle                                                                                */

static void release_instance(Instance *inst) {
    ReleaseFn release = inst->cb.release;
    while (inst->states != NULL) {
        SavedState *next = inst->states->next;
        release(inst->states);
        inst->states = next;
    }
    if (inst->work != NULL) model_work_free(inst->work, release);
    if (inst->name != NULL) release(inst->name);
    release(inst);
}

Instance *core_instantiate(const CoreSetup *setup, const CoreCallbacks *cb) {
    const char *name = setup->name ? setup->name : "";
    const char *fn = setup->function;
    if (setup->token == NULL || strcmp(setup->token, MODEL_GUID) != 0) {
        core_log_to(cb, name, CORE_ERROR, "logStatusError", "%s: GUID %s does not match this FMU's GUID %s", fn,
               setup->token ? setup->token : "(null)", MODEL_GUID);
        return NULL;
    }
    if (!HAS_MODEL_EXCHANGE && setup->interface == CORE_MODEL_EXCHANGE) {
        core_log_to(cb, name, CORE_ERROR, "logStatusError", "%s: this FMU has no model-exchange interface "
                    "(it is for co-simulation only)", fn);
        return NULL;
    }
    Instance *inst = cb->allocate(1, sizeof(Instance));
    if (inst == NULL) {
        core_log_to(cb, name, CORE_ERROR, "logStatusError", "%s: out of memory", fn);
        return NULL;
    }
    memset(inst, 0, sizeof *inst);
    inst->cb = *cb;
    inst->name = cb->allocate(strlen(name) + 1, 1);
    inst->work = model_work_new(cb->allocate, cb->release);
    if (inst->name == NULL || inst->work == NULL) {
        release_instance(inst);
        core_log_to(cb, name, CORE_ERROR, "logStatusError", "%s: out of memory", fn);
        return NULL;
    }
    strcpy(inst->name, name);
    inst->interface = setup->interface;
    inst->mode_names = setup->mode_names;
    inst->logging_on = setup->logging_on ? 1 : 0;
    memcpy(inst->d.magic, STATE_MAGIC, 8);
    strncpy(inst->d.token, MODEL_GUID, TOKEN_SIZE - 1);
    inst->d.mode = MODE_INSTANTIATED;
    set_start_values(inst);
    update_tolerances(inst);
    registry_add(inst);
    return inst;
}

void core_free(Instance *inst, const char *fn) {
    if (!registry_remove(inst)) return; /* NULL, already freed or foreign: nothing to free */
    core_log(inst, CORE_OK, "logCalls", "%s", fn);
    release_instance(inst); /* freeing an instance frees everything it allocated, FMU states included */
}

CoreStatus core_set_debug_logging(Instance *inst, const char *fn, int on, size_t n, const char *const categories[]) {
    if (core_null_argument(inst, fn, "categories", categories, n)) return CORE_ERROR;
    int calls = 0;
    for (size_t i = 0; i < n; i++) {
        const char *cat = categories[i];
        if (cat == NULL) return core_fail(inst, "%s: category %zu is NULL", fn, i);
        if (strcmp(cat, "logCalls") == 0)
            calls = 1;
        else if (strcmp(cat, "logStatusError") != 0 && strcmp(cat, "logStatusDiscard") != 0)
            return core_fail(inst, "%s: unknown log category '%s' (expected logStatusError, logStatusDiscard or "
                                   "logCalls)", fn, cat);
    }
    inst->logging_on = on ? 1 : 0;
    /* no categories means all of them */
    inst->log_calls = inst->logging_on && (calls || n == 0);
    return CORE_OK;
}

CoreStatus core_setup_experiment(Instance *inst, const char *fn, int tolerance_defined, double tolerance,
                                 double start_time, int stop_time_defined, double stop_time) {
    if (!isfinite(start_time)) return core_fail(inst, "%s: startTime %g is not finite", fn, start_time);
    if (stop_time_defined && !(stop_time >= start_time))
        return core_fail(inst, "%s: stopTime %g is before startTime %g", fn, stop_time, start_time);
    if (tolerance_defined && !(tolerance > 0.0 && tolerance < 1.0))
        return core_fail(inst, "%s: tolerance %g is outside (0, 1)", fn, tolerance);
    if (tolerance_defined) inst->d.rtol = tolerance;
    inst->d.time = start_time;
    update_tolerances(inst);
    invalidate(inst);
    return CORE_OK;
}

CoreStatus core_exit_initialization(Instance *inst, const char *fn) {
    if (update_calculated(inst, fn) != CORE_OK || update_initial(inst, fn) != CORE_OK) return CORE_ERROR;
    /* the initial states become the states; they stay valid as xd_initial until the adapter leaves the mode */
    memcpy(inst->d.xd, inst->xd_initial, sizeof inst->d.xd);
    inst->z_valid = inst->xdot_valid = 0;
    return update_derivatives(inst, fn);
}

void core_reset(Instance *inst) {
    inst->d.mode = MODE_INSTANTIATED;
    set_start_values(inst);
    update_tolerances(inst);
}

/* ------------------------------------------------------------------------------------------------ */
/* getting and setting values through the value-reference table                                      */

/* The row of value reference r, or NULL (logged) when there is none or it is not of the base type. */
static const ModelVariable *row_of(Instance *inst, const char *fn, unsigned r, VariableType type) {
    if (r >= N_VARIABLES) {
        core_fail(inst, "%s: unknown value reference %u (this FMU has %d)", fn, r, N_VARIABLES);
        return NULL;
    }
    const ModelVariable *v = &VARIABLES[r];
    if (v->type != type) {
        core_fail(inst, "%s: '%s' (value reference %u) is %s variable", fn, v->name, r,
                  v->type == TYPE_REAL ? "a Real (Float64)" : "an Integer (Int32)");
        return NULL;
    }
    return v;
}

/* The value of a row, evaluating what it needs; CORE_ERROR (logged) when the evaluation fails. */
static CoreStatus value_of(Instance *inst, const char *fn, const ModelVariable *v, double *value) {
    switch (v->kind) {
    case KIND_STATE: *value = inst->d.x[v->index]; return CORE_OK;
    case KIND_DISCRETE_STATE:
        if (update_calculated(inst, fn) != CORE_OK || update_initial(inst, fn) != CORE_OK) return CORE_ERROR;
        *value = values_of(inst).xd[v->index];
        return CORE_OK;
    case KIND_INPUT: *value = inst->d.u[v->index]; return CORE_OK;
    case KIND_PARAMETER: *value = inst->d.p[v->index]; return CORE_OK;
    case KIND_TIME: *value = inst->d.time; return CORE_OK;
    case KIND_DERIVATIVE:
        if (update_calculated(inst, fn) != CORE_OK || update_derivatives(inst, fn) != CORE_OK) return CORE_ERROR;
        *value = inst->xdot[v->index];
        return CORE_OK;
    case KIND_CALCULATED:
        if (update_calculated(inst, fn) != CORE_OK) return CORE_ERROR;
        *value = inst->pc[v->index];
        return CORE_OK;
    case KIND_ALGEBRAIC:
        if (update_calculated(inst, fn) != CORE_OK || update_algebraics(inst, fn) != CORE_OK) return CORE_ERROR;
        *value = inst->z[v->index];
        return CORE_OK;
    }
    return core_fail(inst, "%s: '%s' has no value", fn, v->name);
}

CoreStatus core_get_real(Instance *inst, const char *fn, const unsigned vr[], size_t n, double values[]) {
    if (core_null_argument(inst, fn, "vr", vr, n) || core_null_argument(inst, fn, "value", values, n))
        return CORE_ERROR;
    for (size_t i = 0; i < n; i++) {
        const ModelVariable *v = row_of(inst, fn, vr[i], TYPE_REAL);
        if (v == NULL || value_of(inst, fn, v, &values[i]) != CORE_OK) return CORE_ERROR;
    }
    return CORE_OK;
}

CoreStatus core_get_integer(Instance *inst, const char *fn, const unsigned vr[], size_t n, int values[]) {
    if (core_null_argument(inst, fn, "vr", vr, n) || core_null_argument(inst, fn, "value", values, n))
        return CORE_ERROR;
    for (size_t i = 0; i < n; i++) {
        const ModelVariable *v = row_of(inst, fn, vr[i], TYPE_INTEGER);
        double value;
        if (v == NULL || value_of(inst, fn, v, &value) != CORE_OK) return CORE_ERROR;
        values[i] = (int)value;
    }
    return CORE_OK;
}

/* CORE_OK when `value` may be written into row v in the current mode, else CORE_ERROR (logged). */
static CoreStatus check_settable(Instance *inst, const char *fn, const ModelVariable *v, double value) {
    const int before_init_done = (inst->d.mode & (MODE_INSTANTIATED | MODE_INIT)) != 0;
    const VariableKind kind = v->kind;
    if (kind != KIND_INPUT && kind != KIND_STATE && kind != KIND_DISCRETE_STATE && kind != KIND_PARAMETER)
        return core_fail(inst, "%s: '%s' is computed by the FMU and cannot be set", fn, v->name);
    if (!isfinite(value)) return core_fail(inst, "%s: value %g for '%s' is not finite", fn, value, v->name);
    if ((kind == KIND_STATE || kind == KIND_DISCRETE_STATE) && !before_init_done)
        return core_fail(inst, "%s: the start value of state '%s' can only be set before initialization ends "
                               "(use the model-exchange function for continuous states)", fn, v->name);
    if (kind == KIND_PARAMETER && !before_init_done)
        return core_fail(inst, "%s: parameter '%s' has variability fixed and can only be set before initialization "
                               "ends", fn, v->name);
    if (kind == KIND_PARAMETER && !(value >= v->min && value <= v->max))
        return core_fail(inst, "%s: parameter '%s' = %.17g is outside its range [%g, %g]", fn, v->name, value, v->min,
                         v->max);
    return CORE_OK;
}

static void store(Instance *inst, const ModelVariable *v, double value) {
    switch (v->kind) {
    case KIND_STATE: inst->d.x[v->index] = value; break;
    case KIND_DISCRETE_STATE: inst->d.xd[v->index] = value; break;
    case KIND_INPUT: inst->d.u[v->index] = value; break;
    case KIND_PARAMETER:
        inst->d.p[v->index] = value;
        inst->pc_valid = 0;
        break;
    default: break;
    }
}

CoreStatus core_set_real(Instance *inst, const char *fn, const unsigned vr[], size_t n, const double values[]) {
    if (core_null_argument(inst, fn, "vr", vr, n) || core_null_argument(inst, fn, "value", values, n))
        return CORE_ERROR;
    /* validate everything first, so that a rejected call changes nothing */
    for (size_t i = 0; i < n; i++) {
        const ModelVariable *v = row_of(inst, fn, vr[i], TYPE_REAL);
        if (v == NULL || check_settable(inst, fn, v, values[i]) != CORE_OK) return CORE_ERROR;
    }
    for (size_t i = 0; i < n; i++) store(inst, &VARIABLES[vr[i]], values[i]);
    if (n > 0) invalidate(inst);
    return CORE_OK;
}

CoreStatus core_set_integer(Instance *inst, const char *fn, const unsigned vr[], size_t n, const int values[]) {
    if (core_null_argument(inst, fn, "vr", vr, n) || core_null_argument(inst, fn, "value", values, n))
        return CORE_ERROR;
    for (size_t i = 0; i < n; i++) {
        const ModelVariable *v = row_of(inst, fn, vr[i], TYPE_INTEGER);
        if (v == NULL || check_settable(inst, fn, v, (double)values[i]) != CORE_OK) return CORE_ERROR;
    }
    for (size_t i = 0; i < n; i++) store(inst, &VARIABLES[vr[i]], (double)values[i]);
    if (n > 0) invalidate(inst);
    return CORE_OK;
}

CoreStatus core_no_variables(Instance *inst, const char *fn, const char *type, const unsigned vr[], size_t n) {
    if (n == 0) return CORE_OK;
    if (core_null_argument(inst, fn, "vr", vr, n)) return CORE_ERROR;
    if (vr[0] < N_VARIABLES)
        return core_fail(inst, "%s: '%s' (value reference %u) is not a%s %s variable; this FMU has none", fn,
                         VARIABLES[vr[0]].name, vr[0], strchr("AEIOU", type[0]) ? "n" : "", type);
    return core_fail(inst, "%s: unknown value reference %u (this FMU has %d)", fn, vr[0], N_VARIABLES);
}

/* ------------------------------------------------------------------------------------------------ */
/* FMU states                                                                                        */

/* The modes an instance of each interface can be in: a restored state must not move an instance into the
 * other interface's state machine. */
#define MODES_ME (MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_CONTINUOUS | MODE_TERMINATED | MODE_ERROR)
#define MODES_CS (MODE_INSTANTIATED | MODE_INIT | MODE_STEP | MODE_STEP_FAILED | MODE_TERMINATED | MODE_ERROR)

/* CORE_ERROR (logged) for a state that cannot be restored into inst. Serialized bytes may come from any
 * file, so everything the integrator and the model rely on is checked, as setting the values would. */
static CoreStatus check_state(Instance *inst, const char *fn, const ModelData *s) {
    const int modes = inst->interface == CORE_MODEL_EXCHANGE ? MODES_ME : MODES_CS;
    if (memcmp(s->magic, STATE_MAGIC, 8) != 0)
        return core_fail(inst, "%s: the bytes are not a serialized state of this FMU", fn);
    if (strncmp(s->token, MODEL_GUID, TOKEN_SIZE) != 0)
        return core_fail(inst, "%s: the state was saved by an FMU with another GUID (this one is %s)", fn, MODEL_GUID);
    if (!(s->mode > 0 && (s->mode & (s->mode - 1)) == 0 && (s->mode & modes)))
        return core_fail(inst, "%s: the state's mode %d is not one of a %s instance", fn, s->mode,
                         interface_name(inst->interface));
    if (!isfinite(s->time) || !(s->rtol > 0.0 && s->rtol < 1.0) || !(s->h_next >= 0.0 && isfinite(s->h_next)))
        return core_fail(inst, "%s: the state's time %g, tolerance %g or step %g is invalid", fn, s->time, s->rtol,
                         s->h_next);
    for (int r = 0; r < N_VARIABLES; r++) {
        const ModelVariable *v = &VARIABLES[r];
        double value;
        switch (v->kind) {
        case KIND_STATE: value = s->x[v->index]; break;
        case KIND_DISCRETE_STATE: value = s->xd[v->index]; break;
        case KIND_INPUT: value = s->u[v->index]; break;
        case KIND_PARAMETER:
            if (!(s->p[v->index] >= v->min && s->p[v->index] <= v->max)) /* also refuses NaN */
                return core_fail(inst, "%s: the state's parameter '%s' = %.17g is outside its range [%g, %g]", fn,
                                 v->name, s->p[v->index], v->min, v->max);
            continue;
        default: continue;
        }
        if (!isfinite(value)) return core_fail(inst, "%s: the state's '%s' = %g is not finite", fn, v->name, value);
    }
    return CORE_OK;
}

/* The node of inst's list that `state` points to, or NULL. Only pointer values are compared. */
static SavedState *owned_state(const Instance *inst, const void *state) {
    for (SavedState *s = inst->states; s != NULL; s = s->next)
        if ((const void *)s == state) return s;
    return NULL;
}

/* The state to write into: a new one when current is NULL, else one of inst's (NULL and logged if not). */
static SavedState *target_state(Instance *inst, const char *fn, void *current) {
    if (current != NULL) {
        SavedState *s = owned_state(inst, current);
        if (s == NULL)
            core_fail(inst, "%s: *FMUstate %p is not a state of this instance (pass NULL for a new one)", fn, current);
        return s;
    }
    SavedState *s = inst->cb.allocate(1, sizeof *s);
    if (s == NULL) {
        core_fail(inst, "%s: out of memory", fn);
        return NULL;
    }
    s->next = inst->states;
    inst->states = s;
    return s;
}

/* inst's state `state`, or NULL (and logged) when it is none of them: freed, foreign or NULL. */
static SavedState *existing_state(Instance *inst, const char *fn, const void *state) {
    SavedState *s = owned_state(inst, state);
    if (s == NULL)
        core_fail(inst, "%s: FMUstate %p is not a state of this instance (states are per instance; serialize "
                        "one to move it to another instance)", fn, state);
    return s;
}

CoreStatus core_get_state(Instance *inst, const char *fn, void **state) {
    if (core_null_argument(inst, fn, "FMUstate", state, 1)) return CORE_ERROR;
    SavedState *saved = target_state(inst, fn, *state);
    if (saved == NULL) return CORE_ERROR;
    memcpy(&saved->d, &inst->d, sizeof saved->d);
    *state = saved;
    return CORE_OK;
}

CoreStatus core_set_state(Instance *inst, const char *fn, const void *state) {
    const SavedState *saved = existing_state(inst, fn, state);
    if (saved == NULL || check_state(inst, fn, &saved->d) != CORE_OK) return CORE_ERROR;
    memcpy(&inst->d, &saved->d, sizeof(ModelData));
    inst->pc_valid = 0;
    invalidate(inst);
    update_tolerances(inst);
    return CORE_OK;
}

CoreStatus core_free_state(Instance *inst, const char *fn, void **state) {
    if (state == NULL || *state == NULL) return CORE_OK;
    if (existing_state(inst, fn, *state) == NULL) return CORE_ERROR;
    for (SavedState **link = &inst->states; *link != NULL; link = &(*link)->next)
        if ((void *)*link == *state) {
            SavedState *gone = *link;
            *link = gone->next;
            inst->cb.release(gone);
            break;
        }
    *state = NULL;
    return CORE_OK;
}

CoreStatus core_serialized_size(Instance *inst, const char *fn, const void *state, size_t *size) {
    if (core_null_argument(inst, fn, "size", size, 1)) return CORE_ERROR;
    if (existing_state(inst, fn, state) == NULL) return CORE_ERROR;
    *size = sizeof(ModelData);
    return CORE_OK;
}

CoreStatus core_serialize(Instance *inst, const char *fn, const void *state, unsigned char *bytes, size_t size) {
    if (core_null_argument(inst, fn, "serializedState", bytes, 1)) return CORE_ERROR;
    const SavedState *saved = existing_state(inst, fn, state);
    if (saved == NULL) return CORE_ERROR;
    if (size != sizeof(ModelData))
        return core_fail(inst, "%s: buffer size %zu, expected %zu", fn, size, sizeof(ModelData));
    memcpy(bytes, &saved->d, sizeof(ModelData));
    return CORE_OK;
}

CoreStatus core_deserialize(Instance *inst, const char *fn, const unsigned char *bytes, size_t size, void **state) {
    if (core_null_argument(inst, fn, "serializedState", bytes, 1) || core_null_argument(inst, fn, "FMUstate", state, 1))
        return CORE_ERROR;
    if (size != sizeof(ModelData)) return core_fail(inst, "%s: %zu bytes, expected %zu", fn, size, sizeof(ModelData));
    ModelData candidate;
    memcpy(&candidate, bytes, sizeof candidate);
    if (check_state(inst, fn, &candidate) != CORE_OK) return CORE_ERROR;
    SavedState *saved = target_state(inst, fn, *state);
    if (saved == NULL) return CORE_ERROR;
    memcpy(&saved->d, &candidate, sizeof candidate);
    *state = saved;
    return CORE_OK;
}

/* ------------------------------------------------------------------------------------------------ */
/* partial derivatives from the generated Jacobian d(xdot, z)/d(x, u)                                */

enum { JAC_ROWS = NX + NZ, JAC_COLS = NX + NU };

/* Row of the full Jacobian for an unknown (a derivative or an algebraic variable), or -1. */
static int jacobian_row(unsigned r) {
    if (r >= N_VARIABLES) return -1;
    const ModelVariable *v = &VARIABLES[r];
    if (v->kind == KIND_DERIVATIVE) return v->index;
    if (v->kind == KIND_ALGEBRAIC) return NX + v->index;
    return -1;
}

/* Column of the full Jacobian for a known (a continuous state or an input), or -1. */
static int jacobian_column(unsigned r) {
    if (r >= N_VARIABLES) return -1;
    const ModelVariable *v = &VARIABLES[r];
    if (v->kind == KIND_STATE) return v->index;
    if (v->kind == KIND_INPUT) return NX + v->index;
    return -1;
}

CoreStatus core_derivatives_product(Instance *inst, const char *fn, int adjoint, const unsigned unknowns[],
                                    size_t n_unknowns, const unsigned knowns[], size_t n_knowns,
                                    const double seed[], size_t n_seed, double sensitivity[], size_t n_sensitivity) {
    const size_t n_in = adjoint ? n_unknowns : n_knowns, n_out = adjoint ? n_knowns : n_unknowns;
    if (core_null_argument(inst, fn, "unknowns", unknowns, n_unknowns) ||
        core_null_argument(inst, fn, "knowns", knowns, n_knowns) || core_null_argument(inst, fn, "seed", seed, n_in) ||
        core_null_argument(inst, fn, "sensitivity", sensitivity, n_out))
        return CORE_ERROR;
    if (n_seed != n_in || n_sensitivity != n_out)
        return core_fail(inst, "%s: %zu seed and %zu sensitivity values given, expected %zu and %zu", fn, n_seed,
                         n_sensitivity, n_in, n_out);
    /* validate every reference first, so that a refused call writes nothing */
    for (size_t i = 0; i < n_unknowns; i++)
        if (jacobian_row(unknowns[i]) < 0)
            return core_fail(inst, "%s: unknown %u is not a state derivative or an algebraic variable", fn, unknowns[i]);
    for (size_t j = 0; j < n_knowns; j++)
        if (jacobian_column(knowns[j]) < 0)
            return core_fail(inst, "%s: known %u is not a state or an input", fn, knowns[j]);
    for (size_t k = 0; k < n_in; k++)
        if (!isfinite(seed[k])) return core_fail(inst, "%s: seed[%zu] = %g is not finite", fn, k, seed[k]);
    if (update_calculated(inst, fn) != CORE_OK || update_initial(inst, fn) != CORE_OK) return CORE_ERROR;
    double jac[LEN(JAC_ROWS * JAC_COLS)];
    const ModelValues v = values_of(inst);
    if (model_full_jacobian(inst->work, &v, jac) != 0 || first_non_finite(jac, JAC_ROWS * JAC_COLS) >= 0)
        return core_fail(inst, "%s: the Jacobian is not finite at t = %.17g", fn, inst->d.time);
    for (size_t o = 0; o < n_out; o++) {
        double sum = 0.0;
        for (size_t k = 0; k < n_in; k++) {
            const size_t i = adjoint ? k : o, j = adjoint ? o : k; /* unknown i, known j */
            sum += jac[jacobian_column(knowns[j]) * JAC_ROWS + jacobian_row(unknowns[i])] * seed[k];
        }
        sensitivity[o] = sum;
    }
    return CORE_OK;
}

/* ------------------------------------------------------------------------------------------------ */
/* co-simulation                                                                                     */

CoreStatus core_do_step(Instance *inst, const char *fn, double t, double h) {
    if (!isfinite(t) || !isfinite(h))
        return core_fail(inst, "%s: communication point %g and step %g must be finite", fn, t, h);
    if (!(h > 0.0)) return core_fail(inst, "%s: communicationStepSize %g must be > 0", fn, h);
    if (!isfinite(t + h))
        return core_fail(inst, "%s: a step of %g from t = %.17g leaves the finite doubles", fn, h, t);
    if (fabs(t - inst->d.time) > 1e-9 * fmax(1.0, fabs(t)))
        return core_fail(inst, "%s: communication point %.17g does not match the FMU's time %.17g", fn, t,
                         inst->d.time);
    if (!(t + h > t)) {
        /* t + h == t in double precision: the end of the step is its start, so the FMU's state there is its
         * state now. Taken as a no-op that succeeds (docs/fmu.md), so that a master's rounding residue does
         * not end the run; nothing is integrated and the time stays t. */
        core_log(inst, CORE_OK, "logCalls",
                 "%s: a step of %g from t = %.17g does not advance time in double precision: taken as a no-op", fn,
                 h, t);
        return CORE_OK;
    }
    if (update_calculated(inst, fn) != CORE_OK) return CORE_ERROR;
    memcpy(inst->x_backup, inst->d.x, sizeof inst->x_backup);
    memcpy(inst->xd_backup, inst->d.xd, sizeof inst->xd_backup);
    ModelValues v = values_of(inst);
    ModelStep step = {inst->d.rtol, inst->atol, inst->d.h_next, inst->xdot, inst->z, 0, inst->d.time, 0};
    const char *failure = model_do_step(inst->work, &v, t + h, h, &step);
    invalidate(inst);
    if (failure != NULL) {
        memcpy(inst->d.x, inst->x_backup, sizeof inst->x_backup);
        memcpy(inst->d.xd, inst->xd_backup, sizeof inst->xd_backup);
        core_log(inst, CORE_DISCARD, "logStatusDiscard",
                 "%s: the step from t = %.17g to %.17g failed at t = %.17g after %ld internal steps: %s; "
                 "the FMU stays at t = %.17g",
                 fn, t, t + h, step.failed_at, step.internal_steps, failure, inst->d.time);
        inst->d.mode = MODE_STEP_FAILED;
        return CORE_DISCARD;
    }
    inst->d.time = v.time;
    inst->d.h_next = step.h_next;
    /* what the kind evaluated at the end point is what the importer reads next */
    inst->xdot_valid = inst->z_valid = step.end_values;
    return CORE_OK;
}

/* ------------------------------------------------------------------------------------------------ */
/* model exchange                                                                                    */

CoreStatus core_set_time(Instance *inst, const char *fn, double time) {
    if (!isfinite(time)) return core_fail(inst, "%s: time %g is not finite", fn, time);
    inst->d.time = time;
    invalidate(inst);
    return CORE_OK;
}

static int wrong_count(Instance *inst, const char *fn, const char *arg, const void *p, size_t nx) {
    if (nx != NX) {
        core_fail(inst, "%s: nx = %zu, this FMU has %d states", fn, nx, NX);
        return 1;
    }
    return core_null_argument(inst, fn, arg, p, nx);
}

CoreStatus core_set_continuous_states(Instance *inst, const char *fn, const double x[], size_t nx) {
    if (wrong_count(inst, fn, "x", x, nx)) return CORE_ERROR;
    for (size_t i = 0; i < nx; i++)
        if (!isfinite(x[i]))
            return core_fail(inst, "%s: x[%zu] (%s) = %g is not finite", fn, i, name_of(KIND_STATE, (int)i), x[i]);
    memcpy(inst->d.x, x, nx * sizeof(double));
    invalidate(inst);
    return CORE_OK;
}

CoreStatus core_get_derivatives(Instance *inst, const char *fn, double dx[], size_t nx) {
    if (wrong_count(inst, fn, "derivatives", dx, nx)) return CORE_ERROR;
    if (update_calculated(inst, fn) != CORE_OK || update_derivatives(inst, fn) != CORE_OK) return CORE_ERROR;
    memcpy(dx, inst->xdot, nx * sizeof(double));
    return CORE_OK;
}

CoreStatus core_get_continuous_states(Instance *inst, const char *fn, double x[], size_t nx) {
    if (wrong_count(inst, fn, "x", x, nx)) return CORE_ERROR;
    memcpy(x, inst->d.x, nx * sizeof(double));
    return CORE_OK;
}

CoreStatus core_get_nominals(Instance *inst, const char *fn, double nominals[], size_t nx) {
    if (wrong_count(inst, fn, "x_nominal", nominals, nx)) return CORE_ERROR;
    for (size_t i = 0; i < nx; i++) nominals[i] = X_NOMINAL[i];
    return CORE_OK;
}

CoreStatus core_get_event_indicators(Instance *inst, const char *fn, size_t ni) {
    if (ni != 0) return core_fail(inst, "%s: ni = %zu, this FMU has no event indicators", fn, ni);
    return CORE_OK;
}
