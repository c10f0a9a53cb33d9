/* A second FMI importer, independent of Python: loads an FMU's binary with dlopen, runs a co-simulation
 * with a fixed communication step and prints the requested real variables as CSV.
 *
 *   fmu_driver LIB.so GUID STOP_TIME STEP "VR,VR,..." [VR=VALUE ...]
 *
 * The VR=VALUE pairs are set before initialization (parameters, state start values, inputs). Exit status:
 * 0 on success, 2 on usage errors, 3 when the library or a function cannot be loaded, 4 when an FMI call
 * does not return fmi2OK. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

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

#define LOAD(type, name)                                                       \
    type name = (type)dlsym(lib, #name);                                       \
    if (name == NULL) {                                                        \
        fprintf(stderr, "cannot find %s: %s\n", #name, dlerror());             \
        return 3;                                                              \
    }

#define CHECK(call)                                                            \
    do {                                                                       \
        fmi2Status s_ = (call);                                                \
        if (s_ != fmi2OK) {                                                    \
            fprintf(stderr, "%s returned status %d\n", #call, (int)s_);        \
            return 4;                                                          \
        }                                                                      \
    } while (0)

int main(int argc, char **argv) {
    if (argc < 6) {
        fprintf(stderr, "usage: %s LIB.so GUID STOP_TIME STEP VR,VR,... [VR=VALUE ...]\n", argv[0]);
        return 2;
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "cannot load %s: %s\n", argv[1], dlerror());
        return 3;
    }
    LOAD(fmi2InstantiateTYPE *, fmi2Instantiate);
    LOAD(fmi2SetupExperimentTYPE *, fmi2SetupExperiment);
    LOAD(fmi2EnterInitializationModeTYPE *, fmi2EnterInitializationMode);
    LOAD(fmi2ExitInitializationModeTYPE *, fmi2ExitInitializationMode);
    LOAD(fmi2SetRealTYPE *, fmi2SetReal);
    LOAD(fmi2GetRealTYPE *, fmi2GetReal);
    LOAD(fmi2DoStepTYPE *, fmi2DoStep);
    LOAD(fmi2TerminateTYPE *, fmi2Terminate);
    LOAD(fmi2FreeInstanceTYPE *, fmi2FreeInstance);

    const double stop_time = atof(argv[3]), step = atof(argv[4]);
    fmi2ValueReference outputs[64];
    size_t n_out = 0;
    char *list = strdup(argv[5]);
    for (char *tok = strtok(list, ","); tok != NULL && n_out < 64; tok = strtok(NULL, ","))
        outputs[n_out++] = (fmi2ValueReference)strtoul(tok, NULL, 10);
    free(list);

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("driver", fmi2CoSimulation, argv[2], "", &callbacks, fmi2False, fmi2False);
    if (c == NULL) {
        fprintf(stderr, "fmi2Instantiate failed\n");
        return 4;
    }
    for (int i = 6; i < argc; i++) {
        fmi2ValueReference vr;
        double value;
        if (sscanf(argv[i], "%u=%lf", &vr, &value) != 2) {
            fprintf(stderr, "cannot read '%s' as VR=VALUE\n", argv[i]);
            return 2;
        }
        CHECK(fmi2SetReal(c, &vr, 1, &value));
    }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, stop_time));
    CHECK(fmi2EnterInitializationMode(c));
    CHECK(fmi2ExitInitializationMode(c));
    double values[64];
    const long n_steps = (long)(stop_time / step + 0.5);
    for (long k = 0; k <= n_steps; k++) {
        const double t = k * step;
        CHECK(fmi2GetReal(c, outputs, n_out, values));
        printf("%.17g", t);
        for (size_t i = 0; i < n_out; i++) printf(",%.17g", values[i]);
        printf("\n");
        if (k < n_steps) CHECK(fmi2DoStep(c, t, step, fmi2True));
    }
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    dlclose(lib);
    return 0;
}
