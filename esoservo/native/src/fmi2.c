/* The FMI 2.0 Co-Simulation functions of our native FMUs, over fmu_core.c. One file for
 * all three FMUs: what differs between them is the generated tables and the model file.
 * The FMI 2.0 types are declared here (ABI of fmi2TypesPlatform.h / fmi2FunctionTypes.h),
 * so the sources compile without the standard's headers. */
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include "fmu_core.h"
#include "host_args.h"

#if ESO_FMI_VERSION != 2
#error fmi2.c needs the FMI 2 tables (ctables --fmi 2)
#endif

#if defined(_WIN32)
#define EXPORT __declspec(dllexport)
#else
#define EXPORT __attribute__((visibility("default")))
#endif

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

static void emit(Instance *inst, int status, const char *category, const char *message)
{
    fmi2CallbackLogger logger = (fmi2CallbackLogger)(size_t)inst->host[0];
    if (logger) logger(inst->host[1], inst->name, (fmi2Status)status, category, "%s", message);   /* data, never a format */
}

/* a line before an instance exists: to the host's logger, as data */
static void refuse_instantiate(const fmi2CallbackFunctions *functions, const char *shown, const char *format, ...)
{
    va_list args;
    char *line;
    if (functions == NULL || functions->logger == NULL) return;
    va_start(args, format);
    line = core_format(format, args);
    va_end(args);
    functions->logger(functions->componentEnvironment, shown, fmi2Error, "logStatusError", "%s",
                      line ? line : "fmi2Instantiate: out of memory");
    free(line);
}

/* the instance behind a host's pointer, or NULL (freed, foreign or NULL: nothing touched) */
static Instance *live(fmi2Component c) { return core_live(c) ? (Instance *)c : NULL; }

#define CALL(fn) ESO_CALL_##fn
#define INSTANCE_OR_ERROR Instance *inst = live(c); if (inst == NULL) return fmi2Error

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                      const fmi2String categories[])
{
    INSTANCE_OR_ERROR;
    (void)nCategories; (void)categories;
    if (!core_allowed(inst, CALL(fmi2SetDebugLogging))) return fmi2Error;
    inst->logging_on = loggingOn != 0;
    return fmi2OK;
}

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    void *host[4] = {NULL, NULL, NULL, NULL};
    const char *shown = host_shown_name(instanceName), *problem = host_name_problem(instanceName);
    Instance *inst;
    (void)fmuResourceLocation; (void)visible;   /* the native builds need no resources */
    if (functions) {
        host[0] = (void *)(size_t)functions->logger;
        host[1] = functions->componentEnvironment;
    }
    /* the checks and lines of the Python builds' layer, in its order */
    if (problem) { refuse_instantiate(functions, shown, problem, "fmi2Instantiate"); return NULL; }
    if (fmuType != fmi2CoSimulation) {
        refuse_instantiate(functions, shown, ESO_FMT_NOT_CO_SIMULATION, instanceName, "fmi2Instantiate", (int)fmuType);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_TOKEN) != 0) {
        refuse_instantiate(functions, shown, ESO_FMT_WRONG_TOKEN, instanceName, "fmi2Instantiate", "GUID",
                           fmuGUID ? fmuGUID : "(NULL)", MODEL_TOKEN);
        return NULL;
    }
    inst = core_instantiate(instanceName, emit, host, loggingOn != 0);
    if (inst == NULL) refuse_instantiate(functions, shown, "%s: fmi2Instantiate: out of memory (or too many instances)",
                                         instanceName);
    return inst;
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = live(c);
    if (inst) core_free(inst);   /* a second free finds nothing: harmless */
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    INSTANCE_OR_ERROR;
    (void)toleranceDefined; (void)tolerance;
    return (fmi2Status)core_setup(inst, CALL(fmi2SetupExperiment), startTime, stopTimeDefined != 0, stopTime);
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    INSTANCE_OR_ERROR;
    return (fmi2Status)core_enter_initialization(inst, CALL(fmi2EnterInitializationMode));
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    INSTANCE_OR_ERROR;
    return (fmi2Status)core_exit_initialization(inst, CALL(fmi2ExitInitializationMode));
}

EXPORT fmi2Status fmi2Terminate(fmi2Component c)
{
    INSTANCE_OR_ERROR;
    return (fmi2Status)core_terminate(inst, CALL(fmi2Terminate));
}

EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    INSTANCE_OR_ERROR;
    inst->last_step = CORE_OK;   /* no doStep since */
    return (fmi2Status)core_reset(inst, CALL(fmi2Reset));
}

/* ---- values ------------------------------------------------------------------------------------ */
EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    INSTANCE_OR_ERROR;
    return (fmi2Status)core_get(inst, CALL(fmi2GetReal), ESO_REAL, vr, nvr, value, NULL);
}

EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    INSTANCE_OR_ERROR;
    return (fmi2Status)core_get(inst, CALL(fmi2GetInteger), ESO_INTEGER, vr, nvr, NULL, value);
}

EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    INSTANCE_OR_ERROR;
    return (fmi2Status)core_get(inst, CALL(fmi2GetBoolean), ESO_BOOLEAN, vr, nvr, NULL, value);
}

EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    INSTANCE_OR_ERROR;
    (void)value;
    if (!core_allowed(inst, CALL(fmi2GetString))) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    core_log(inst, CORE_ERROR, ESO_FMT_UNKNOWN_VR, inst->name, "fmi2GetString", vr[0], "String", "none");
    return fmi2Error;
}

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    INSTANCE_OR_ERROR;
    return (fmi2Status)core_set(inst, CALL(fmi2SetReal), ESO_REAL, vr, nvr, value, NULL);
}

EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Integer value[])
{
    INSTANCE_OR_ERROR;
    return (fmi2Status)core_set(inst, CALL(fmi2SetInteger), ESO_INTEGER, vr, nvr, NULL, value);
}

EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Boolean value[])
{
    INSTANCE_OR_ERROR;
    return (fmi2Status)core_set(inst, CALL(fmi2SetBoolean), ESO_BOOLEAN, vr, nvr, NULL, value);
}

EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    INSTANCE_OR_ERROR;
    (void)value;
    if (!core_allowed(inst, CALL(fmi2SetString))) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    core_log(inst, CORE_ERROR, ESO_FMT_UNKNOWN_VR, inst->name, "fmi2SetString", vr[0], "String", "none");
    return fmi2Error;
}

/* ---- FMU state (fmu_core.c: copies of the instance's data, in a registry of live states) ---- */
EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    void *state;
    INSTANCE_OR_ERROR;
    if (!core_allowed(inst, CALL(fmi2GetFMUstate)) || FMUstate == NULL) return fmi2Error;
    state = core_get_state(inst, *FMUstate, "fmi2GetFMUstate");
    if (state == NULL) return fmi2Error;
    *FMUstate = state;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    INSTANCE_OR_ERROR;
    if (!core_allowed(inst, CALL(fmi2SetFMUstate))) return fmi2Error;
    return (fmi2Status)core_set_state(inst, FMUstate, "fmi2SetFMUstate");
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    int status;
    INSTANCE_OR_ERROR;
    if (!core_allowed(inst, CALL(fmi2FreeFMUstate))) return fmi2Error;
    if (FMUstate == NULL) return fmi2OK;
    status = core_free_state(inst, *FMUstate, "fmi2FreeFMUstate");
    if (status == CORE_OK) *FMUstate = NULL;
    return (fmi2Status)status;
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    INSTANCE_OR_ERROR;
    (void)FMUstate;
    if (!core_allowed(inst, CALL(fmi2SerializedFMUstateSize)) || size == NULL) return fmi2Error;
    *size = core_serialized_size(inst);
    return fmi2OK;
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    INSTANCE_OR_ERROR;
    if (!core_allowed(inst, CALL(fmi2SerializeFMUstate))) return fmi2Error;
    return (fmi2Status)core_serialize(inst, FMUstate, (unsigned char *)serializedState, size, "fmi2SerializeFMUstate");
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size, fmi2FMUstate *FMUstate)
{
    void *state;
    INSTANCE_OR_ERROR;
    if (!core_allowed(inst, CALL(fmi2DeSerializeFMUstate))) return fmi2Error;
    if (FMUstate == NULL) {
        core_log(inst, CORE_ERROR, ESO_FMT_NULL_ARGUMENT, inst->name, "fmi2DeSerializeFMUstate", "FMUstate");
        return fmi2Error;
    }
    state = core_deserialize(inst, (const unsigned char *)serializedState, size, "fmi2DeSerializeFMUstate");
    if (state == NULL) return fmi2Error;
    *FMUstate = state;   /* a new state: the one passed in, if any, stays the host's to free */
    return fmi2OK;
}

/* ---- what these FMUs do not provide ------------------------------------------------------------- */
static fmi2Status not_provided(fmi2Component c, int call, const char *what)
{
    INSTANCE_OR_ERROR;
    if (!core_allowed(inst, call)) return fmi2Error;
    core_log(inst, CORE_ERROR, "%s: %s: %s", inst->name, eso_calls[call].name, what);
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                               size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                               size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return not_provided(c, CALL(fmi2GetDirectionalDerivative), "directional derivatives are not provided "
                        "(providesDirectionalDerivative is false)");
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return not_provided(c, CALL(fmi2SetRealInputDerivatives), "input derivatives are not used "
                        "(maxOutputDerivativeOrder and canInterpolateInputs are 0/false)");
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return not_provided(c, CALL(fmi2GetRealOutputDerivatives), "output derivatives are not provided "
                        "(maxOutputDerivativeOrder is 0)");
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                             fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    INSTANCE_OR_ERROR;
    (void)noSetFMUStatePriorToCurrentPoint;
    inst->last_step = core_do_step(inst, CALL(fmi2DoStep), currentCommunicationPoint, communicationStepSize);
    return (fmi2Status)inst->last_step;
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component c)
{
    INSTANCE_OR_ERROR;
    core_allowed(inst, CALL(fmi2CancelStep));   /* never allowed: doStep is synchronous */
    return fmi2Error;
}

/* answered alike in every build (host_args.h) */
static fmi2Status status_query(fmi2Component c, int call, int query, fmi2StatusKind kind, void *value)
{
    INSTANCE_OR_ERROR;
    if (!core_allowed(inst, call)) return fmi2Error;
    if (value == NULL) {
        core_log(inst, CORE_ERROR, ESO_FMT_NULL_ARGUMENT, inst->name, eso_calls[call].name, "value");
        return fmi2Error;
    }
    if (host_status_answer(query, (int)kind, inst->last_step, core_machine(inst)->t_end, value)) return fmi2OK;
    core_log(inst, CORE_DISCARD, ESO_FMT_STATUS_KIND_NOT_PROVIDED, inst->name, eso_calls[call].name, (int)kind,
             ESO_STATUS_KINDS_PROVIDED);
    return fmi2Discard;
}

EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    return status_query(c, CALL(fmi2GetStatus), HOST_GET_STATUS, s, value);
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    return status_query(c, CALL(fmi2GetRealStatus), HOST_GET_REAL_STATUS, s, value);
}

EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    return status_query(c, CALL(fmi2GetIntegerStatus), HOST_GET_INTEGER_STATUS, s, value);
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    return status_query(c, CALL(fmi2GetBooleanStatus), HOST_GET_BOOLEAN_STATUS, s, value);
}

EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    return status_query(c, CALL(fmi2GetStringStatus), HOST_GET_STRING_STATUS, s, value);
}
