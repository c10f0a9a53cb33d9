/* FMI 2.0 adapter of the FMU core (fmu_core.h): each fmi2 function checks that its call is allowed by the
 * FMI 2.0 state machine (the masks below, from sections 3.2.3 and 4.2.4 of the standard) and hands its
 * arguments to one core function. */
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_core.h"

/* FMI2_FUNCTION_PREFIX, for sources compiled into one program with other FMUs' (fmu_unity.c): the standard's
 * header names each function fmi2FullName(fmi2DoStep), ..., which prepends the prefix; fmpy's copy of the
 * header defines fmi2FullName(name) as name whatever the prefix. The function names are macros that expand
 * fmi2FullName where they are used, so defining it here as the standard does gives the prefixed names with
 * either header. */
#if defined(FMI2_FUNCTION_PREFIX)
#undef fmi2FullName
#define FMI2_PASTE(a, b) a##b
#define FMI2_PASTE_EXPANDED(a, b) FMI2_PASTE(a, b)
#define fmi2FullName(name) FMI2_PASTE_EXPANDED(FMI2_FUNCTION_PREFIX, name)
#endif

/* the modes in which each function may be called */
#define MASK_ANY MODES_ALL
#define MASK_fmi2SetDebugLogging MASK_ANY
#define MASK_fmi2SetupExperiment MODE_INSTANTIATED
#define MASK_fmi2EnterInitializationMode MODE_INSTANTIATED
#define MASK_fmi2ExitInitializationMode MODE_INIT
#define MASK_fmi2Terminate (MODE_EVENT | MODE_CONTINUOUS | MODE_STEP | MODE_STEP_FAILED)
#define MASK_fmi2Reset MASK_ANY
#define MASK_fmi2GetValues (MODE_INIT | MODE_EVENT | MODE_CONTINUOUS | MODE_STEP | MODE_STEP_FAILED | MODE_TERMINATED | MODE_ERROR)
#define MASK_fmi2SetValues (MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_CONTINUOUS | MODE_STEP)
#define MASK_fmi2FMUstate MASK_ANY
#define MASK_fmi2GetDirectionalDerivative MASK_fmi2GetValues
/* co-simulation */
#define MASK_fmi2SetRealInputDerivatives (ONLY_CS | MODE_INSTANTIATED | MODE_INIT | MODE_STEP)
#define MASK_fmi2GetRealOutputDerivatives (ONLY_CS | MODE_STEP | MODE_STEP_FAILED | MODE_TERMINATED | MODE_ERROR)
#define MASK_fmi2DoStep (ONLY_CS | MODE_STEP)
#define MASK_fmi2CancelStep (ONLY_CS | MASK_ANY)
#define MASK_fmi2GetStatus (ONLY_CS | MODE_STEP | MODE_STEP_FAILED | MODE_TERMINATED)
/* model exchange */
#define MASK_fmi2EnterEventMode (ONLY_ME | MODE_EVENT | MODE_CONTINUOUS)
#define MASK_fmi2NewDiscreteStates (ONLY_ME | MODE_EVENT)
#define MASK_fmi2EnterContinuousTimeMode (ONLY_ME | MODE_EVENT)
#define MASK_fmi2CompletedIntegratorStep (ONLY_ME | MODE_CONTINUOUS)
#define MASK_fmi2SetTime (ONLY_ME | MODE_EVENT | MODE_CONTINUOUS)
#define MASK_fmi2SetContinuousStates (ONLY_ME | MODE_CONTINUOUS)
#define MASK_fmi2GetModelValues (ONLY_ME | MODE_INIT | MODE_EVENT | MODE_CONTINUOUS | MODE_TERMINATED | MODE_ERROR)
#define MASK_fmi2GetNominalsOfContinuousStates (MASK_fmi2GetModelValues | MODE_INSTANTIATED)

static const char *const MODE_NAMES[8] = {"instantiated", "initialization mode", "event mode",
                                          "continuous-time mode", "step complete", "step failed",
                                          "terminated", "error"};

/* fmi2_status(CORE_x) is fmi2x: the core numbers its statuses as FMI does */
#define fmi2_status(s) ((fmi2Status)(s))
/* refuse the call (fmi2Error) unless FUNCTION is allowed in the instance's mode */
#define REFUSE_UNLESS_ALLOWED(c, FUNCTION, MASK) \
    if (core_refuse((Instance *)(c), FUNCTION, MASK)) return fmi2Error
#define CORE(c) ((Instance *)(c))

/* ------------------------------------------------------------------------------------------------ */
/* lifecycle                                                                                         */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

static void log_through_fmi2(const CoreCallbacks *cb, const char *name, CoreStatus status, const char *category,
                             const char *message) {
    ((fmi2CallbackLogger)cb->importer_logger)(cb->env, name, fmi2_status(status), category, "%s", message);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL) return NULL;
    const CoreCallbacks cb = {log_through_fmi2, (void (*)(void))functions->logger, functions->componentEnvironment,
                              functions->allocateMemory, functions->freeMemory};
    const char *name = instanceName ? instanceName : "";
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        core_log_to(&cb, name, CORE_ERROR, "logStatusError", "fmi2Instantiate: unknown fmuType %d", (int)fmuType);
        return NULL;
    }
    const CoreSetup setup = {name, fmuGUID, fmuType == fmi2ModelExchange ? CORE_MODEL_EXCHANGE : CORE_CO_SIMULATION,
                             loggingOn, "fmi2Instantiate", MODE_NAMES};
    return core_instantiate(&setup, &cb);
}

void fmi2FreeInstance(fmi2Component c) { core_free(CORE(c), "fmi2FreeInstance"); }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2SetDebugLogging", MASK_fmi2SetDebugLogging);
    return fmi2_status(core_set_debug_logging(CORE(c), "fmi2SetDebugLogging", loggingOn, nCategories, categories));
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2SetupExperiment", MASK_fmi2SetupExperiment);
    return fmi2_status(core_setup_experiment(CORE(c), "fmi2SetupExperiment", toleranceDefined, tolerance, startTime,
                                             stopTimeDefined, stopTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2EnterInitializationMode", MASK_fmi2EnterInitializationMode);
    core_set_mode(CORE(c), MODE_INIT);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2ExitInitializationMode", MASK_fmi2ExitInitializationMode);
    if (core_exit_initialization(CORE(c), "fmi2ExitInitializationMode") != CORE_OK) return fmi2Error;
    core_set_mode(CORE(c), core_interface(CORE(c)) == CORE_MODEL_EXCHANGE ? MODE_EVENT : MODE_STEP);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2Terminate", MASK_fmi2Terminate);
    core_set_mode(CORE(c), MODE_TERMINATED);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2Reset", MASK_fmi2Reset);
    core_reset(CORE(c));
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------ */
/* getting and setting values                                                                        */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2GetReal", MASK_fmi2GetValues);
    return fmi2_status(core_get_real(CORE(c), "fmi2GetReal", vr, nvr, value));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2SetReal", MASK_fmi2SetValues);
    return fmi2_status(core_set_real(CORE(c), "fmi2SetReal", vr, nvr, value));
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2GetInteger", MASK_fmi2GetValues);
    return fmi2_status(core_get_integer(CORE(c), "fmi2GetInteger", vr, nvr, value));
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2SetInteger", MASK_fmi2SetValues);
    return fmi2_status(core_set_integer(CORE(c), "fmi2SetInteger", vr, nvr, value));
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)value;
    REFUSE_UNLESS_ALLOWED(c, "fmi2GetBoolean", MASK_fmi2GetValues);
    return fmi2_status(core_no_variables(CORE(c), "fmi2GetBoolean", "Boolean", vr, nvr));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)value;
    REFUSE_UNLESS_ALLOWED(c, "fmi2SetBoolean", MASK_fmi2SetValues);
    return fmi2_status(core_no_variables(CORE(c), "fmi2SetBoolean", "Boolean", vr, nvr));
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)value;
    REFUSE_UNLESS_ALLOWED(c, "fmi2GetString", MASK_fmi2GetValues);
    return fmi2_status(core_no_variables(CORE(c), "fmi2GetString", "String", vr, nvr));
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)value;
    REFUSE_UNLESS_ALLOWED(c, "fmi2SetString", MASK_fmi2SetValues);
    return fmi2_status(core_no_variables(CORE(c), "fmi2SetString", "String", vr, nvr));
}

/* ------------------------------------------------------------------------------------------------ */
/* FMU state                                                                                         */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2GetFMUstate", MASK_fmi2FMUstate);
    return fmi2_status(core_get_state(CORE(c), "fmi2GetFMUstate", FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2SetFMUstate", MASK_fmi2FMUstate);
    return fmi2_status(core_set_state(CORE(c), "fmi2SetFMUstate", FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2FreeFMUstate", MASK_fmi2FMUstate);
    return fmi2_status(core_free_state(CORE(c), "fmi2FreeFMUstate", FMUstate));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2SerializedFMUstateSize", MASK_fmi2FMUstate);
    return fmi2_status(core_serialized_size(CORE(c), "fmi2SerializedFMUstateSize", FMUstate, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2SerializeFMUstate", MASK_fmi2FMUstate);
    return fmi2_status(
        core_serialize(CORE(c), "fmi2SerializeFMUstate", FMUstate, (unsigned char *)serializedState, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2DeSerializeFMUstate", MASK_fmi2FMUstate);
    return fmi2_status(core_deserialize(CORE(c), "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState,
                                        size, FMUstate));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2GetDirectionalDerivative", MASK_fmi2GetDirectionalDerivative);
    return fmi2_status(core_derivatives_product(CORE(c), "fmi2GetDirectionalDerivative", 0, vUnknown_ref, nUnknown,
                                                vKnown_ref, nKnown, dvKnown, nKnown, dvUnknown, nUnknown));
}

/* ------------------------------------------------------------------------------------------------ */
/* co-simulation                                                                                     */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    REFUSE_UNLESS_ALLOWED(c, "fmi2SetRealInputDerivatives", MASK_fmi2SetRealInputDerivatives);
    if (nvr == 0) return fmi2OK;
    return fmi2_status(core_fail(CORE(c), "fmi2SetRealInputDerivatives: inputs are held constant over a step "
                                          "(canInterpolateInputs=false)"));
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    REFUSE_UNLESS_ALLOWED(c, "fmi2GetRealOutputDerivatives", MASK_fmi2GetRealOutputDerivatives);
    if (nvr == 0) return fmi2OK;
    return fmi2_status(core_fail(CORE(c), "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder=0)"));
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    REFUSE_UNLESS_ALLOWED(c, "fmi2DoStep", MASK_fmi2DoStep);
    return fmi2_status(core_do_step(CORE(c), "fmi2DoStep", currentCommunicationPoint, communicationStepSize));
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2CancelStep", MASK_fmi2CancelStep);
    return fmi2_status(core_fail(CORE(c), "fmi2CancelStep: steps are never asynchronous in this FMU"));
}

/* answered_kind of a query that answers no status kind (fmi2DoStep never returns fmi2Pending) */
#define NO_KIND (-1)

/* The checks every status query shares: a live co-simulation instance after a step, a value pointer, and a
 * status kind the query answers (others get fmi2Discard, as FMI 2.0 section 4.2.3 asks). */
static fmi2Status status_query(fmi2Component c, const char *fn, const void *value, int kind, int answered_kind) {
    REFUSE_UNLESS_ALLOWED(c, fn, MASK_fmi2GetStatus);
    if (core_null_argument(CORE(c), fn, "value", value, 1)) return fmi2Error;
    if (answered_kind == NO_KIND || kind != answered_kind) {
        core_log(CORE(c), CORE_DISCARD, "logStatusDiscard", "%s: status kind %d is not provided by this FMU", fn, kind);
        return fmi2Discard;
    }
    return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    const fmi2Status status = status_query(c, "fmi2GetStatus", value, (int)s, fmi2DoStepStatus);
    if (status != fmi2OK) return status;
    *value = core_mode(CORE(c)) == MODE_STEP_FAILED ? fmi2Discard : fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    const fmi2Status status = status_query(c, "fmi2GetRealStatus", value, (int)s, fmi2LastSuccessfulTime);
    if (status != fmi2OK) return status;
    *value = core_time(CORE(c));
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    return status_query(c, "fmi2GetIntegerStatus", value, (int)s, NO_KIND);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    const fmi2Status status = status_query(c, "fmi2GetBooleanStatus", value, (int)s, fmi2Terminated);
    if (status != fmi2OK) return status;
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    return status_query(c, "fmi2GetStringStatus", value, (int)s, NO_KIND);
}

/* ------------------------------------------------------------------------------------------------ */
/* model exchange                                                                                    */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2EnterEventMode", MASK_fmi2EnterEventMode);
    core_set_mode(CORE(c), MODE_EVENT);
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2NewDiscreteStates", MASK_fmi2NewDiscreteStates);
    if (core_null_argument(CORE(c), "fmi2NewDiscreteStates", "eventInfo", eventInfo, 1)) return fmi2Error;
    memset(eventInfo, 0, sizeof *eventInfo); /* no events: every flag false */
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2EnterContinuousTimeMode", MASK_fmi2EnterContinuousTimeMode);
    core_set_mode(CORE(c), MODE_CONTINUOUS);
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    REFUSE_UNLESS_ALLOWED(c, "fmi2CompletedIntegratorStep", MASK_fmi2CompletedIntegratorStep);
    if (core_null_argument(CORE(c), "fmi2CompletedIntegratorStep", "enterEventMode", enterEventMode, 1) ||
        core_null_argument(CORE(c), "fmi2CompletedIntegratorStep", "terminateSimulation", terminateSimulation, 1))
        return fmi2Error;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2SetTime", MASK_fmi2SetTime);
    return fmi2_status(core_set_time(CORE(c), "fmi2SetTime", time));
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2SetContinuousStates", MASK_fmi2SetContinuousStates);
    return fmi2_status(core_set_continuous_states(CORE(c), "fmi2SetContinuousStates", x, nx));
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2GetDerivatives", MASK_fmi2GetModelValues);
    return fmi2_status(core_get_derivatives(CORE(c), "fmi2GetDerivatives", derivatives, nx));
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators;
    REFUSE_UNLESS_ALLOWED(c, "fmi2GetEventIndicators", MASK_fmi2GetModelValues);
    return fmi2_status(core_get_event_indicators(CORE(c), "fmi2GetEventIndicators", ni));
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2GetContinuousStates", MASK_fmi2GetModelValues);
    return fmi2_status(core_get_continuous_states(CORE(c), "fmi2GetContinuousStates", x, nx));
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    REFUSE_UNLESS_ALLOWED(c, "fmi2GetNominalsOfContinuousStates", MASK_fmi2GetNominalsOfContinuousStates);
    return fmi2_status(core_get_nominals(CORE(c), "fmi2GetNominalsOfContinuousStates", x_nominal, nx));
}
