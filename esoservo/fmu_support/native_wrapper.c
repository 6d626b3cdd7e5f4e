/*
 * native_wrapper.c - the FMI 2.0 layer of binaries/linux64/<id>.so of a pythonfmu FMU: the
 * FMI 2.0 functions, checked by the state machine of native_core.c and forwarded to
 * pythonfmu's own library, which ships unmodified beside it as <id>_pythonfmu.so. See
 * native_core.c (libpython for native hosts, registries, logger, checks) and NATIVE.md.
 *
 * FMI 2 specifics: the GUID; fmuType; the resource location is a URI (decoded in the core);
 * pythonfmu's logger gets env = our instance and its messages are printf formats in
 * pythonfmu 0.7.0's eyes, so every message goes to the host as "%s", text.
 */
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "native_core.h"

#if ESO_FMI_VERSION != 2
#error native_wrapper.c needs the FMI 2 tables (ctables --fmi 2)
#endif
#ifndef NATIVE_GUID            /* the modelDescription.xml's guid */
#define NATIVE_GUID ""
#endif

/* FMI 2.0 types (fmi2TypesPlatform.h, fmi2FunctionTypes.h) */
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
#define fmi2True 1
#define fmi2False 0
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

/* The original's functions; NULL until it is loaded. */
#define FMI2_FUNCTIONS(X) \
    X(fmi2SetDebugLogging) X(fmi2Instantiate) X(fmi2FreeInstance) X(fmi2SetupExperiment) \
    X(fmi2EnterInitializationMode) X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset) \
    X(fmi2GetReal) X(fmi2GetInteger) X(fmi2GetBoolean) X(fmi2GetString) \
    X(fmi2SetReal) X(fmi2SetInteger) X(fmi2SetBoolean) X(fmi2SetString) \
    X(fmi2GetFMUstate) X(fmi2SetFMUstate) X(fmi2FreeFMUstate) X(fmi2SerializedFMUstateSize) \
    X(fmi2SerializeFMUstate) X(fmi2DeSerializeFMUstate) X(fmi2GetDirectionalDerivative) \
    X(fmi2SetRealInputDerivatives) X(fmi2GetRealOutputDerivatives) X(fmi2DoStep) X(fmi2CancelStep) \
    X(fmi2GetStatus) X(fmi2GetRealStatus) X(fmi2GetIntegerStatus) X(fmi2GetBooleanStatus) \
    X(fmi2GetStringStatus)

/* Our exported prototypes (the FMI 2.0 signatures), declared before use by __typeof__. */
EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component, fmi2Boolean, size_t, const fmi2String[]);
EXPORT fmi2Component fmi2Instantiate(fmi2String, fmi2Type, fmi2String, fmi2String,
                                     const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
EXPORT void fmi2FreeInstance(fmi2Component);
EXPORT fmi2Status fmi2SetupExperiment(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component);
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component);
EXPORT fmi2Status fmi2Terminate(fmi2Component);
EXPORT fmi2Status fmi2Reset(fmi2Component);
EXPORT fmi2Status fmi2GetReal(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
EXPORT fmi2Status fmi2GetInteger(fmi2Component, const fmi2ValueReference[], size_t, fmi2Integer[]);
EXPORT fmi2Status fmi2GetBoolean(fmi2Component, const fmi2ValueReference[], size_t, fmi2Boolean[]);
EXPORT fmi2Status fmi2GetString(fmi2Component, const fmi2ValueReference[], size_t, fmi2String[]);
EXPORT fmi2Status fmi2SetReal(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]);
EXPORT fmi2Status fmi2SetInteger(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Integer[]);
EXPORT fmi2Status fmi2SetBoolean(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Boolean[]);
EXPORT fmi2Status fmi2SetString(fmi2Component, const fmi2ValueReference[], size_t, const fmi2String[]);
EXPORT fmi2Status fmi2GetFMUstate(fmi2Component, fmi2FMUstate *);
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component, fmi2FMUstate);
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component, fmi2FMUstate *);
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component, fmi2FMUstate, size_t *);
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component, fmi2FMUstate, fmi2Byte[], size_t);
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component, const fmi2Byte[], size_t, fmi2FMUstate *);
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component, const fmi2ValueReference[], size_t,
                                               const fmi2ValueReference[], size_t, const fmi2Real[], fmi2Real[]);
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component, const fmi2ValueReference[], size_t,
                                              const fmi2Integer[], const fmi2Real[]);
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component, const fmi2ValueReference[], size_t,
                                               const fmi2Integer[], fmi2Real[]);
EXPORT fmi2Status fmi2DoStep(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
EXPORT fmi2Status fmi2CancelStep(fmi2Component);
EXPORT fmi2Status fmi2GetStatus(fmi2Component, const fmi2StatusKind, fmi2Status *);
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component, const fmi2StatusKind, fmi2Real *);
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component, const fmi2StatusKind, fmi2Integer *);
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component, const fmi2StatusKind, fmi2Boolean *);
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component, const fmi2StatusKind, fmi2String *);

#define POINTER(n) static __typeof__(&n) o_##n;
FMI2_FUNCTIONS(POINTER)

__attribute__((constructor(300))) static void resolve_original(void)
{
#define RESOLVE(n) o_##n = (__typeof__(o_##n))core_symbol(#n);
    FMI2_FUNCTIONS(RESOLVE)
}

/* the layer's data: what pythonfmu keeps a pointer to (our logger, env = the instance) */
typedef struct { fmi2CallbackFunctions inner_cb; } Layer;

/* One message to the host: never formatted a second time (instance names may hold '%'). */
static void emit(Instance *w, int status, const char *category, const char *msg)
{
    fmi2CallbackLogger logger = (fmi2CallbackLogger)w->host_logger;
    logger(w->host_env, w->name, (fmi2Status)status, category, "%s", msg);
}

/* The logger pythonfmu calls; its message is plain text. */
static void inner_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                         fmi2String category, fmi2String message, ...)
{
    (void)name;
    Instance *w = (Instance *)env;
    if (!w || w->magic != 0x45534f57u) return;
    core_inner_message(w, (int)status, category, message);
}

#define BEGIN(fn) \
    Instance *w = core_find(c, #fn); \
    if (!w) return fmi2Error; \
    if (!core_allowed(w, ESO_CALL_##fn)) return fmi2Error; \
    if (!o_##fn) return (fmi2Status)core_missing(w, #fn); \
    w->logged_error = 0

#define FINISH(fn, call) ((fmi2Status)core_finish(w, ESO_CALL_##fn, (int)(call)))

#define FORWARD(fn, ...) do { \
        BEGIN(fn); \
        return FINISH(fn, o_##fn(w->inner, ##__VA_ARGS__)); \
    } while (0)

#define GET_SET(fn, type, writing) do { \
        BEGIN(fn); \
        if (!core_check_refs(w, #fn, vr, n, v, type, writing)) return fmi2Error; \
        return FINISH(fn, o_##fn(w->inner, vr, n, v)); \
    } while (0)

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

/* for messages before an instance exists: the host's logger, "%s" */
static void say_to(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, fmi2String name,
                   fmi2Status status, const char *msg)
{
    if (logger) logger(env, name ? name : "", status, core_category(status), "%s", msg);
    else fprintf(stderr, "pythonfmu-native: %s\n", msg);
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging)
{
    fmi2CallbackLogger logger = cb ? cb->logger : NULL;
    fmi2ComponentEnvironment env = cb ? cb->componentEnvironment : NULL;
    const char *shown = host_shown_name(name);
    if (*core_load_error || !o_fmi2Instantiate) {
        say_to(logger, env, shown, fmi2Error, *core_load_error ? core_load_error
                                                               : "pythonfmu's library has no fmi2Instantiate");
        return NULL;
    }
    if (*core_load_warning) say_to(logger, env, shown, fmi2Warning, core_load_warning);
    Instance *w = core_new(shown, emit, (void *)logger, env, logging != fmi2False);
    Layer *layer = calloc(1, sizeof *layer);
    if (!w || !layer) {
        free(layer);
        if (w) core_delete(w);
        say_to(logger, env, shown, fmi2Error, "fmi2Instantiate: out of memory");
        return NULL;
    }
    w->layer = layer;
    char *folder = NULL, *why = NULL;
    if (!core_check_name(w, "fmi2Instantiate", name)) goto refused;
    if (type != fmi2CoSimulation) {
        core_say(w, CORE_ERROR, ESO_FMT_NOT_CO_SIMULATION, name, "fmi2Instantiate", (int)type);
        goto refused;
    }
    if (!guid || strcmp(guid, NATIVE_GUID) != 0) {
        core_say(w, CORE_ERROR, ESO_FMT_WRONG_TOKEN, name, "fmi2Instantiate", "GUID", guid ? guid : "(NULL)",
                 NATIVE_GUID);
        goto refused;
    }
    folder = core_resources_folder(resources, &why);
    if (!folder) {
        core_say(w, CORE_ERROR, "%s: fmi2Instantiate: %s", name, why ? why : "out of memory");
        free(why);
        goto refused;
    }
    layer->inner_cb.logger = inner_logger;
    layer->inner_cb.allocateMemory = cb ? cb->allocateMemory : NULL;
    layer->inner_cb.freeMemory = cb ? cb->freeMemory : NULL;
    layer->inner_cb.componentEnvironment = w;
    /* pythonfmu's logger passes nothing on unless logging is on: always on, we filter */
    w->inner = o_fmi2Instantiate(name, type, guid, folder, &layer->inner_cb, visible, fmi2True);
    free(folder);
    if (!w->inner) {
        core_say(w, CORE_ERROR, "%s: fmi2Instantiate: pythonfmu could not create the instance (see above)", name);
        goto refused;
    }
    core_register(w);
    return w;
refused:
    core_delete(w);
    return NULL;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *w = core_find(c, "fmi2FreeInstance");
    if (!w) return;   /* NULL, freed already, or not ours: nothing to do (FMI: ignore NULL) */
    /* FMU states the host did not free go with the instance (FMI: freeInstance frees all) */
    SavedState *orphans = core_unregister(w);   /* pythonfmu takes the GIL: not under our lock */
    while (orphans) {
        SavedState *st = orphans;
        orphans = st->next;
        if (w->state != ESO_FATAL && o_fmi2FreeFMUstate) o_fmi2FreeFMUstate(w->inner, &st->inner);
        st->magic = 0;
        free(st);
    }
    /* After fmi2Fatal pythonfmu has released the Python objects but kept the pointers;
       its fmi2FreeInstance would release them again. Leak it instead. */
    if (w->state != ESO_FATAL && o_fmi2FreeInstance) o_fmi2FreeInstance(w->inner);
    core_delete(w);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    Instance *w = core_find(c, "fmi2SetDebugLogging");
    if (!w) return fmi2Error;
    if (!core_allowed(w, ESO_CALL_fmi2SetDebugLogging)) return fmi2Error;
    return (fmi2Status)core_set_logging(w, on != fmi2False, n, cat, "fmi2SetDebugLogging");
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop)
{
    BEGIN(fmi2SetupExperiment);
    if (core_experiment_refused(w, "fmi2SetupExperiment", start, stopDefined, stop)) return fmi2Error;
    fmi2Status s = FINISH(fmi2SetupExperiment, o_fmi2SetupExperiment(w->inner, tolDefined, tol, start,
                                                                      stopDefined, stop));
    if (s <= fmi2Warning) { w->start_time = w->t_end = start; w->t_end_known = 1; }
    return s;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { FORWARD(fmi2EnterInitializationMode); }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { FORWARD(fmi2ExitInitializationMode); }
fmi2Status fmi2Terminate(fmi2Component c) { FORWARD(fmi2Terminate); }

fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN(fmi2Reset);
    w->last_step = CORE_OK;   /* no doStep since */
    fmi2Status s = FINISH(fmi2Reset, o_fmi2Reset(w->inner));
    if (s <= fmi2Warning) { w->start_time = w->t_end = 0.0; w->t_end_known = 0; }
    return s;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{ GET_SET(fmi2GetReal, ESO_REAL, 0); }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{ GET_SET(fmi2GetInteger, ESO_INTEGER, 0); }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{ GET_SET(fmi2GetBoolean, ESO_BOOLEAN, 0); }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{ GET_SET(fmi2GetString, ESO_STRING, 0); }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{ GET_SET(fmi2SetReal, ESO_REAL, 1); }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{ GET_SET(fmi2SetInteger, ESO_INTEGER, 1); }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{ GET_SET(fmi2SetBoolean, ESO_BOOLEAN, 1); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{ GET_SET(fmi2SetString, ESO_STRING, 1); }

/* ---- FMU states: pythonfmu's plus the state machine's ---------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    BEGIN(fmi2GetFMUstate);
    if (!s) { core_say(w, CORE_ERROR, "%s: fmi2GetFMUstate: FMUstate is NULL", w->name); return fmi2Error; }
    SavedState *st = *s ? core_saved(w, "fmi2GetFMUstate", *s) : calloc(1, sizeof *st);
    if (!st) return fmi2Error;
    int fresh = *s == NULL;
    int state = w->state;
    fmi2FMUstate inner = NULL;
    fmi2Status r = FINISH(fmi2GetFMUstate, o_fmi2GetFMUstate(w->inner, &inner));
    if (r > fmi2Warning) { if (fresh) free(st); return r; }
    if (!fresh && st->inner && o_fmi2FreeFMUstate) o_fmi2FreeFMUstate(w->inner, &st->inner);  /* update in place */
    core_fill_state(st, w, inner, state);
    if (fresh) core_keep_state(st);
    *s = st;
    return r;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    BEGIN(fmi2SetFMUstate);
    SavedState *st = core_saved(w, "fmi2SetFMUstate", s);
    if (!st) return fmi2Error;
    int before = w->state;
    fmi2Status r = FINISH(fmi2SetFMUstate, o_fmi2SetFMUstate(w->inner, st->inner));
    if (r > fmi2Warning && w->state != ESO_FATAL) w->state = before;   /* refused: as it was */
    if (r <= fmi2Warning) {
        w->state = st->state;
        w->start_time = st->start_time;
        w->t_end = st->t_end;
        w->t_end_known = st->t_end_known;
    }
    return r;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    BEGIN(fmi2FreeFMUstate);
    if (!s || !*s) return fmi2OK;   /* FMI: nothing to free */
    SavedState *st = core_saved(w, "fmi2FreeFMUstate", *s);
    if (!st) return fmi2Error;
    fmi2Status r = FINISH(fmi2FreeFMUstate, o_fmi2FreeFMUstate(w->inner, &st->inner));
    core_drop_state(st);
    *s = NULL;
    return r;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{
    BEGIN(fmi2SerializedFMUstateSize);
    SavedState *st = core_saved(w, "fmi2SerializedFMUstateSize", s);
    if (!st || !n) return fmi2Error;
    size_t inner = 0;
    fmi2Status r = FINISH(fmi2SerializedFMUstateSize, o_fmi2SerializedFMUstateSize(w->inner, st->inner, &inner));
    *n = inner;
    return r;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{
    BEGIN(fmi2SerializeFMUstate);
    SavedState *st = core_saved(w, "fmi2SerializeFMUstate", s);
    if (!st) return fmi2Error;
    size_t need = 0;
    if (o_fmi2SerializedFMUstateSize(w->inner, st->inner, &need) > fmi2Warning || !b || n < need) {
        core_say(w, CORE_ERROR, ESO_FMT_BUFFER_TOO_SMALL, w->name, "fmi2SerializeFMUstate", b ? n : (size_t)0, need);
        return fmi2Error;
    }
    fmi2Status r = FINISH(fmi2SerializeFMUstate, o_fmi2SerializeFMUstate(w->inner, st->inner, b, n));
    if (r <= fmi2Warning) core_patch_machine(st, (unsigned char *)b, need);
    return r;
}

/* The Python side checks every field at deserialization but cannot log there: a refused buffer
   comes back as a state whose bytes say why (table_logic._RefusedState); 1 after that line. */
static int python_refused(Instance *w, void *inner)
{
    size_t n = 0;
    int refused = 0;
    if (o_fmi2SerializedFMUstateSize(w->inner, inner, &n) > fmi2Warning || n > (1u << 20)) return 0;
    char *bytes = malloc(n ? n : 1);
    if (bytes && o_fmi2SerializeFMUstate(w->inner, inner, (void *)bytes, n) <= fmi2Warning)
        refused = core_python_refusal(w, "fmi2DeSerializeFMUstate", bytes, n);
    free(bytes);
    return refused;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{
    BEGIN(fmi2DeSerializeFMUstate);
    SavedStateHeader h;
    if (!s) {
        core_say(w, CORE_ERROR, ESO_FMT_NULL_ARGUMENT, w->name, "fmi2DeSerializeFMUstate", "FMUstate");
        return fmi2Error;
    }
    if (!core_state_header(w, "fmi2DeSerializeFMUstate", b, n, &h)) return fmi2Error;
    SavedState *st = calloc(1, sizeof *st);
    if (!st) return fmi2Error;
    int before = w->state;
    fmi2Status r = FINISH(fmi2DeSerializeFMUstate, o_fmi2DeSerializeFMUstate(w->inner, b, n, &st->inner));
    if (r <= fmi2Warning && python_refused(w, st->inner)) r = fmi2Error;
    if (r > fmi2Warning) {   /* refused by the Python side (it says why): the instance is as it was */
        if (w->state != ESO_FATAL) {
            w->state = before;
            if (st->inner && o_fmi2FreeFMUstate) o_fmi2FreeFMUstate(w->inner, &st->inner);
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

/* ---- the rest ----------------------------------------------------------------------------- */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference unknown[], size_t nu,
                                        const fmi2ValueReference known[], size_t nk,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{ FORWARD(fmi2GetDirectionalDerivative, unknown, nu, known, nk, dvKnown, dvUnknown); }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[])
{ FORWARD(fmi2SetRealInputDerivatives, vr, n, order, v); }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[])
{ FORWARD(fmi2GetRealOutputDerivatives, vr, n, order, v); }

static fmi2Status do_step(Instance *w, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    if (!core_allowed(w, ESO_CALL_fmi2DoStep)) return fmi2Error;
    if (!o_fmi2DoStep) return (fmi2Status)core_missing(w, "fmi2DoStep");
    w->logged_error = 0;
    if (core_step_refused(w, "fmi2DoStep", t, h)) return fmi2Error;
    fmi2Status s = FINISH(fmi2DoStep, o_fmi2DoStep(w->inner, t, h, noSetPrior));
    if (s <= fmi2Warning) { w->t_end = t + h; w->t_end_known = 1; }
    return s;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    Instance *w = core_find(c, "fmi2DoStep");
    if (!w) return fmi2Error;
    w->last_step = (int)do_step(w, t, h, noSetPrior);   /* whatever the outcome: the status queries tell it */
    return (fmi2Status)w->last_step;
}

fmi2Status fmi2CancelStep(fmi2Component c) { FORWARD(fmi2CancelStep); }
/* answered here, alike in every build (host_args.h): pythonfmu answers some, not all */
static fmi2Status status_query(fmi2Component c, int call, int query, fmi2StatusKind k, void *v)
{
    Instance *w = core_find(c, eso_calls[call].name);
    if (!w) return fmi2Error;
    if (!core_allowed(w, call)) return fmi2Error;
    if (!v) {
        core_say(w, CORE_ERROR, ESO_FMT_NULL_ARGUMENT, w->name, eso_calls[call].name, "value");
        return fmi2Error;
    }
    if (host_status_answer(query, (int)k, w->last_step, w->t_end, v)) return fmi2OK;
    core_say(w, CORE_DISCARD, ESO_FMT_STATUS_KIND_NOT_PROVIDED, w->name, eso_calls[call].name, (int)k,
             ESO_STATUS_KINDS_PROVIDED);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
{ return status_query(c, ESO_CALL_fmi2GetStatus, HOST_GET_STATUS, k, v); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{ return status_query(c, ESO_CALL_fmi2GetRealStatus, HOST_GET_REAL_STATUS, k, v); }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{ return status_query(c, ESO_CALL_fmi2GetIntegerStatus, HOST_GET_INTEGER_STATUS, k, v); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{ return status_query(c, ESO_CALL_fmi2GetBooleanStatus, HOST_GET_BOOLEAN_STATUS, k, v); }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{ return status_query(c, ESO_CALL_fmi2GetStringStatus, HOST_GET_STRING_STATUS, k, v); }
