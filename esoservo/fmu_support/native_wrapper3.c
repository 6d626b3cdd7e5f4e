/*
 * native_wrapper3.c - the FMI 3.0 layer of binaries/x86_64-linux/<id>.so of a pythonfmu3 FMU:
 * the FMI 3.0 functions, checked by the state machine of native_core.c and forwarded to
 * pythonfmu3's own library, which ships unmodified beside it as <id>_pythonfmu3.so. See
 * native_core.c (libpython for native hosts, registries, logger, checks) and NATIVE.md.
 *
 * What pythonfmu3 0.3.4 does (its cppfmu fmi_functions.cpp, PySlaveInstance.cpp) and why this
 * layer exists: every call but doStep returns fmi3OK whatever the Python side logs (so refused
 * writes, unknown value references and calls in the wrong state would return fmi3OK); the
 * instantiationToken is not checked; its logger passes its own Component as the instance
 * environment and drops messages of categories not enabled, errors too; fmi3DoStep leaves its
 * output arguments unwritten; a dozen functions (the other types' getters and setters, Model
 * Exchange, clocks, fmi3InstantiateModelExchange, ...) throw a C++ exception through the C
 * interface, which aborts the host. Here, every FMI 3.0 function exists; only what pythonfmu3
 * implements soundly is forwarded, after the checks; the rest is refused with one line.
 */
#define _GNU_SOURCE
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "native_core.h"

#if ESO_FMI_VERSION != 3
#error native_wrapper3.c needs the FMI 3 tables (ctables --fmi 3)
#endif
#ifndef NATIVE_GUID            /* the modelDescription.xml's instantiationToken */
#define NATIVE_GUID ""
#endif

/* FMI 3.0 types (fmi3PlatformTypes.h, fmi3FunctionTypes.h) */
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
typedef bool fmi3Boolean;
typedef char fmi3Char;
typedef const fmi3Char *fmi3String;
typedef uint8_t fmi3Byte;
typedef const fmi3Byte *fmi3Binary;
typedef bool fmi3Clock;
typedef enum { fmi3OK, fmi3Warning, fmi3Discard, fmi3Error, fmi3Fatal } fmi3Status;
typedef enum { fmi3IntervalNotYetKnown, fmi3IntervalUnchanged, fmi3IntervalChanged } fmi3IntervalQualifier;
typedef enum { fmi3Independent, fmi3Constant, fmi3Fixed, fmi3Tunable, fmi3Discrete, fmi3Dependent } fmi3DependencyKind;
typedef void (*fmi3LogMessageCallback)(fmi3InstanceEnvironment, fmi3Status, fmi3String, fmi3String);
typedef void (*fmi3IntermediateUpdateCallback)(fmi3InstanceEnvironment, fmi3Float64, fmi3Boolean, fmi3Boolean,
                                               fmi3Boolean, fmi3Boolean, fmi3Boolean *, fmi3Float64 *);
typedef void (*fmi3ClockUpdateCallback)(fmi3InstanceEnvironment);
typedef void (*fmi3LockPreemptionCallback)(void);
typedef void (*fmi3UnlockPreemptionCallback)(void);

/* ---- the functions pythonfmu3 implements soundly: forwarded -------------------------------- */
#define FMI3_FORWARDED(X) \
    X(fmi3InstantiateCoSimulation) X(fmi3FreeInstance) X(fmi3EnterInitializationMode) \
    X(fmi3ExitInitializationMode) X(fmi3Terminate) X(fmi3Reset) \
    X(fmi3GetFloat64) X(fmi3GetInt32) X(fmi3GetBoolean) X(fmi3GetString) \
    X(fmi3SetFloat64) X(fmi3SetInt32) X(fmi3SetBoolean) X(fmi3SetString) \
    X(fmi3GetFMUState) X(fmi3SetFMUState) X(fmi3FreeFMUState) X(fmi3SerializedFMUStateSize) \
    X(fmi3SerializeFMUState) X(fmi3DeserializeFMUState) X(fmi3DoStep)

EXPORT fmi3Instance fmi3InstantiateCoSimulation(fmi3String, fmi3String, fmi3String, fmi3Boolean, fmi3Boolean,
                                                fmi3Boolean, fmi3Boolean, const fmi3ValueReference[], size_t,
                                                fmi3InstanceEnvironment, fmi3LogMessageCallback,
                                                fmi3IntermediateUpdateCallback);
EXPORT void fmi3FreeInstance(fmi3Instance);
EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance, fmi3Boolean, fmi3Float64, fmi3Float64, fmi3Boolean,
                                              fmi3Float64);
EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance);
EXPORT fmi3Status fmi3Terminate(fmi3Instance);
EXPORT fmi3Status fmi3Reset(fmi3Instance);
EXPORT fmi3Status fmi3GetFloat64(fmi3Instance, const fmi3ValueReference[], size_t, fmi3Float64[], size_t);
EXPORT fmi3Status fmi3GetInt32(fmi3Instance, const fmi3ValueReference[], size_t, fmi3Int32[], size_t);
EXPORT fmi3Status fmi3GetBoolean(fmi3Instance, const fmi3ValueReference[], size_t, fmi3Boolean[], size_t);
EXPORT fmi3Status fmi3GetString(fmi3Instance, const fmi3ValueReference[], size_t, fmi3String[], size_t);
EXPORT fmi3Status fmi3SetFloat64(fmi3Instance, const fmi3ValueReference[], size_t, const fmi3Float64[], size_t);
EXPORT fmi3Status fmi3SetInt32(fmi3Instance, const fmi3ValueReference[], size_t, const fmi3Int32[], size_t);
EXPORT fmi3Status fmi3SetBoolean(fmi3Instance, const fmi3ValueReference[], size_t, const fmi3Boolean[], size_t);
EXPORT fmi3Status fmi3SetString(fmi3Instance, const fmi3ValueReference[], size_t, const fmi3String[], size_t);
EXPORT fmi3Status fmi3GetFMUState(fmi3Instance, fmi3FMUState *);
EXPORT fmi3Status fmi3SetFMUState(fmi3Instance, fmi3FMUState);
EXPORT fmi3Status fmi3FreeFMUState(fmi3Instance, fmi3FMUState *);
EXPORT fmi3Status fmi3SerializedFMUStateSize(fmi3Instance, fmi3FMUState, size_t *);
EXPORT fmi3Status fmi3SerializeFMUState(fmi3Instance, fmi3FMUState, fmi3Byte[], size_t);
EXPORT fmi3Status fmi3DeserializeFMUState(fmi3Instance, const fmi3Byte[], size_t, fmi3FMUState *);
EXPORT fmi3Status fmi3DoStep(fmi3Instance, fmi3Float64, fmi3Float64, fmi3Boolean, fmi3Boolean *, fmi3Boolean *,
                             fmi3Boolean *, fmi3Float64 *);

#define POINTER(n) static __typeof__(&n) o_##n;
FMI3_FORWARDED(POINTER)

__attribute__((constructor(300))) static void resolve_original(void)
{
#define RESOLVE(n) o_##n = (__typeof__(o_##n))core_symbol(#n);
    FMI3_FORWARDED(RESOLVE)
}

static void emit(Instance *w, int status, const char *category, const char *msg)
{
    ((fmi3LogMessageCallback)w->host_logger)(w->host_env, (fmi3Status)status, category, msg);
}

/* The logger pythonfmu3 calls, with its own Component as the environment: the instance is
   the one whose call is forwarded right now (or, outside calls, the one owning that Component). */
static void inner_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                         fmi3String message)
{
    Instance *w = core_calling ? core_calling : core_by_inner(env);
    if (w) core_inner_message(w, (int)status, category, message);
    else fprintf(stderr, "pythonfmu-native: %s\n", message ? message : "");
}

#define LIVE(fn) \
    Instance *w = core_find(c, #fn); \
    if (!w) return fmi3Error

#define CHECKED(fn) \
    LIVE(fn); \
    if (!core_allowed(w, ESO_CALL_##fn)) return fmi3Error

#define BEGIN(fn) \
    CHECKED(fn); \
    if (!o_##fn) return (fmi3Status)core_missing(w, #fn); \
    w->logged_error = 0; \
    core_calling = w

#define FINISH(fn, call) ((fmi3Status)core_finish(w, ESO_CALL_##fn, (int)(call)))

#define FORWARD(fn, ...) do { \
        BEGIN(fn); \
        return FINISH(fn, o_##fn(w->inner, ##__VA_ARGS__)); \
    } while (0)

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }

/* for messages before an instance exists */
static void say_to(fmi3LogMessageCallback logger, fmi3InstanceEnvironment env, fmi3Status status, const char *msg)
{
    if (logger) logger(env, status, core_category(status), msg);
    else fprintf(stderr, "pythonfmu-native: %s\n", msg);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String name, fmi3String token, fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
    fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed, const fmi3ValueReference required[],
    size_t nRequired, fmi3InstanceEnvironment env, fmi3LogMessageCallback logger,
    fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)intermediateUpdate;   /* never called: doStep never returns early */
    const char *shown = host_shown_name(name);
    if (*core_load_error || !o_fmi3InstantiateCoSimulation) {
        say_to(logger, env, fmi3Error, *core_load_error ? core_load_error
                                                       : "pythonfmu3's library has no fmi3InstantiateCoSimulation");
        return NULL;
    }
    if (*core_load_warning) say_to(logger, env, fmi3Warning, core_load_warning);
    Instance *w = core_new(shown, emit, (void *)logger, env, loggingOn);
    if (!w) {
        say_to(logger, env, fmi3Error, "fmi3InstantiateCoSimulation: out of memory");
        return NULL;
    }
    char *folder = NULL, *why = NULL;
    if (!core_check_name(w, "fmi3InstantiateCoSimulation", name)) goto refused;
    if (!token || strcmp(token, NATIVE_GUID) != 0) {
        core_say(w, CORE_ERROR, ESO_FMT_WRONG_TOKEN, name, "fmi3InstantiateCoSimulation", "instantiationToken",
                 token ? token : "(NULL)", NATIVE_GUID);
        goto refused;
    }
    if (eventModeUsed) {
        core_say(w, CORE_ERROR, ESO_FMT_NO_EVENT_MODE, name, "fmi3InstantiateCoSimulation");
        goto refused;
    }
    if (nRequired > 0 && !required) {
        core_say(w, CORE_ERROR, ESO_FMT_REQUIRED_NULL, name, "fmi3InstantiateCoSimulation", nRequired);
        goto refused;
    }
    folder = core_resources_folder(resourcePath, &why);
    if (!folder) {
        core_say(w, CORE_ERROR, "%s: fmi3InstantiateCoSimulation: %s", name, why ? why : "out of memory");
        free(why);
        goto refused;
    }
    /* pythonfmu3's logger drops debug messages unless logging is on: always on, we filter */
    core_calling = w;
    w->inner = o_fmi3InstantiateCoSimulation(name, token, folder, visible, true, false, earlyReturnAllowed,
                                             required, nRequired, w, inner_logger, NULL);
    core_calling = NULL;
    free(folder);
    if (!w->inner) {
        core_say(w, CORE_ERROR, "%s: fmi3InstantiateCoSimulation: pythonfmu3 could not create the instance "
                 "(see above)", name);
        goto refused;
    }
    core_register(w);
    return w;
refused:
    core_delete(w);
    return NULL;
}

EXPORT fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String resourcePath,
                                                 fmi3Boolean visible, fmi3Boolean loggingOn,
                                                 fmi3InstanceEnvironment env, fmi3LogMessageCallback logger)
{
    (void)name; (void)token; (void)resourcePath; (void)visible; (void)loggingOn;
    say_to(logger, env, fmi3Error, ESO_ONLY_CO_SIMULATION("fmi3InstantiateModelExchange"));
    return NULL;
}

EXPORT fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String name, fmi3String token, fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
    fmi3InstanceEnvironment env, fmi3LogMessageCallback logger, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)name; (void)token; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    say_to(logger, env, fmi3Error, ESO_ONLY_CO_SIMULATION("fmi3InstantiateScheduledExecution"));
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c)
{
    Instance *w = core_find(c, "fmi3FreeInstance");
    if (!w) return;   /* NULL, freed already, or not ours: nothing to do */
    SavedState *orphans = core_unregister(w);   /* FMU states the host did not free */
    core_calling = w;
    while (orphans) {
        SavedState *st = orphans;
        orphans = st->next;
        if (w->state != ESO_FATAL && o_fmi3FreeFMUState) o_fmi3FreeFMUState(w->inner, &st->inner);
        st->magic = 0;
        free(st);
    }
    /* After fmi3Fatal pythonfmu3 has released the Python objects but kept the pointers;
       deleting its instance would release them again. Leak it instead. */
    if (w->state != ESO_FATAL && o_fmi3FreeInstance) o_fmi3FreeInstance(w->inner);
    core_calling = NULL;
    core_delete(w);
}

EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[])
{
    CHECKED(fmi3SetDebugLogging);
    return (fmi3Status)core_set_logging(w, on, n, cat, "fmi3SetDebugLogging");
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDefined, fmi3Float64 tol,
                                       fmi3Float64 start, fmi3Boolean stopDefined, fmi3Float64 stop)
{
    BEGIN(fmi3EnterInitializationMode);
    if (core_experiment_refused(w, "fmi3EnterInitializationMode", start, stopDefined, stop)) {
        core_calling = NULL;
        return fmi3Error;
    }
    fmi3Status s = FINISH(fmi3EnterInitializationMode,
                          o_fmi3EnterInitializationMode(w->inner, tolDefined, tol, start, stopDefined, stop));
    if (s <= fmi3Warning) { w->start_time = w->t_end = start; w->t_end_known = 1; }   /* pythonfmu3 drops it: we check */
    return s;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { FORWARD(fmi3ExitInitializationMode); }
fmi3Status fmi3Terminate(fmi3Instance c) { FORWARD(fmi3Terminate); }

fmi3Status fmi3Reset(fmi3Instance c)
{
    BEGIN(fmi3Reset);
    fmi3Status s = FINISH(fmi3Reset, o_fmi3Reset(w->inner));
    if (s <= fmi3Warning) { w->start_time = w->t_end = 0.0; w->t_end_known = 0; }
    return s;
}

/* ---- values --------------------------------------------------------------------------------- */
/* our variables are scalars: nValues must be nValueReferences (pythonfmu3 reads nValues items) */
static int scalar_counts(Instance *w, const char *fn, size_t nvr, size_t n_values)
{
    if (nvr == n_values) return 1;
    core_say(w, CORE_ERROR, "%s: %s: nValues = %zu, but the %zu value references name scalar variables "
             "(nValues must be %zu)", w->name, fn, n_values, nvr, nvr);
    return 0;
}

#define GET_SET(fn, type, writing) do { \
        CHECKED(fn); \
        if (!scalar_counts(w, #fn, nvr, nValues) || !core_check_refs(w, #fn, vr, nvr, v, type, writing)) \
            return fmi3Error; \
        if (!o_##fn) return (fmi3Status)core_missing(w, #fn); \
        w->logged_error = 0; \
        core_calling = w; \
        return FINISH(fn, o_##fn(w->inner, vr, nvr, v, nValues)); \
    } while (0)

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 v[], size_t nValues)
{ GET_SET(fmi3GetFloat64, ESO_REAL, 0); }
fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 v[], size_t nValues)
{ GET_SET(fmi3GetInt32, ESO_INTEGER, 0); }
fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean v[], size_t nValues)
{ GET_SET(fmi3GetBoolean, ESO_BOOLEAN, 0); }
fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3String v[], size_t nValues)
{ GET_SET(fmi3GetString, ESO_STRING, 0); }
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 v[],
                          size_t nValues)
{ GET_SET(fmi3SetFloat64, ESO_REAL, 1); }
fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 v[], size_t nValues)
{ GET_SET(fmi3SetInt32, ESO_INTEGER, 1); }
fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean v[],
                          size_t nValues)
{ GET_SET(fmi3SetBoolean, ESO_BOOLEAN, 1); }
fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3String v[],
                         size_t nValues)
{ GET_SET(fmi3SetString, ESO_STRING, 1); }

/* the types of which this FMU has no variables (pythonfmu3 throws for most of them) */
#define NO_VARIABLES(T, CT) \
    EXPORT fmi3Status fmi3Get##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, CT v[], size_t nValues) \
    { (void)v; (void)nValues; CHECKED(fmi3Get##T); \
      return core_no_variables(w, "fmi3Get" #T, #T, vr, nvr) ? fmi3OK : fmi3Error; } \
    EXPORT fmi3Status fmi3Set##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const CT v[], \
                                 size_t nValues) \
    { (void)v; (void)nValues; CHECKED(fmi3Set##T); \
      return core_no_variables(w, "fmi3Set" #T, #T, vr, nvr) ? fmi3OK : fmi3Error; }

NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
NO_VARIABLES(UInt32, fmi3UInt32)
NO_VARIABLES(Int64, fmi3Int64)
NO_VARIABLES(UInt64, fmi3UInt64)

EXPORT fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t sizes[],
                                fmi3Binary v[], size_t nValues)
{
    (void)sizes; (void)v; (void)nValues;
    CHECKED(fmi3GetBinary);
    return core_no_variables(w, "fmi3GetBinary", "Binary", vr, nvr) ? fmi3OK : fmi3Error;
}

EXPORT fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t sizes[],
                                const fmi3Binary v[], size_t nValues)
{
    (void)sizes; (void)v; (void)nValues;
    CHECKED(fmi3SetBinary);
    return core_no_variables(w, "fmi3SetBinary", "Binary", vr, nvr) ? fmi3OK : fmi3Error;
}

EXPORT fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock v[])
{
    (void)v;
    CHECKED(fmi3GetClock);
    return core_no_variables(w, "fmi3GetClock", "Clock", vr, nvr) ? fmi3OK : fmi3Error;
}

EXPORT fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock v[])
{
    (void)v;
    CHECKED(fmi3SetClock);
    return core_no_variables(w, "fmi3SetClock", "Clock", vr, nvr) ? fmi3OK : fmi3Error;
}

/* ---- FMU states: pythonfmu3's plus the state machine's -------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *s)
{
    BEGIN(fmi3GetFMUState);
    core_calling = NULL;
    if (!s) { core_say(w, CORE_ERROR, "%s: fmi3GetFMUState: FMUState is NULL", w->name); return fmi3Error; }
    SavedState *st = *s ? core_saved(w, "fmi3GetFMUState", *s) : calloc(1, sizeof *st);
    if (!st) return fmi3Error;
    int fresh = *s == NULL;
    int state = w->state;
    fmi3FMUState inner = NULL;
    core_calling = w;
    fmi3Status r = FINISH(fmi3GetFMUState, o_fmi3GetFMUState(w->inner, &inner));
    if (r > fmi3Warning) { if (fresh) free(st); return r; }
    if (!fresh && st->inner && o_fmi3FreeFMUState) o_fmi3FreeFMUState(w->inner, &st->inner);  /* update in place */
    core_fill_state(st, w, inner, state);
    if (fresh) core_keep_state(st);
    *s = st;
    return r;
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState s)
{
    BEGIN(fmi3SetFMUState);
    core_calling = NULL;
    SavedState *st = core_saved(w, "fmi3SetFMUState", s);
    if (!st) return fmi3Error;
    core_calling = w;
    fmi3Status r = FINISH(fmi3SetFMUState, o_fmi3SetFMUState(w->inner, st->inner));
    if (r <= fmi3Warning) {
        w->state = st->state;
        w->start_time = st->start_time;
        w->t_end = st->t_end;
        w->t_end_known = st->t_end_known;
    }
    return r;
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *s)
{
    BEGIN(fmi3FreeFMUState);
    core_calling = NULL;
    if (!s || !*s) return fmi3OK;   /* FMI: nothing to free */
    SavedState *st = core_saved(w, "fmi3FreeFMUState", *s);
    if (!st) return fmi3Error;
    core_calling = w;
    fmi3Status r = FINISH(fmi3FreeFMUState, o_fmi3FreeFMUState(w->inner, &st->inner));
    core_drop_state(st);
    *s = NULL;
    return r;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState s, size_t *n)
{
    BEGIN(fmi3SerializedFMUStateSize);
    core_calling = NULL;
    SavedState *st = core_saved(w, "fmi3SerializedFMUStateSize", s);
    if (!st) return fmi3Error;
    if (!n) { core_say(w, CORE_ERROR, "%s: fmi3SerializedFMUStateSize: size is NULL", w->name); return fmi3Error; }
    size_t inner = 0;
    core_calling = w;
    fmi3Status r = FINISH(fmi3SerializedFMUStateSize, o_fmi3SerializedFMUStateSize(w->inner, st->inner, &inner));
    *n = inner;
    return r;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState s, fmi3Byte b[], size_t n)
{
    BEGIN(fmi3SerializeFMUState);
    core_calling = NULL;
    SavedState *st = core_saved(w, "fmi3SerializeFMUState", s);
    if (!st) return fmi3Error;
    size_t need = 0;
    if (o_fmi3SerializedFMUStateSize(w->inner, st->inner, &need) > fmi3Warning || !b || n < need) {
        core_say(w, CORE_ERROR, ESO_FMT_BUFFER_TOO_SMALL, w->name, "fmi3SerializeFMUState", b ? n : (size_t)0, need);
        return fmi3Error;
    }
    core_calling = w;
    fmi3Status r = FINISH(fmi3SerializeFMUState, o_fmi3SerializeFMUState(w->inner, st->inner, b, n));
    if (r <= fmi3Warning) core_patch_machine(st, (unsigned char *)b, need);
    return r;
}

/* The Python side checks every field at deserialization but cannot log there: a refused buffer
   comes back as a state whose bytes say why (table_logic._RefusedState); 1 after that line. */
static int python_refused(Instance *w, void *inner)
{
    size_t n = 0;
    int refused = 0;
    if (o_fmi3SerializedFMUStateSize(w->inner, inner, &n) > fmi3Warning || n > (1u << 20)) return 0;
    char *bytes = malloc(n ? n : 1);
    if (bytes && o_fmi3SerializeFMUState(w->inner, inner, (void *)bytes, n) <= fmi3Warning)
        refused = core_python_refusal(w, "fmi3DeserializeFMUState", bytes, n);
    free(bytes);
    return refused;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte b[], size_t n, fmi3FMUState *s)
{
    BEGIN(fmi3DeserializeFMUState);
    core_calling = NULL;
    SavedStateHeader h;
    if (!s) {
        core_say(w, CORE_ERROR, ESO_FMT_NULL_ARGUMENT, w->name, "fmi3DeserializeFMUState", "FMUState");
        return fmi3Error;
    }
    if (!core_state_header(w, "fmi3DeserializeFMUState", b, n, &h)) return fmi3Error;
    SavedState *st = calloc(1, sizeof *st);
    if (!st) return fmi3Error;
    int before = w->state;
    core_calling = w;
    fmi3Status r = FINISH(fmi3DeserializeFMUState, o_fmi3DeserializeFMUState(w->inner, b, n, &st->inner));
    if (r <= fmi3Warning && python_refused(w, st->inner)) r = fmi3Error;
    if (r > fmi3Warning) {   /* refused by the Python side (it says why): the instance is as it was */
        if (w->state != ESO_FATAL) {
            w->state = before;
            if (st->inner && o_fmi3FreeFMUState) o_fmi3FreeFMUState(w->inner, &st->inner);
        }
        free(st);
        return r;
    }
    core_fill_state(st, w, st->inner, h.state);
    st->start_time = h.start_time;
    st->t_end = (h.flags & SAVED_FLAG_T_END) ? h.t_end : h.start_time;
    st->t_end_known = (h.flags & SAVED_FLAG_T_END) != 0;
    core_keep_state(st);
    *s = st;
    return r;
}

/* ---- stepping ------------------------------------------------------------------------------- */
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    BEGIN(fmi3DoStep);
    core_calling = NULL;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) {
        core_say(w, CORE_ERROR, "%s: fmi3DoStep: eventHandlingNeeded, terminateSimulation, earlyReturn and "
                 "lastSuccessfulTime must point to variables of the host", w->name);
        return fmi3Error;
    }
    /* pythonfmu3 writes none of these: we do */
    *eventHandlingNeeded = false;
    *terminateSimulation = false;
    *earlyReturn = false;
    *lastSuccessfulTime = t;
    if (core_step_refused(w, "fmi3DoStep", t, h)) return fmi3Error;
    core_calling = w;
    bool e1 = false, e2 = false, e3 = false;
    double last = t;
    fmi3Status s = FINISH(fmi3DoStep, o_fmi3DoStep(w->inner, t, h, noSetPrior, &e1, &e2, &e3, &last));
    if (s <= fmi3Warning) {
        w->t_end = t + h;
        w->t_end_known = 1;
        *lastSuccessfulTime = t + h;
    }
    *terminateSimulation = s == fmi3Discard;   /* this step cannot be taken as asked (rules.STATUS_KINDS) */
    return s;
}

/* ---- what a Co-Simulation FMU without events, clocks or derivatives does not do ------------- */
/* in rules.FMI3_CS: refused by state (never allowed), or allowed and refused here with why */
#define REFUSED(fn, why) do { \
        CHECKED(fn); \
        core_say(w, CORE_ERROR, "%s: " #fn ": %s", w->name, why); \
        return fmi3Error; \
    } while (0)
/* not Co-Simulation functions at all */
#define UNPROVIDED(fn) do { \
        LIVE(fn); \
        core_say(w, CORE_ERROR, "%s: " #fn " is not provided by this Co-Simulation FMU", w->name); \
        return fmi3Error; \
    } while (0)

EXPORT fmi3Status fmi3EnterEventMode(fmi3Instance c) { REFUSED(fmi3EnterEventMode, "no Event Mode"); }
EXPORT fmi3Status fmi3EnterStepMode(fmi3Instance c) { REFUSED(fmi3EnterStepMode, "no Event Mode"); }
EXPORT fmi3Status fmi3EnterConfigurationMode(fmi3Instance c)
{ REFUSED(fmi3EnterConfigurationMode, "no structural parameters"); }
EXPORT fmi3Status fmi3ExitConfigurationMode(fmi3Instance c)
{ REFUSED(fmi3ExitConfigurationMode, "no structural parameters"); }
EXPORT fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n)
{ (void)n; REFUSED(fmi3GetNumberOfEventIndicators, "Model Exchange only"); }
EXPORT fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n)
{ (void)n; REFUSED(fmi3GetNumberOfContinuousStates, "Model Exchange only"); }
EXPORT fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                               const fmi3ValueReference k[], size_t nk, const fmi3Float64 s[],
                                               size_t ns, fmi3Float64 r[], size_t nr)
{
    (void)u; (void)nu; (void)k; (void)nk; (void)s; (void)ns; (void)r; (void)nr;
    REFUSED(fmi3GetDirectionalDerivative, "providesDirectionalDerivatives is false");
}
EXPORT fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                           const fmi3ValueReference k[], size_t nk, const fmi3Float64 s[],
                                           size_t ns, fmi3Float64 r[], size_t nr)
{
    (void)u; (void)nu; (void)k; (void)nk; (void)s; (void)ns; (void)r; (void)nr;
    REFUSED(fmi3GetAdjointDerivative, "providesAdjointDerivatives is false");
}
EXPORT fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                           const fmi3Int32 orders[], fmi3Float64 v[], size_t nValues)
{
    (void)vr; (void)nvr; (void)orders; (void)v; (void)nValues;
    REFUSED(fmi3GetOutputDerivatives, "maxOutputDerivativeOrder is 0");
}

EXPORT fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n)
{ (void)vr; (void)n; UNPROVIDED(fmi3GetNumberOfVariableDependencies); }
EXPORT fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent, size_t a[],
                                              fmi3ValueReference b[], size_t d[], fmi3DependencyKind k[], size_t n)
{ (void)dependent; (void)a; (void)b; (void)d; (void)k; (void)n; UNPROVIDED(fmi3GetVariableDependencies); }
EXPORT fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                         fmi3Float64 i[], fmi3IntervalQualifier q[])
{ (void)vr; (void)nvr; (void)i; (void)q; UNPROVIDED(fmi3GetIntervalDecimal); }
EXPORT fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                          fmi3UInt64 a[], fmi3UInt64 b[], fmi3IntervalQualifier q[])
{ (void)vr; (void)nvr; (void)a; (void)b; (void)q; UNPROVIDED(fmi3GetIntervalFraction); }
EXPORT fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 s[])
{ (void)vr; (void)nvr; (void)s; UNPROVIDED(fmi3GetShiftDecimal); }
EXPORT fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 a[],
                                       fmi3UInt64 b[])
{ (void)vr; (void)nvr; (void)a; (void)b; UNPROVIDED(fmi3GetShiftFraction); }
EXPORT fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                         const fmi3Float64 i[])
{ (void)vr; (void)nvr; (void)i; UNPROVIDED(fmi3SetIntervalDecimal); }
EXPORT fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                          const fmi3UInt64 a[], const fmi3UInt64 b[])
{ (void)vr; (void)nvr; (void)a; (void)b; UNPROVIDED(fmi3SetIntervalFraction); }
EXPORT fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 s[])
{ (void)vr; (void)nvr; (void)s; UNPROVIDED(fmi3SetShiftDecimal); }
EXPORT fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                       const fmi3UInt64 a[], const fmi3UInt64 b[])
{ (void)vr; (void)nvr; (void)a; (void)b; UNPROVIDED(fmi3SetShiftFraction); }
EXPORT fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) { UNPROVIDED(fmi3EvaluateDiscreteStates); }
EXPORT fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *a, fmi3Boolean *b, fmi3Boolean *d,
                                           fmi3Boolean *e, fmi3Boolean *f, fmi3Float64 *g)
{ (void)a; (void)b; (void)d; (void)e; (void)f; (void)g; UNPROVIDED(fmi3UpdateDiscreteStates); }
EXPORT fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { UNPROVIDED(fmi3EnterContinuousTimeMode); }
EXPORT fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean a, fmi3Boolean *b, fmi3Boolean *d)
{ (void)a; (void)b; (void)d; UNPROVIDED(fmi3CompletedIntegratorStep); }
EXPORT fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t) { (void)t; UNPROVIDED(fmi3SetTime); }
EXPORT fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n)
{ (void)x; (void)n; UNPROVIDED(fmi3SetContinuousStates); }
EXPORT fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 x[], size_t n)
{ (void)x; (void)n; UNPROVIDED(fmi3GetContinuousStateDerivatives); }
EXPORT fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 x[], size_t n)
{ (void)x; (void)n; UNPROVIDED(fmi3GetEventIndicators); }
EXPORT fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n)
{ (void)x; (void)n; UNPROVIDED(fmi3GetContinuousStates); }
EXPORT fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n)
{ (void)x; (void)n; UNPROVIDED(fmi3GetNominalsOfContinuousStates); }
EXPORT fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clock, fmi3Float64 t)
{ (void)clock; (void)t; UNPROVIDED(fmi3ActivateModelPartition); }
