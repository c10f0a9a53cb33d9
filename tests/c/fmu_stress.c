/* Stress and misuse driver for our FMUs, meant to run under valgrind memcheck and AddressSanitizer.
 *
 *   fmu_stress CYCLES STEPS
 *
 * It calls the fmi2* functions directly, so it is linked either against an FMU's binary (to check the
 * shipped -O3 build under valgrind) or compiled together with the FMU's sources/fmu_unity.c (for the
 * sanitizers). model_info.h, from the same FMU's sources/, gives the GUID and the value references.
 *
 * Every cycle instantiates, sets parameters, steps, gets, sets, serializes and deserializes FMU states
 * (bit-exact replay, also in a second instance), triggers errors and checks each is refused with a logged
 * message, calls functions with foreign and freed pointers, and frees everything. The allocation callbacks
 * count live blocks: each cycle must end with none. Then every allocation of fmi2Instantiate, fmi2GetFMUstate
 * and fmi2DeSerializeFMUstate is made to fail in turn (refused, nothing leaked), and two instances step in
 * two threads and must give the results of the same runs done one after the other.
 *
 * Exit status: 0 when every check passed, 1 at the first failed check (with a message), 2 on usage errors. */
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model_info.h"

/* ------------------------------------------------------------------------------------------------ */
/* callbacks: a logger that keeps the last message, allocators that count live blocks                */

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static char last_message[1024];
static long n_messages, live_blocks;
static long fail_in = -1; /* when >= 0: the allocation after this many more fails (out-of-memory faults) */

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category;
    va_list args;
    va_start(args, message);
    pthread_mutex_lock(&lock);
    vsnprintf(last_message, sizeof last_message, message, args);
    n_messages++;
    pthread_mutex_unlock(&lock);
    va_end(args);
}

static void *counting_calloc(size_t n, size_t size) {
    pthread_mutex_lock(&lock);
    const int refuse = fail_in == 0;
    if (fail_in >= 0) fail_in--;
    pthread_mutex_unlock(&lock);
    if (refuse) return NULL;
    void *p = calloc(n, size);
    if (p != NULL) {
        pthread_mutex_lock(&lock);
        live_blocks++;
        pthread_mutex_unlock(&lock);
    }
    return p;
}

static void counting_free(void *p) {
    if (p == NULL) return;
    pthread_mutex_lock(&lock);
    live_blocks--;
    pthread_mutex_unlock(&lock);
    free(p);
}

static const fmi2CallbackFunctions callbacks = {logger, counting_calloc, counting_free, NULL, NULL};

/* ------------------------------------------------------------------------------------------------ */
/* checks                                                                                            */

static void failed(const char *fmt, ...) {
    va_list args;
    va_start(args, fmt);
    fprintf(stderr, "fmu_stress: FAILED: ");
    vfprintf(stderr, fmt, args);
    fprintf(stderr, "\n");
    va_end(args);
    exit(1);
}

#define CHECK_OK(call)                                                                 \
    do {                                                                               \
        fmi2Status s_ = (call);                                                        \
        if (s_ != fmi2OK) failed("%s returned %d (last message: %s)", #call, (int)s_, last_message); \
    } while (0)

/* The call must return `expected` and, when it had an instance to log to, log a message containing
 * `fragment`. */
static void expect(fmi2Status status, fmi2Status expected, long messages_before, const char *fragment,
                   const char *what) {
    if (status != expected) failed("%s returned %d, expected %d", what, (int)status, (int)expected);
    if (fragment == NULL) return;
    if (n_messages == messages_before) failed("%s logged nothing", what);
    if (strstr(last_message, fragment) == NULL)
        failed("%s logged '%s', expected it to contain '%s'", what, last_message, fragment);
}

#define EXPECT(call, expected, fragment)                                               \
    do {                                                                               \
        long before_ = n_messages;                                                     \
        expect((call), (expected), before_, (fragment), #call);                        \
    } while (0)

static fmi2ValueReference vr_of(const char *name) {
    for (fmi2ValueReference r = 0; r < VR_END; r++)
        if (strcmp(VARIABLE_NAMES[r], name) == 0) return r;
    failed("the FMU has no variable %s", name);
    return 0;
}

/* ------------------------------------------------------------------------------------------------ */
/* runs                                                                                              */

#define N_OUT 4
static const char *const OUTPUT_NAMES[N_OUT] = {"body_angle", "ankle_angle", "tension_cw", "tension_ccw"};
static fmi2ValueReference out_vr[N_OUT], in_vr[2];

static fmi2Component started(const char *name, double mass) {
    fmi2Component c = fmi2Instantiate(name, fmi2CoSimulation, MODEL_GUID, "", &callbacks, fmi2False, fmi2False);
    if (c == NULL) failed("fmi2Instantiate(%s) returned NULL: %s", name, last_message);
    const fmi2ValueReference mass_vr = vr_of("body.mass");
    CHECK_OK(fmi2SetReal(c, &mass_vr, 1, &mass));
    CHECK_OK(fmi2SetupExperiment(c, fmi2True, 1e-6, 0.0, fmi2False, 0.0));
    CHECK_OK(fmi2EnterInitializationMode(c));
    CHECK_OK(fmi2ExitInitializationMode(c));
    return c;
}

/* Motor voltages that change every step, so that the muscles and the body move. */
static void inputs_at(long k, double shift, double u[2]) {
    u[0] = -52.0 + 6.0 * sin(0.01 * (double)k) + shift;
    u[1] = -55.0 + 6.0 * cos(0.013 * (double)k) - shift;
}

/* Steps k0 .. k1-1 of 1 ms with the inputs above; the outputs after the last step go to y. */
static void run_steps(fmi2Component c, long k0, long k1, double shift, double y[N_OUT]) {
    const double h = 1e-3;
    for (long k = k0; k < k1; k++) {
        double u[2];
        inputs_at(k, shift, u);
        CHECK_OK(fmi2SetReal(c, in_vr, 2, u));
        CHECK_OK(fmi2DoStep(c, (double)k * h, h, fmi2True));
    }
    CHECK_OK(fmi2GetReal(c, out_vr, N_OUT, y));
}

static void same_outputs(const double a[N_OUT], const double b[N_OUT], const char *what) {
    if (memcmp(a, b, N_OUT * sizeof(double)) != 0)
        failed("%s: outputs differ (body angle %.17g vs %.17g)", what, a[0], b[0]);
}

/* Calls with an instance the FMU never created or has freed: fmi2Error, no crash, nothing touched. */
static void calls_without_a_live_instance(fmi2Component c) {
    const fmi2ValueReference vr = out_vr[0];
    double value = 0.0;
    fmi2FMUstate state = NULL;
    size_t size = 0;
    EXPECT(fmi2DoStep(c, 0.0, 1e-3, fmi2True), fmi2Error, NULL);
    EXPECT(fmi2GetReal(c, &vr, 1, &value), fmi2Error, NULL);
    EXPECT(fmi2SetReal(c, &vr, 1, &value), fmi2Error, NULL);
    EXPECT(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2Error, NULL);
    EXPECT(fmi2Reset(c), fmi2Error, NULL);
    EXPECT(fmi2Terminate(c), fmi2Error, NULL);
    EXPECT(fmi2GetFMUstate(c, &state), fmi2Error, NULL);
    EXPECT(fmi2SerializedFMUstateSize(c, state, &size), fmi2Error, NULL);
    EXPECT(fmi2CancelStep(c), fmi2Error, NULL);
    EXPECT(fmi2GetDerivatives(c, &value, NX), fmi2Error, NULL);
    fmi2FreeInstance(c); /* must return without touching the memory */
    if (state != NULL) failed("fmi2GetFMUstate wrote a state for an instance that is not live");
}

static void one_cycle(long cycle, long n_steps) {
    char name[32];
    snprintf(name, sizeof name, "cycle%ld", cycle);
    const double mass = 60.0 + (double)(cycle % 7);

    /* a wrong GUID is refused with the reason */
    long before = n_messages;
    if (fmi2Instantiate(name, fmi2CoSimulation, "{00000000-0000-0000-0000-000000000000}", "", &callbacks,
                        fmi2False, fmi2False) != NULL)
        failed("a wrong GUID was accepted");
    expect(fmi2Error, fmi2Error, before, "does not match this FMU's GUID", "fmi2Instantiate(wrong GUID)");

    /* an out-of-range parameter is refused, then reset gives a usable instance */
    fmi2Component a = fmi2Instantiate(name, fmi2CoSimulation, MODEL_GUID, "", &callbacks, fmi2False, fmi2False);
    if (a == NULL) failed("fmi2Instantiate returned NULL: %s", last_message);
    const fmi2ValueReference mass_vr = vr_of("body.mass");
    const double negative = -1.0;
    EXPECT(fmi2SetReal(a, &mass_vr, 1, &negative), fmi2Error, "outside its range");
    CHECK_OK(fmi2Reset(a));
    fmi2FreeInstance(a);
    a = started(name, mass);

    /* a run with a saved state halfway: replaying from it is bit-exact, in this and another instance */
    double y_end[N_OUT], y_again[N_OUT], y_other[N_OUT];
    const long half = n_steps / 2;
    double y_half[N_OUT];
    run_steps(a, 0, half, 0.0, y_half);
    fmi2FMUstate saved = NULL;
    CHECK_OK(fmi2GetFMUstate(a, &saved));
    size_t size = 0;
    CHECK_OK(fmi2SerializedFMUstateSize(a, saved, &size));
    fmi2Byte *bytes = malloc(size);
    if (bytes == NULL) failed("out of memory");
    CHECK_OK(fmi2SerializeFMUstate(a, saved, bytes, size));
    run_steps(a, half, n_steps, 0.0, y_end);
    CHECK_OK(fmi2SetFMUstate(a, saved));
    run_steps(a, half, n_steps, 0.0, y_again);
    same_outputs(y_end, y_again, "replay from fmi2SetFMUstate");

    fmi2Component b = started("other", 70.0);
    fmi2FMUstate restored = NULL;
    CHECK_OK(fmi2DeSerializeFMUstate(b, bytes, size, &restored));
    CHECK_OK(fmi2SetFMUstate(b, restored));
    run_steps(b, half, n_steps, 0.0, y_other);
    same_outputs(y_end, y_other, "replay in a second instance from the serialized state");

    /* damaged serialized states and states of another instance are refused */
    bytes[0] ^= 0x5a;
    EXPECT(fmi2DeSerializeFMUstate(b, bytes, size, &restored), fmi2Error, "not a serialized state");
    bytes[0] ^= 0x5a;
    EXPECT(fmi2DeSerializeFMUstate(b, bytes, size - 1, &restored), fmi2Error, "bytes, expected");
    CHECK_OK(fmi2Reset(b));
    EXPECT(fmi2SetFMUstate(b, saved), fmi2Error, "not a state of this instance");
    CHECK_OK(fmi2Reset(b));
    double not_a_state[64] = {0};
    EXPECT(fmi2SetFMUstate(b, not_a_state), fmi2Error, "not a state of this instance");
    CHECK_OK(fmi2Reset(b));
    fmi2FMUstate foreign = not_a_state;
    EXPECT(fmi2FreeFMUstate(b, &foreign), fmi2Error, "not a state of this instance");
    free(bytes);

    /* bad calls on a running instance: each is refused with its reason, reset recovers */
    const double nan_value = NAN, inf_value = INFINITY;
    const double t_now = (double)n_steps * 1e-3;
    EXPECT(fmi2DoStep(a, t_now + 0.5, 1e-3, fmi2True), fmi2Error, "does not match the FMU's time");
    CHECK_OK(fmi2Reset(a));
    CHECK_OK(fmi2SetupExperiment(a, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK_OK(fmi2EnterInitializationMode(a));
    CHECK_OK(fmi2ExitInitializationMode(a));
    EXPECT(fmi2DoStep(a, 0.0, -1e-3, fmi2True), fmi2Error, "must be > 0");
    CHECK_OK(fmi2Reset(a));
    EXPECT(fmi2DoStep(a, 0.0, 1e-3, fmi2True), fmi2Error, "not allowed in instantiated");
    CHECK_OK(fmi2Reset(a));
    EXPECT(fmi2SetReal(a, &in_vr[0], 1, &nan_value), fmi2Error, "is not finite");
    CHECK_OK(fmi2Reset(a));
    EXPECT(fmi2SetReal(a, &mass_vr, 1, &inf_value), fmi2Error, "is not finite");
    CHECK_OK(fmi2Reset(a));
    const fmi2ValueReference unknown_vr = VR_END + 5;
    double value = 0.0;
    CHECK_OK(fmi2SetupExperiment(a, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK_OK(fmi2EnterInitializationMode(a));
    EXPECT(fmi2GetReal(a, &unknown_vr, 1, &value), fmi2Error, "unknown value reference");
    CHECK_OK(fmi2Reset(a));
    fmi2Status status_value;
    EXPECT(fmi2GetStatus(a, fmi2DoStepStatus, &status_value), fmi2Error, "not allowed in instantiated");
    CHECK_OK(fmi2Reset(a));

    /* model exchange: derivatives, directional derivatives with more unknowns than the Jacobian has rows */
    fmi2Component me = fmi2Instantiate("me", fmi2ModelExchange, MODEL_GUID, "", &callbacks, fmi2False, fmi2False);
    if (me == NULL) failed("fmi2Instantiate(ModelExchange) returned NULL");
    CHECK_OK(fmi2SetupExperiment(me, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK_OK(fmi2EnterInitializationMode(me));
    CHECK_OK(fmi2ExitInitializationMode(me));
    fmi2EventInfo info;
    CHECK_OK(fmi2NewDiscreteStates(me, &info));
    CHECK_OK(fmi2EnterContinuousTimeMode(me));
    double x[NX], dx[NX];
    CHECK_OK(fmi2GetContinuousStates(me, x, NX));
    x[0] = 0.02;
    CHECK_OK(fmi2SetContinuousStates(me, x, NX));
    CHECK_OK(fmi2GetDerivatives(me, dx, NX));
    EXPECT(fmi2GetDerivatives(me, dx, NX + 1), fmi2Error, "this FMU has");
    CHECK_OK(fmi2Reset(me));
    CHECK_OK(fmi2SetupExperiment(me, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK_OK(fmi2EnterInitializationMode(me));
    enum { MANY = 3 * (NX + NZ) };
    fmi2ValueReference unknowns[MANY], knowns[1] = {VR_X};
    double seed[1] = {1.0}, sensitivity[MANY];
    for (int i = 0; i < MANY; i++) unknowns[i] = VR_DX + (fmi2ValueReference)(i % NX);
    CHECK_OK(fmi2GetDirectionalDerivative(me, unknowns, MANY, knowns, 1, seed, sensitivity));
    for (int i = NX; i < MANY; i++)
        if (memcmp(&sensitivity[i], &sensitivity[i % NX], sizeof(double)) != 0)
            failed("repeated unknowns got different directional derivatives");
    fmi2FMUstate left_to_free_instance = NULL;
    CHECK_OK(fmi2GetFMUstate(me, &left_to_free_instance)); /* fmi2FreeInstance must free it */

    /* free everything; states a and b still hold are freed with them */
    CHECK_OK(fmi2FreeFMUstate(a, &saved));
    if (saved != NULL) failed("fmi2FreeFMUstate did not set the state to NULL");
    fmi2FreeInstance(a);
    fmi2FreeInstance(b);
    fmi2FreeInstance(me);
    pthread_mutex_lock(&lock);
    const long live = live_blocks;
    pthread_mutex_unlock(&lock);
    if (live != 0) failed("cycle %ld: %ld blocks allocated by the FMU are still live after freeing", cycle, live);

    /* freed instances and a foreign pointer: no live instance exists now, so every call is refused */
    calls_without_a_live_instance(a);
    calls_without_a_live_instance(me);
    calls_without_a_live_instance((fmi2Component)not_a_state);
    calls_without_a_live_instance(NULL);
}

/* Every allocation the FMU makes can fail: each failure is refused with "out of memory" and leaks nothing. */
static void allocation_failures(void) {
    for (long k = 0;; k++) {
        fail_in = k;
        long before = n_messages;
        fmi2Component c = fmi2Instantiate("oom", fmi2CoSimulation, MODEL_GUID, "", &callbacks, fmi2False, fmi2False);
        const int failed_here = fail_in < 0;
        fail_in = -1;
        if (c != NULL) {
            if (failed_here) failed("fmi2Instantiate succeeded although allocation %ld failed", k);
            fmi2FMUstate state = NULL;
            fail_in = 0;
            EXPECT(fmi2GetFMUstate(c, &state), fmi2Error, "out of memory");
            CHECK_OK(fmi2Reset(c));
            CHECK_OK(fmi2GetFMUstate(c, &state));
            size_t size = 0;
            CHECK_OK(fmi2SerializedFMUstateSize(c, state, &size));
            fmi2Byte *bytes = malloc(size);
            if (bytes == NULL) failed("out of memory");
            CHECK_OK(fmi2SerializeFMUstate(c, state, bytes, size));
            fmi2FMUstate copy = NULL;
            fail_in = 0;
            EXPECT(fmi2DeSerializeFMUstate(c, bytes, size, &copy), fmi2Error, "out of memory");
            fail_in = -1;
            free(bytes);
            fmi2FreeInstance(c);
            break; /* k allocations are all fmi2Instantiate makes */
        }
        expect(fmi2Error, fmi2Error, before, "out of memory", "fmi2Instantiate with a failing allocation");
        if (live_blocks != 0) failed("a failed fmi2Instantiate left %ld blocks allocated", live_blocks);
    }
    if (live_blocks != 0) failed("%ld blocks still allocated after the allocation failures", live_blocks);
}

/* ------------------------------------------------------------------------------------------------ */
/* two instances in two threads                                                                      */

typedef struct {
    double shift;
    long steps;
    double y[N_OUT];
} ThreadRun;

static void *thread_run(void *arg) {
    ThreadRun *run = arg;
    fmi2Component c = started("thread", 60.0);
    run_steps(c, 0, run->steps, run->shift, run->y);
    fmi2FreeInstance(c);
    return NULL;
}

static void threads_do_not_influence_each_other(long n_steps) {
    ThreadRun alone[2] = {{0.0, n_steps, {0}}, {3.0, n_steps, {0}}}, together[2];
    memcpy(together, alone, sizeof together);
    for (int i = 0; i < 2; i++) thread_run(&alone[i]);
    pthread_t threads[2];
    for (int i = 0; i < 2; i++)
        if (pthread_create(&threads[i], NULL, thread_run, &together[i]) != 0) failed("pthread_create");
    for (int i = 0; i < 2; i++) pthread_join(threads[i], NULL);
    for (int i = 0; i < 2; i++) same_outputs(alone[i].y, together[i].y, "a run in a thread next to another one");
    if (memcmp(alone[0].y, alone[1].y, sizeof alone[0].y) == 0) failed("different inputs gave the same outputs");
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: %s CYCLES STEPS\n", argv[0]);
        return 2;
    }
    const long cycles = atol(argv[1]), steps = atol(argv[2]);
    if (cycles < 1 || steps < 2) {
        fprintf(stderr, "CYCLES must be >= 1 and STEPS >= 2\n");
        return 2;
    }
    for (int i = 0; i < N_OUT; i++) out_vr[i] = vr_of(OUTPUT_NAMES[i]);
    in_vr[0] = vr_of("motor_v_cw");
    in_vr[1] = vr_of("motor_v_ccw");
    for (long cycle = 0; cycle < cycles; cycle++) one_cycle(cycle, steps);
    allocation_failures();
    threads_do_not_influence_each_other(steps);
    if (live_blocks != 0) failed("%ld blocks allocated by the FMU are still live at the end", live_blocks);
    printf("fmu_stress: %ld cycles of %ld steps, %ld refused calls logged, all checks passed\n", cycles, steps,
           n_messages);
    return 0;
}
