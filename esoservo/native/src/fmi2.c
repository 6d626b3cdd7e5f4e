/* The FMI 2.0 Co-Simulation functions of every compiled build of our FMUs, over fmu_core.c
 * and the build's backend (backend.h): each function checks what the host passed (a live
 * instance, the call allowed in its state, value references, writes, doStep's arguments),
 * then lets the backend do the work and takes the state the rules give its status. */
#include <stdlib.h>
#include <string.h>
#include "backend.h"
#include "fmi_types.h"

#if ESO_FMI_VERSION != 2
#error fmi2.c needs the FMI 2 tables (ctables --fmi 2)
#endif

#define CALL(fn) ESO_CALL_##fn
/* the instance, allowed in its state, or the call's Error */
#define BEGIN(fn) \
    Instance *w = core_find(c, #fn); \
    if (!w || !core_allowed(w, CALL(fn))) return fmi2Error
#define FINISH(fn, status) ((fmi2Status)core_finish(w, CALL(fn), (status)))

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                      const fmi2String categories[])
{
    BEGIN(fmi2SetDebugLogging);
    return (fmi2Status)core_set_logging(w, loggingOn != fmi2False, nCategories, categories, "fmi2SetDebugLogging");
}

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    const char *fn = "fmi2Instantiate", *shown = core_shown_name(instanceName), *token = backend_token();
    void *logger = functions ? (void *)(size_t)functions->logger : NULL;
    void *env = functions ? functions->componentEnvironment : NULL;
    Instantiation a;
    Instance *w;
    if (*backend_load_error()) {
        core_say_to(logger, env, shown, CORE_ERROR, "%s", backend_load_error());
        return NULL;
    }
    if (*backend_load_warning()) core_say_to(logger, env, shown, CORE_WARNING, "%s", backend_load_warning());
    w = core_new(shown, logger, env, loggingOn != fmi2False);
    if (!w) {
        core_say_to(logger, env, shown, CORE_ERROR, "%s: out of memory", fn);
        return NULL;
    }
    /* the checks in the order of rules.py's instantiation lines */
    if (!core_check_name(w, fn, instanceName)) goto refused;
    if (fmuType != fmi2CoSimulation) {
        core_say(w, CORE_ERROR, ESO_FMT_NOT_CO_SIMULATION, instanceName, fn, (int)fmuType);
        goto refused;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, token) != 0) {
        core_say(w, CORE_ERROR, ESO_FMT_WRONG_TOKEN, instanceName, fn, "GUID", fmuGUID ? fmuGUID : "(NULL)", token);
        goto refused;
    }
    memset(&a, 0, sizeof a);
    a.name = instanceName;
    a.token = fmuGUID;
    a.resources = fmuResourceLocation;
    a.fmu_type = (int)fmuType;
    a.visible = visible != fmi2False;
    a.callbacks = functions;
    if (backend_instantiate(w, &a) != CORE_OK) goto refused;
    if (!core_register(w)) {
        backend_free(w);
        goto refused;
    }
    return w;
refused:
    core_delete(w);
    return NULL;
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    Instance *w = core_find(c, "fmi2FreeInstance");
    if (w) core_free(w);   /* NULL, freed already, or not ours: nothing to do (FMI: ignore NULL) */
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    fmi2Status s;
    BEGIN(fmi2SetupExperiment);
    if (core_experiment_refused(w, "fmi2SetupExperiment", startTime, stopTimeDefined, stopTime)) return fmi2Error;
    s = FINISH(fmi2SetupExperiment, backend_setup(w, toleranceDefined, tolerance, startTime, stopTimeDefined,
                                                  stopTime));
    if (s <= fmi2Warning) { w->start_time = w->t_end = startTime; w->t_end_known = 1; }
    return s;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    BEGIN(fmi2EnterInitializationMode);
    return FINISH(fmi2EnterInitializationMode, backend_enter_initialization(w));
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    BEGIN(fmi2ExitInitializationMode);
    return FINISH(fmi2ExitInitializationMode, backend_exit_initialization(w));
}

EXPORT fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN(fmi2Terminate);
    return FINISH(fmi2Terminate, backend_terminate(w));
}

EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    fmi2Status s;
    BEGIN(fmi2Reset);
    w->last_step = CORE_OK;   /* no doStep since */
    s = FINISH(fmi2Reset, backend_reset(w));
    if (s <= fmi2Warning) { w->start_time = w->t_end = 0.0; w->t_end_known = 0; }
    return s;
}

/* ---- values ------------------------------------------------------------------------------------ */
#define GET_SET(fn, type, writing, backend_call) do { \
        BEGIN(fn); \
        if (!core_check_refs(w, #fn, vr, nvr, value, type, writing)) return fmi2Error; \
        return FINISH(fn, backend_call(w, type, vr, nvr, value)); \
    } while (0)

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{ GET_SET(fmi2GetReal, ESO_REAL, 0, backend_get); }
EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{ GET_SET(fmi2GetInteger, ESO_INTEGER, 0, backend_get); }
EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{ GET_SET(fmi2GetBoolean, ESO_BOOLEAN, 0, backend_get); }
EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{ GET_SET(fmi2GetString, ESO_STRING, 0, backend_get); }
EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{ GET_SET(fmi2SetReal, ESO_REAL, 1, backend_set); }
EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Integer value[])
{ GET_SET(fmi2SetInteger, ESO_INTEGER, 1, backend_set); }
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Boolean value[])
{ GET_SET(fmi2SetBoolean, ESO_BOOLEAN, 1, backend_set); }
EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{ GET_SET(fmi2SetString, ESO_STRING, 1, backend_set); }

/* ---- FMU states: the state machine's fields and the backend's copy, in a registry ----------- */
EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    SavedState *st;
    void *body;
    int state, fresh;
    fmi2Status r;
    BEGIN(fmi2GetFMUstate);
    if (!FMUstate) {
        core_say(w, CORE_ERROR, ESO_FMT_NULL_ARGUMENT, w->name, "fmi2GetFMUstate", "FMUstate");
        return fmi2Error;
    }
    fresh = *FMUstate == NULL;   /* FMI: a state passed back is overwritten */
    st = fresh ? core_new_state(w) : core_saved(w, "fmi2GetFMUstate", *FMUstate);
    if (!st) return fmi2Error;
    state = w->state;
    body = st->body;
    r = FINISH(fmi2GetFMUstate, backend_get_state(w, &body));
    if (r > fmi2Warning) { if (fresh) core_drop_state(st); return r; }
    st->body = body;
    core_fill_state(st, w, state);
    *FMUstate = st;
    return r;
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    SavedState *st;
    int before;
    fmi2Status r;
    BEGIN(fmi2SetFMUstate);
    st = core_saved(w, "fmi2SetFMUstate", FMUstate);
    if (!st) return fmi2Error;
    before = w->state;
    r = FINISH(fmi2SetFMUstate, backend_set_state(w, st->body));
    if (r > fmi2Warning && w->state != ESO_FATAL) w->state = before;   /* refused: as it was */
    if (r <= fmi2Warning) {
        w->state = st->state;
        w->start_time = st->start_time;
        w->t_end = st->t_end;
        w->t_end_known = st->t_end_known;
    }
    return r;
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    SavedState *st;
    BEGIN(fmi2FreeFMUstate);
    if (!FMUstate || !*FMUstate) return fmi2OK;   /* FMI: nothing to free */
    st = core_saved(w, "fmi2FreeFMUstate", *FMUstate);
    if (!st) return fmi2Error;
    backend_free_state(w, st->body);
    core_drop_state(st);
    *FMUstate = NULL;
    return FINISH(fmi2FreeFMUstate, CORE_OK);
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    SavedState *st;
    BEGIN(fmi2SerializedFMUstateSize);
    st = core_saved(w, "fmi2SerializedFMUstateSize", FMUstate);
    if (!st) return fmi2Error;
    if (!size) {
        core_say(w, CORE_ERROR, ESO_FMT_NULL_ARGUMENT, w->name, "fmi2SerializedFMUstateSize", "size");
        return fmi2Error;
    }
    return FINISH(fmi2SerializedFMUstateSize, backend_state_size(w, st->body, size));
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                        size_t size)
{
    SavedState *st;
    size_t need = 0;
    fmi2Status r;
    BEGIN(fmi2SerializeFMUstate);
    st = core_saved(w, "fmi2SerializeFMUstate", FMUstate);
    if (!st) return fmi2Error;
    if (backend_state_size(w, st->body, &need) > CORE_WARNING || !serializedState || size < need) {
        w->logged_error = 0;
        core_say(w, CORE_ERROR, ESO_FMT_BUFFER_TOO_SMALL, w->name, "fmi2SerializeFMUstate",
                 serializedState ? size : (size_t)0, need);
        return fmi2Error;
    }
    r = FINISH(fmi2SerializeFMUstate, backend_serialize(w, st->body, (unsigned char *)serializedState, size));
    if (r <= fmi2Warning) core_patch_machine(st, (unsigned char *)serializedState, need);
    return r;
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                          fmi2FMUstate *FMUstate)
{
    SavedStateHeader h;
    SavedState *st;
    void *body = NULL;
    int before;
    fmi2Status r;
    BEGIN(fmi2DeSerializeFMUstate);
    if (!FMUstate) {
        core_say(w, CORE_ERROR, ESO_FMT_NULL_ARGUMENT, w->name, "fmi2DeSerializeFMUstate", "FMUstate");
        return fmi2Error;
    }
    before = w->state;
    r = FINISH(fmi2DeSerializeFMUstate, backend_deserialize(w, (const unsigned char *)serializedState, size,
                                                            "fmi2DeSerializeFMUstate", &h, &body));
    if (r > fmi2Warning) {   /* refused (the backend said why): the instance is as it was */
        if (w->state != ESO_FATAL) w->state = before;
        return r;
    }
    st = core_new_state(w);
    if (!st) { backend_free_state(w, body); return fmi2Error; }
    st->body = body;
    st->state = h.state;
    st->start_time = h.start_time;
    st->t_end_known = (h.flags & SAVED_FLAG_T_END) != 0;
    st->t_end = st->t_end_known ? h.t_end : h.start_time;
    *FMUstate = st;   /* a new state: the one passed in, if any, stays the host's to free */
    return r;
}

/* ---- what these FMUs do not provide ------------------------------------------------------------- */
static fmi2Status not_provided(fmi2Component c, int call, const char *what)
{
    Instance *w = core_find(c, eso_calls[call].name);
    if (!w || !core_allowed(w, call)) return fmi2Error;
    core_say(w, CORE_ERROR, "%s: %s: %s", w->name, eso_calls[call].name, what);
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

static fmi2Status do_step(Instance *w, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    fmi2Status s;
    if (!core_allowed(w, CALL(fmi2DoStep))) return fmi2Error;
    if (core_step_refused(w, "fmi2DoStep", t, h)) return fmi2Error;
    s = FINISH(fmi2DoStep, backend_do_step(w, t, h, noSetPrior != fmi2False));
    if (s <= fmi2Warning) { w->t_end = t + h; w->t_end_known = 1; }
    return s;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                             fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *w = core_find(c, "fmi2DoStep");
    if (!w) return fmi2Error;
    /* whatever the outcome: the status queries tell it */
    w->last_step = (int)do_step(w, currentCommunicationPoint, communicationStepSize,
                                noSetFMUStatePriorToCurrentPoint);
    return (fmi2Status)w->last_step;
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component c)
{
    BEGIN(fmi2CancelStep);   /* never allowed: doStep is synchronous */
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{ return (fmi2Status)core_status_query(c, CALL(fmi2GetStatus), CORE_GET_STATUS, (int)s, value); }
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{ return (fmi2Status)core_status_query(c, CALL(fmi2GetRealStatus), CORE_GET_REAL_STATUS, (int)s, value); }
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{ return (fmi2Status)core_status_query(c, CALL(fmi2GetIntegerStatus), CORE_GET_INTEGER_STATUS, (int)s, value); }
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{ return (fmi2Status)core_status_query(c, CALL(fmi2GetBooleanStatus), CORE_GET_BOOLEAN_STATUS, (int)s, value); }
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{ return (fmi2Status)core_status_query(c, CALL(fmi2GetStringStatus), CORE_GET_STRING_STATUS, (int)s, value); }
