/* The FMI 3.0 Co-Simulation functions of our native FMUs, over fmu_core.c (the twin of
 * fmi2.c). Types declared here with the ABI of fmi3PlatformTypes.h / fmi3FunctionTypes.h.
 * Model Exchange, Scheduled Execution, clocks and Event Mode are not provided: those
 * functions exist (hosts resolve them all) and return fmi3Error with one logged line. */
#include <stdint.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include "fmu_core.h"
#include "host_args.h"

#if ESO_FMI_VERSION != 3
#error fmi3.c needs the FMI 3 tables (ctables --fmi 3)
#endif

#if defined(_WIN32)
#define EXPORT __declspec(dllexport)
#else
#define EXPORT __attribute__((visibility("default")))
#endif

typedef void *fmi3Instance;
typedef void *fmi3InstanceEnvironment;
typedef void *fmi3FMUState;
typedef uint32_t fmi3ValueReference;
typedef float fmi3Float32;
typedef double fmi3Float64;
typedef int8_t fmi3Int8;
typedef uint8_t fmi3UInt8;
typedef int16_t fmi3Int16;
typedef uint16_t fmi3UInt16;
typedef int32_t fmi3Int32;
typedef uint32_t fmi3UInt32;
typedef int64_t fmi3Int64;
typedef uint64_t fmi3UInt64;
typedef _Bool fmi3Boolean;
typedef char fmi3Char;
typedef const fmi3Char *fmi3String;
typedef uint8_t fmi3Byte;
typedef const fmi3Byte *fmi3Binary;
typedef _Bool fmi3Clock;
typedef enum { fmi3OK, fmi3Warning, fmi3Discard, fmi3Error, fmi3Fatal } fmi3Status;
typedef enum { fmi3IntervalNotYetKnown, fmi3IntervalUnchanged, fmi3IntervalChanged } fmi3IntervalQualifier;
typedef enum { fmi3Independent, fmi3Constant, fmi3Fixed, fmi3Tunable, fmi3Discrete, fmi3Dependent } fmi3DependencyKind;
typedef void (*fmi3LogMessageCallback)(fmi3InstanceEnvironment, fmi3Status, fmi3String, fmi3String);
typedef void (*fmi3IntermediateUpdateCallback)(fmi3InstanceEnvironment, fmi3Float64, fmi3Boolean, fmi3Boolean,
                                               fmi3Boolean, fmi3Boolean, fmi3Boolean *, fmi3Float64 *);
typedef void (*fmi3ClockUpdateCallback)(fmi3InstanceEnvironment);
typedef void (*fmi3LockPreemptionCallback)(void);
typedef void (*fmi3UnlockPreemptionCallback)(void);

static void emit(Instance *inst, int status, const char *category, const char *message)
{
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)(size_t)inst->host[0];
    if (logger) logger(inst->host[1], (fmi3Status)status, category, message);
}

/* a line before an instance exists, to the host's logger */
static void refuse_instantiate(fmi3LogMessageCallback logger, fmi3InstanceEnvironment env, const char *format, ...)
{
    va_list args;
    char *line;
    if (logger == NULL) return;
    va_start(args, format);
    line = core_format(format, args);
    va_end(args);
    logger(env, fmi3Error, "logStatusError", line ? line : "fmi3InstantiateCoSimulation: out of memory");
    free(line);
}

static Instance *live(fmi3Instance c) { return core_live(c) ? (Instance *)c : NULL; }

#define CALL(fn) ESO_CALL_##fn
#define INSTANCE_OR_ERROR Instance *inst = live(c); if (inst == NULL) return fmi3Error

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }

EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                                      const fmi3String categories[])
{
    INSTANCE_OR_ERROR;
    (void)nCategories; (void)categories;
    if (!core_allowed(inst, CALL(fmi3SetDebugLogging))) return fmi3Error;
    inst->logging_on = loggingOn;
    return fmi3OK;
}

EXPORT fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference requiredIntermediateVariables[], size_t nRequiredIntermediateVariables,
    fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
    fmi3IntermediateUpdateCallback intermediateUpdate)
{
    void *host[4] = {(void *)(size_t)logMessage, instanceEnvironment, NULL, NULL};
    const char *problem = host_name_problem(instanceName), *fn = "fmi3InstantiateCoSimulation";
    Instance *inst;
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    /* the checks and lines of the Python builds' layer, in its order */
    if (problem) { refuse_instantiate(logMessage, instanceEnvironment, problem, fn); return NULL; }
    if (instantiationToken == NULL || strcmp(instantiationToken, MODEL_TOKEN) != 0) {
        refuse_instantiate(logMessage, instanceEnvironment, ESO_FMT_WRONG_TOKEN, instanceName, fn, "instantiationToken",
                           instantiationToken ? instantiationToken : "(NULL)", MODEL_TOKEN);
        return NULL;
    }
    if (eventModeUsed) {
        refuse_instantiate(logMessage, instanceEnvironment, ESO_FMT_NO_EVENT_MODE, instanceName, fn);
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0 && requiredIntermediateVariables == NULL) {
        refuse_instantiate(logMessage, instanceEnvironment, ESO_FMT_REQUIRED_NULL, instanceName, fn,
                           nRequiredIntermediateVariables);
        return NULL;
    }
    inst = core_instantiate(instanceName, emit, host, loggingOn);
    if (inst == NULL)
        refuse_instantiate(logMessage, instanceEnvironment, "%s: %s: out of memory (or too many instances)",
                           instanceName, fn);
    return inst;
}

EXPORT fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                                 fmi3String resourcePath, fmi3Boolean visible,
                                                 fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                                 fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   ESO_ONLY_CO_SIMULATION("fmi3InstantiateModelExchange"));
    return NULL;
}

EXPORT fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
    fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lockPreemption,
    fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   ESO_ONLY_CO_SIMULATION("fmi3InstantiateScheduledExecution"));
    return NULL;
}

EXPORT void fmi3FreeInstance(fmi3Instance c)
{
    Instance *inst = live(c);
    if (inst) core_free(inst);
}

EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                              fmi3Float64 startTime, fmi3Boolean stopTimeDefined,
                                              fmi3Float64 stopTime)
{
    int status;
    INSTANCE_OR_ERROR;
    (void)toleranceDefined; (void)tolerance;
    if (!core_allowed(inst, CALL(fmi3EnterInitializationMode))) return fmi3Error;
    status = core_setup(inst, CALL(fmi3EnterInitializationMode), startTime, stopTimeDefined, stopTime);
    if (status != CORE_OK) return (fmi3Status)status;
    return (fmi3Status)core_enter_initialization(inst, CALL(fmi3EnterInitializationMode));
}

EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance c)
{
    INSTANCE_OR_ERROR;
    return (fmi3Status)core_exit_initialization(inst, CALL(fmi3ExitInitializationMode));
}

EXPORT fmi3Status fmi3Terminate(fmi3Instance c)
{
    INSTANCE_OR_ERROR;
    return (fmi3Status)core_terminate(inst, CALL(fmi3Terminate));
}

EXPORT fmi3Status fmi3Reset(fmi3Instance c)
{
    INSTANCE_OR_ERROR;
    return (fmi3Status)core_reset(inst, CALL(fmi3Reset));
}

/* ---- values ---------------------------------------------------------------------------------------- */
EXPORT fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                                 size_t nValues)
{
    INSTANCE_OR_ERROR;
    (void)nValues;
    return (fmi3Status)core_get(inst, CALL(fmi3GetFloat64), ESO_REAL, vr, nvr, values, NULL);
}

EXPORT fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                 const fmi3Float64 values[], size_t nValues)
{
    INSTANCE_OR_ERROR;
    (void)nValues;
    return (fmi3Status)core_set(inst, CALL(fmi3SetFloat64), ESO_REAL, vr, nvr, values, NULL);
}

EXPORT fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                               size_t nValues)
{
    INSTANCE_OR_ERROR;
    (void)nValues;
    return (fmi3Status)core_get(inst, CALL(fmi3GetInt32), ESO_INTEGER, vr, nvr, NULL, (int *)values);
}

EXPORT fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                               size_t nValues)
{
    INSTANCE_OR_ERROR;
    (void)nValues;
    return (fmi3Status)core_set(inst, CALL(fmi3SetInt32), ESO_INTEGER, vr, nvr, NULL, (const int *)values);
}

EXPORT fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                                 size_t nValues)
{
    int status, *ints;
    size_t k;
    INSTANCE_OR_ERROR;
    (void)nValues;
    ints = (int *)calloc(nvr ? nvr : 1, sizeof(int));
    if (ints == NULL) return fmi3Error;
    status = core_get(inst, CALL(fmi3GetBoolean), ESO_BOOLEAN, vr, nvr, NULL, ints);
    if (status == CORE_OK)
        for (k = 0; k < nvr; k++) values[k] = ints[k] != 0;
    free(ints);
    return (fmi3Status)status;
}

EXPORT fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                 const fmi3Boolean values[], size_t nValues)
{
    int status, *ints;
    size_t k;
    INSTANCE_OR_ERROR;
    (void)nValues;
    ints = (int *)calloc(nvr ? nvr : 1, sizeof(int));
    if (ints == NULL) return fmi3Error;
    for (k = 0; k < nvr; k++) ints[k] = values[k] ? 1 : 0;
    status = core_set(inst, CALL(fmi3SetBoolean), ESO_BOOLEAN, vr, nvr, NULL, ints);
    free(ints);
    return (fmi3Status)status;
}

/* types of which these FMUs have no variables: allowed or not by state, then unknown references */
static fmi3Status no_variables(fmi3Instance c, int call, const char *type, const fmi3ValueReference vr[], size_t nvr)
{
    INSTANCE_OR_ERROR;
    if (!core_allowed(inst, call)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    core_log(inst, CORE_ERROR, ESO_FMT_UNKNOWN_VR, inst->name, eso_calls[call].name, vr[0], type, "none");
    return fmi3Error;
}

#define NO_VARIABLES(T, CT)                                                                                     \
    EXPORT fmi3Status fmi3Get##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, CT values[],        \
                                 size_t nValues)                                                                \
    { (void)values; (void)nValues; return no_variables(c, CALL(fmi3Get##T), #T, vr, nvr); }                    \
    EXPORT fmi3Status fmi3Set##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const CT values[],  \
                                 size_t nValues)                                                                \
    { (void)values; (void)nValues; return no_variables(c, CALL(fmi3Set##T), #T, vr, nvr); }

NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
NO_VARIABLES(UInt32, fmi3UInt32)
NO_VARIABLES(Int64, fmi3Int64)
NO_VARIABLES(UInt64, fmi3UInt64)
NO_VARIABLES(String, fmi3String)

EXPORT fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                                fmi3Binary values[], size_t nValues)
{
    (void)valueSizes; (void)values; (void)nValues;
    return no_variables(c, CALL(fmi3GetBinary), "Binary", vr, nvr);
}

EXPORT fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)valueSizes; (void)values; (void)nValues;
    return no_variables(c, CALL(fmi3SetBinary), "Binary", vr, nvr);
}

EXPORT fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
{
    (void)values;
    return no_variables(c, CALL(fmi3GetClock), "Clock", vr, nvr);
}

EXPORT fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
{
    (void)values;
    return no_variables(c, CALL(fmi3SetClock), "Clock", vr, nvr);
}

/* ---- FMU state (fmu_core.c: copies of the instance's data, in a registry of live states) ---- */
EXPORT fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *FMUState)
{
    void *state;
    INSTANCE_OR_ERROR;
    if (!core_allowed(inst, CALL(fmi3GetFMUState)) || FMUState == NULL) return fmi3Error;
    state = core_get_state(inst, *FMUState, "fmi3GetFMUState");
    if (state == NULL) return fmi3Error;
    *FMUState = state;
    return fmi3OK;
}

EXPORT fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState)
{
    INSTANCE_OR_ERROR;
    if (!core_allowed(inst, CALL(fmi3SetFMUState))) return fmi3Error;
    return (fmi3Status)core_set_state(inst, FMUState, "fmi3SetFMUState");
}

EXPORT fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState)
{
    int status;
    INSTANCE_OR_ERROR;
    if (!core_allowed(inst, CALL(fmi3FreeFMUState))) return fmi3Error;
    if (FMUState == NULL) return fmi3OK;
    status = core_free_state(inst, *FMUState, "fmi3FreeFMUState");
    if (status == CORE_OK) *FMUState = NULL;
    return (fmi3Status)status;
}

EXPORT fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState, size_t *size)
{
    INSTANCE_OR_ERROR;
    (void)FMUState;
    if (!core_allowed(inst, CALL(fmi3SerializedFMUStateSize)) || size == NULL) return fmi3Error;
    *size = core_serialized_size(inst);
    return fmi3OK;
}

EXPORT fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size)
{
    INSTANCE_OR_ERROR;
    if (!core_allowed(inst, CALL(fmi3SerializeFMUState))) return fmi3Error;
    return (fmi3Status)core_serialize(inst, FMUState, (unsigned char *)serializedState, size, "fmi3SerializeFMUState");
}

EXPORT fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[], size_t size, fmi3FMUState *FMUState)
{
    void *state;
    INSTANCE_OR_ERROR;
    if (!core_allowed(inst, CALL(fmi3DeserializeFMUState))) return fmi3Error;
    if (FMUState == NULL) {
        core_log(inst, CORE_ERROR, ESO_FMT_NULL_ARGUMENT, inst->name, "fmi3DeserializeFMUState", "FMUState");
        return fmi3Error;
    }
    state = core_deserialize(inst, (const unsigned char *)serializedState, size, "fmi3DeserializeFMUState");
    if (state == NULL) return fmi3Error;
    *FMUState = state;   /* a new state: the one passed in, if any, stays the host's to free */
    return fmi3OK;
}

/* ---- stepping -------------------------------------------------------------------------------------- */
EXPORT fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint,
                             fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                             fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                             fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    int status;
    INSTANCE_OR_ERROR;
    (void)noSetFMUStatePriorToCurrentPoint;
    status = core_do_step(inst, CALL(fmi3DoStep), currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = 0;
    if (terminateSimulation) *terminateSimulation = status == CORE_DISCARD;   /* rules.STATUS_KINDS */
    if (earlyReturn) *earlyReturn = 0;
    if (lastSuccessfulTime)
        *lastSuccessfulTime = status == CORE_OK ? core_machine(inst)->t_end : currentCommunicationPoint;
    return (fmi3Status)status;
}

/* ---- refused: what a Co-Simulation FMU without events, clocks, derivatives does not do ------------ */
static fmi3Status refused(fmi3Instance c, int call, const char *why)
{
    INSTANCE_OR_ERROR;
    if (call >= 0 && !core_allowed(inst, call)) return fmi3Error;
    core_log(inst, CORE_ERROR, "%s: %s", inst->name, why);
    return fmi3Error;
}

#define UNPROVIDED(name) -1, #name " is not provided by this Co-Simulation FMU"

EXPORT fmi3Status fmi3EnterEventMode(fmi3Instance c) { return refused(c, CALL(fmi3EnterEventMode), "fmi3EnterEventMode: no Event Mode"); }
EXPORT fmi3Status fmi3EnterStepMode(fmi3Instance c) { return refused(c, CALL(fmi3EnterStepMode), "fmi3EnterStepMode: no Event Mode"); }
EXPORT fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) { return refused(c, CALL(fmi3EnterConfigurationMode), "fmi3EnterConfigurationMode: no structural parameters"); }
EXPORT fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) { return refused(c, CALL(fmi3ExitConfigurationMode), "fmi3ExitConfigurationMode: no structural parameters"); }

EXPORT fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n)
{ (void)vr; (void)n; return refused(c, UNPROVIDED(fmi3GetNumberOfVariableDependencies)); }
EXPORT fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent, size_t a[],
                                              fmi3ValueReference b[], size_t d[], fmi3DependencyKind k[], size_t n)
{ (void)dependent; (void)a; (void)b; (void)d; (void)k; (void)n; return refused(c, UNPROVIDED(fmi3GetVariableDependencies)); }
EXPORT fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                               const fmi3ValueReference k[], size_t nk, const fmi3Float64 s[],
                                               size_t ns, fmi3Float64 r[], size_t nr)
{ (void)u; (void)nu; (void)k; (void)nk; (void)s; (void)ns; (void)r; (void)nr;
  return refused(c, CALL(fmi3GetDirectionalDerivative), "fmi3GetDirectionalDerivative: providesDirectionalDerivatives is false"); }
EXPORT fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                           const fmi3ValueReference k[], size_t nk, const fmi3Float64 s[],
                                           size_t ns, fmi3Float64 r[], size_t nr)
{ (void)u; (void)nu; (void)k; (void)nk; (void)s; (void)ns; (void)r; (void)nr;
  return refused(c, CALL(fmi3GetAdjointDerivative), "fmi3GetAdjointDerivative: providesAdjointDerivatives is false"); }
EXPORT fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                           const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
{ (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
  return refused(c, CALL(fmi3GetOutputDerivatives), "fmi3GetOutputDerivatives: maxOutputDerivativeOrder is 0"); }
EXPORT fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                         fmi3Float64 i[], fmi3IntervalQualifier q[])
{ (void)vr; (void)nvr; (void)i; (void)q; return refused(c, UNPROVIDED(fmi3GetIntervalDecimal)); }
EXPORT fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                          fmi3UInt64 a[], fmi3UInt64 b[], fmi3IntervalQualifier q[])
{ (void)vr; (void)nvr; (void)a; (void)b; (void)q; return refused(c, UNPROVIDED(fmi3GetIntervalFraction)); }
EXPORT fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 s[])
{ (void)vr; (void)nvr; (void)s; return refused(c, UNPROVIDED(fmi3GetShiftDecimal)); }
EXPORT fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 a[],
                                       fmi3UInt64 b[])
{ (void)vr; (void)nvr; (void)a; (void)b; return refused(c, UNPROVIDED(fmi3GetShiftFraction)); }
EXPORT fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                         const fmi3Float64 i[])
{ (void)vr; (void)nvr; (void)i; return refused(c, UNPROVIDED(fmi3SetIntervalDecimal)); }
EXPORT fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                          const fmi3UInt64 a[], const fmi3UInt64 b[])
{ (void)vr; (void)nvr; (void)a; (void)b; return refused(c, UNPROVIDED(fmi3SetIntervalFraction)); }
EXPORT fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 s[])
{ (void)vr; (void)nvr; (void)s; return refused(c, UNPROVIDED(fmi3SetShiftDecimal)); }
EXPORT fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                       const fmi3UInt64 a[], const fmi3UInt64 b[])
{ (void)vr; (void)nvr; (void)a; (void)b; return refused(c, UNPROVIDED(fmi3SetShiftFraction)); }
EXPORT fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) { return refused(c, UNPROVIDED(fmi3EvaluateDiscreteStates)); }
EXPORT fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *a, fmi3Boolean *b, fmi3Boolean *d,
                                           fmi3Boolean *e, fmi3Boolean *f, fmi3Float64 *g)
{ (void)a; (void)b; (void)d; (void)e; (void)f; (void)g; return refused(c, UNPROVIDED(fmi3UpdateDiscreteStates)); }
EXPORT fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { return refused(c, UNPROVIDED(fmi3EnterContinuousTimeMode)); }
EXPORT fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean a, fmi3Boolean *b, fmi3Boolean *d)
{ (void)a; (void)b; (void)d; return refused(c, UNPROVIDED(fmi3CompletedIntegratorStep)); }
EXPORT fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t) { (void)t; return refused(c, UNPROVIDED(fmi3SetTime)); }
EXPORT fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n)
{ (void)x; (void)n; return refused(c, UNPROVIDED(fmi3SetContinuousStates)); }
EXPORT fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 x[], size_t n)
{ (void)x; (void)n; return refused(c, UNPROVIDED(fmi3GetContinuousStateDerivatives)); }
EXPORT fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 x[], size_t n)
{ (void)x; (void)n; return refused(c, UNPROVIDED(fmi3GetEventIndicators)); }
EXPORT fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n)
{ (void)x; (void)n; return refused(c, UNPROVIDED(fmi3GetContinuousStates)); }
EXPORT fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n)
{ (void)x; (void)n; return refused(c, UNPROVIDED(fmi3GetNominalsOfContinuousStates)); }
EXPORT fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n)
{ (void)n; return refused(c, CALL(fmi3GetNumberOfEventIndicators), "fmi3GetNumberOfEventIndicators: Model Exchange only"); }
EXPORT fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n)
{ (void)n; return refused(c, CALL(fmi3GetNumberOfContinuousStates), "fmi3GetNumberOfContinuousStates: Model Exchange only"); }
EXPORT fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clock, fmi3Float64 t)
{ (void)clock; (void)t; return refused(c, UNPROVIDED(fmi3ActivateModelPartition)); }
