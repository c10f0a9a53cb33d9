/* Two FMUs' sources linked into one program: the plant's and the SNS controller's sources/fmu_unity.c, each
 * compiled with its own function prefix (-DFMI2_FUNCTION_PREFIX=BlockPerson_, ...), stepped in closed loop
 * through the prefixed FMI functions.
 *
 *   linked_loop PLANT_GUID CONTROLLER_GUID STEPS STEP PLANT_TO_CONTROLLER CONTROLLER_TO_PLANT PLANT_PROBES
 *
 * Compiled with -DFMI_VERSION=2 or 3 and -DPLANT_PREFIX=... -DCONTROLLER_PREFIX=..., the prefixes the two
 * objects were compiled with. PLANT_TO_CONTROLLER and CONTROLLER_TO_PLANT are connections "VR>VR,..." (an
 * output of one FMU to an input of the other), PLANT_PROBES "VR,...". The loop is the project's master's:
 * the controller is initialized with the plant's initial outputs as its inputs; at each communication point
 * both FMUs' outputs are read, then each gets the other's as inputs and both advance by STEP. Each line
 * printed is t, the plant's probes and the controller's outputs of CONTROLLER_TO_PLANT, at 17 digits.
 *
 * Exit status: 0 on success, 2 on usage errors, 4 when an FMI call does not return OK, 5 when the
 * controller's functions accept an instance of the plant (the two cores must keep separate instances). */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* only the types: fmi2Functions.h / fmi3Functions.h would define the unprefixed names as macros */
#if FMI_VERSION == 3
#include "fmi3FunctionTypes.h"
#define FMI_FUNCTIONS(X)                                                                                   \
    X(fmi3InstantiateCoSimulation)                                                                         \
    X(fmi3EnterInitializationMode) X(fmi3ExitInitializationMode) X(fmi3GetFloat64) X(fmi3SetFloat64)      \
    X(fmi3DoStep) X(fmi3Terminate) X(fmi3FreeInstance)
typedef fmi3Instance Instance;
typedef fmi3ValueReference ValueReference;
#else
#include "fmi2FunctionTypes.h"
#define FMI_FUNCTIONS(X)                                                                                   \
    X(fmi2Instantiate)                                                                                     \
    X(fmi2SetupExperiment) X(fmi2EnterInitializationMode) X(fmi2ExitInitializationMode) X(fmi2GetReal)    \
    X(fmi2SetReal) X(fmi2DoStep) X(fmi2Terminate) X(fmi2FreeInstance)
typedef fmi2Component Instance;
typedef fmi2ValueReference ValueReference;
#endif

#define PASTE(a, b) a##b
#define PREFIXED(prefix, name) PASTE(prefix, name)

/* the prefixed functions of both FMUs, and a table of each FMU's */
#define DECLARE_PLANT(f) f##TYPE PREFIXED(PLANT_PREFIX, f);
#define DECLARE_CONTROLLER(f) f##TYPE PREFIXED(CONTROLLER_PREFIX, f);
FMI_FUNCTIONS(DECLARE_PLANT)
FMI_FUNCTIONS(DECLARE_CONTROLLER)

typedef struct {
    const char *name;
#define MEMBER(f) f##TYPE *f;
    FMI_FUNCTIONS(MEMBER)
} Api;

#define PLANT_ENTRY(f) PREFIXED(PLANT_PREFIX, f),
#define CONTROLLER_ENTRY(f) PREFIXED(CONTROLLER_PREFIX, f),
static const Api PLANT = {"plant", FMI_FUNCTIONS(PLANT_ENTRY)};
static const Api CONTROLLER = {"controller", FMI_FUNCTIONS(CONTROLLER_ENTRY)};

#define CHECK(call)                                                                                        \
    do {                                                                                                   \
        const int s_ = (int)(call);                                                                        \
        if (s_ != 0) {                                                                                     \
            fprintf(stderr, "%s returned status %d\n", #call, s_);                                         \
            exit(4);                                                                                       \
        }                                                                                                  \
    } while (0)

/* ------------------------------------------------------------------------------------------------ */
/* the calls of the loop, in either FMI version                                                      */

#if FMI_VERSION == 3
static void log_message(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    fprintf(stderr, "[%s] %s (status %d): %s\n", category, (const char *)env, (int)status, message);
}

static Instance instantiate(const Api *api, const char *guid) {
    return api->fmi3InstantiateCoSimulation(api->name, guid, "", fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                                            (fmi3InstanceEnvironment)api->name, log_message, NULL);
}

static int enter_initialization(const Api *api, Instance c) {
    return api->fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0);
}

static int exit_initialization(const Api *api, Instance c) { return api->fmi3ExitInitializationMode(c); }

static int get(const Api *api, Instance c, const ValueReference vr[], size_t n, double values[]) {
    return api->fmi3GetFloat64(c, vr, n, values, n);
}

static int set(const Api *api, Instance c, const ValueReference vr[], size_t n, const double values[]) {
    return api->fmi3SetFloat64(c, vr, n, values, n);
}

static int step(const Api *api, Instance c, double t, double h) {
    fmi3Boolean event_handling_needed, terminate, early_return;
    fmi3Float64 last_successful_time;
    return api->fmi3DoStep(c, t, h, fmi3True, &event_handling_needed, &terminate, &early_return,
                           &last_successful_time);
}

static int terminate(const Api *api, Instance c) { return api->fmi3Terminate(c); }

static void free_instance(const Api *api, Instance c) { api->fmi3FreeInstance(c); }
#else
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s] %s (status %d): ", category, name, (int)status);
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};

static Instance instantiate(const Api *api, const char *guid) {
    return api->fmi2Instantiate(api->name, fmi2CoSimulation, guid, "", &CALLBACKS, fmi2False, fmi2False);
}

static int enter_initialization(const Api *api, Instance c) {
    const fmi2Status status = api->fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    return status != fmi2OK ? (int)status : (int)api->fmi2EnterInitializationMode(c);
}

static int exit_initialization(const Api *api, Instance c) { return api->fmi2ExitInitializationMode(c); }

static int get(const Api *api, Instance c, const ValueReference vr[], size_t n, double values[]) {
    return api->fmi2GetReal(c, vr, n, values);
}

static int set(const Api *api, Instance c, const ValueReference vr[], size_t n, const double values[]) {
    return api->fmi2SetReal(c, vr, n, values);
}

static int step(const Api *api, Instance c, double t, double h) { return api->fmi2DoStep(c, t, h, fmi2True); }

static int terminate(const Api *api, Instance c) { return api->fmi2Terminate(c); }

static void free_instance(const Api *api, Instance c) { api->fmi2FreeInstance(c); }
#endif

/* ------------------------------------------------------------------------------------------------ */

#define MAX_VALUES 64

/* "VR>VR,..." into from[], to[]; or "VR,..." into from[] when to is NULL. Returns the count, -1 on error. */
static int parse(const char *text, ValueReference from[], ValueReference to[]) {
    int n = 0;
    const char *p = text;
    while (*p != '\0') {
        if (n == MAX_VALUES) return -1;
        char *end;
        from[n] = (ValueReference)strtoul(p, &end, 10);
        if (end == p) return -1;
        p = end;
        if (to != NULL) {
            if (*p++ != '>') return -1;
            to[n] = (ValueReference)strtoul(p, &end, 10);
            if (end == p) return -1;
            p = end;
        }
        n++;
        if (*p == ',') p++;
        else if (*p != '\0') return -1;
    }
    return n;
}

int main(int argc, char **argv) {
    if (argc != 8) {
        fprintf(stderr, "usage: %s PLANT_GUID CONTROLLER_GUID STEPS STEP VR>VR,... VR>VR,... VR,...\n", argv[0]);
        return 2;
    }
    const long steps = atol(argv[3]);
    const double h = atof(argv[4]);
    ValueReference plant_out[MAX_VALUES], controller_in[MAX_VALUES], controller_out[MAX_VALUES],
        plant_in[MAX_VALUES], probes[MAX_VALUES];
    const int n_up = parse(argv[5], plant_out, controller_in);
    const int n_down = parse(argv[6], controller_out, plant_in);
    const int n_probes = parse(argv[7], probes, NULL);
    if (steps < 1 || !(h > 0) || n_up < 1 || n_down < 1 || n_probes < 1) {
        fprintf(stderr, "cannot read the arguments: steps %s, step %s, connections '%s' and '%s', probes '%s'\n",
                argv[3], argv[4], argv[5], argv[6], argv[7]);
        return 2;
    }

    Instance plant = instantiate(&PLANT, argv[1]);
    Instance controller = instantiate(&CONTROLLER, argv[2]);
    if (plant == NULL || controller == NULL) {
        fprintf(stderr, "instantiating the %s failed\n", plant == NULL ? "plant" : "controller");
        return 4;
    }
    /* each FMU's core keeps its own live instances: the controller's functions refuse the plant's */
    if (step(&CONTROLLER, plant, 0.0, h) == 0) {
        fprintf(stderr, "the controller's DoStep accepted an instance of the plant\n");
        return 5;
    }

    double up[MAX_VALUES], down[MAX_VALUES], probed[MAX_VALUES];
    CHECK(enter_initialization(&PLANT, plant));
    CHECK(enter_initialization(&CONTROLLER, controller));
    CHECK(get(&PLANT, plant, plant_out, n_up, up));
    CHECK(set(&CONTROLLER, controller, controller_in, n_up, up));
    CHECK(exit_initialization(&PLANT, plant));
    CHECK(exit_initialization(&CONTROLLER, controller));

    for (long k = 0;; k++) {
        const double t = k * h;
        CHECK(get(&PLANT, plant, plant_out, n_up, up));
        CHECK(get(&CONTROLLER, controller, controller_out, n_down, down));
        CHECK(get(&PLANT, plant, probes, n_probes, probed));
        printf("%.17g", t);
        for (int i = 0; i < n_probes; i++) printf(",%.17g", probed[i]);
        for (int i = 0; i < n_down; i++) printf(",%.17g", down[i]);
        printf("\n");
        if (k == steps) break;
        CHECK(set(&CONTROLLER, controller, controller_in, n_up, up));
        CHECK(set(&PLANT, plant, plant_in, n_down, down));
        CHECK(step(&PLANT, plant, t, h));
        CHECK(step(&CONTROLLER, controller, t, h));
    }
    CHECK(terminate(&PLANT, plant));
    CHECK(terminate(&CONTROLLER, controller));
    free_instance(&PLANT, plant);
    free_instance(&CONTROLLER, controller);
    return 0;
}
