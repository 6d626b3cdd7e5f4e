/*
 * python_backend.c - the backend of the Python builds (backend.h): the one FMI layer (fmi2.c /
 * fmi3.c over fmu_core.c) in front of pythonfmu's (FMI 2) or pythonfmu3's (FMI 3) own library,
 * which ships unmodified beside it (<id>_pythonfmu.so / <id>_pythonfmu3.so); see NATIVE.md.
 * Linux only (dlopen); compiled by build/wrapper.py.
 *
 * pythonfmu's and pythonfmu3's libraries embed CPython without linking libpython. When a host
 * loads the wrapper, its constructor makes sure the Python C API is there:
 *
 *   - Python host (the C API is in the global scope already, whether the python
 *     executable is static or links libpython): load nothing else;
 *   - native host: dlopen libpython RTLD_GLOBAL (the building Python's file, then the
 *     soname via the normal search), so that the original and Python's extension modules
 *     (which do not link libpython) find its symbols; pin PYTHONHOME to the building
 *     installation when that is what we loaded; append the building environment's
 *     site-packages to PYTHONPATH;
 *
 * then loads the original. If that fails, instantiation logs why and returns NULL.
 *
 * The layer has checked every call before it is forwarded. The original logs to us (its
 * logger gets ours, logging always on): its messages go through core_backend_message, so an
 * Error it logs turns the call into Error. After the original returned Fatal (a Python
 * exception, after which it has released the Python instance but kept the pointers) the core
 * refuses every further call, and nothing more is forwarded to that instance: it is leaked
 * rather than released twice.
 *
 * What pythonfmu3 0.3.4 does (its cppfmu fmi_functions.cpp, PySlaveInstance.cpp) and why the
 * layer stands in front of it: every call but doStep returns fmi3OK whatever the Python side
 * logs; the instantiationToken is not checked; its logger passes its own Component as the
 * instance environment and drops messages of categories not enabled, errors too; fmi3DoStep
 * leaves its output arguments unwritten; a dozen functions (the other types' getters and
 * setters, Model Exchange, clocks, ...) throw a C++ exception through the C interface, which
 * aborts the host. Only what it implements soundly is forwarded.
 *
 * Build-time values come in as -D string macros (native.py).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "backend.h"
#include "fmi_types.h"
#include "python_host.h"

/* ==========================================================================================
 * The backend
 * ========================================================================================== */

/* the instance whose call is forwarded right now (pythonfmu3's logger does not say) */
static __thread Instance *calling;
#define FORWARD(w, call) (calling = (w), (w)->logged_error = 0, forwarded((call)))
static int forwarded(int status) { calling = NULL; return status; }

static int missing(Instance *w, const char *fn)
{
    core_say(w, CORE_ERROR, FMI_RULE_FMT_MISSING_FUNCTION, w->name, fn, NATIVE_ORIGINAL_KIND);
    return CORE_ERROR;
}
#define NEED(w, fn) NEED_(w, fn)   /* fn macro-expanded first */
#define NEED_(w, fn) if (!o_##fn) return missing((w), #fn)

#if FMI_RULE_FMI_VERSION == 2
#define ORIGINAL_FUNCTIONS(X) \
    X(fmi2Instantiate) X(fmi2FreeInstance) X(fmi2SetupExperiment) \
    X(fmi2EnterInitializationMode) X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset) \
    X(fmi2GetReal) X(fmi2GetInteger) X(fmi2GetBoolean) X(fmi2GetString) \
    X(fmi2SetReal) X(fmi2SetInteger) X(fmi2SetBoolean) X(fmi2SetString) \
    X(fmi2GetFMUstate) X(fmi2SetFMUstate) X(fmi2FreeFMUstate) X(fmi2SerializedFMUstateSize) \
    X(fmi2SerializeFMUstate) X(fmi2DeSerializeFMUstate) X(fmi2DoStep)
typedef fmi2Component (*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *,
                                     fmi2Boolean, fmi2Boolean);
typedef void (*FreeInstance)(fmi2Component);
typedef fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*Plain)(fmi2Component);
typedef fmi2Status (*GetValues)(fmi2Component, const fmi2ValueReference[], size_t, void *);
typedef fmi2Status (*SetValues)(fmi2Component, const fmi2ValueReference[], size_t, const void *);
typedef fmi2Status (*GetState)(fmi2Component, fmi2FMUstate *);
typedef fmi2Status (*SetState)(fmi2Component, fmi2FMUstate);
typedef fmi2Status (*StateSize)(fmi2Component, fmi2FMUstate, size_t *);
typedef fmi2Status (*Serialize)(fmi2Component, fmi2FMUstate, fmi2Byte[], size_t);
typedef fmi2Status (*Deserialize)(fmi2Component, const fmi2Byte[], size_t, fmi2FMUstate *);
typedef fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
static Instantiate o_fmi2Instantiate;
static FreeInstance o_fmi2FreeInstance;
static SetupExperiment o_fmi2SetupExperiment;
static Plain o_fmi2EnterInitializationMode, o_fmi2ExitInitializationMode, o_fmi2Terminate, o_fmi2Reset;
static GetValues o_fmi2GetReal, o_fmi2GetInteger, o_fmi2GetBoolean, o_fmi2GetString;
static SetValues o_fmi2SetReal, o_fmi2SetInteger, o_fmi2SetBoolean, o_fmi2SetString;
static GetState o_fmi2GetFMUstate, o_fmi2FreeFMUstate;
static SetState o_fmi2SetFMUstate;
static StateSize o_fmi2SerializedFMUstateSize;
static Serialize o_fmi2SerializeFMUstate;
static Deserialize o_fmi2DeSerializeFMUstate;
static DoStep o_fmi2DoStep;
#define O(name) o_fmi2##name
#define ORIGINAL_GET_STATE fmi2GetFMUstate
#define o_ORIGINAL_GET_STATE o_fmi2GetFMUstate
#define ORIGINAL_SET_STATE fmi2SetFMUstate
#define o_ORIGINAL_SET_STATE o_fmi2SetFMUstate
#define ORIGINAL_FREE_STATE fmi2FreeFMUstate
#define o_ORIGINAL_FREE_STATE o_fmi2FreeFMUstate
#define ORIGINAL_STATE_SIZE fmi2SerializedFMUstateSize
#define o_ORIGINAL_STATE_SIZE o_fmi2SerializedFMUstateSize
#define ORIGINAL_SERIALIZE fmi2SerializeFMUstate
#define o_ORIGINAL_SERIALIZE o_fmi2SerializeFMUstate
#define ORIGINAL_DESERIALIZE fmi2DeSerializeFMUstate
#define o_ORIGINAL_DESERIALIZE o_fmi2DeSerializeFMUstate
#define O_NAME(name) "fmi2" #name
#else
#define ORIGINAL_FUNCTIONS(X) \
    X(fmi3InstantiateCoSimulation) X(fmi3FreeInstance) X(fmi3EnterInitializationMode) \
    X(fmi3ExitInitializationMode) X(fmi3Terminate) X(fmi3Reset) \
    X(fmi3GetFloat64) X(fmi3GetInt32) X(fmi3GetBoolean) X(fmi3GetString) \
    X(fmi3SetFloat64) X(fmi3SetInt32) X(fmi3SetBoolean) X(fmi3SetString) \
    X(fmi3GetFMUState) X(fmi3SetFMUState) X(fmi3FreeFMUState) X(fmi3SerializedFMUStateSize) \
    X(fmi3SerializeFMUState) X(fmi3DeserializeFMUState) X(fmi3DoStep)
typedef fmi3Instance (*Instantiate)(fmi3String, fmi3String, fmi3String, fmi3Boolean, fmi3Boolean, fmi3Boolean,
                                    fmi3Boolean, const fmi3ValueReference[], size_t, fmi3InstanceEnvironment,
                                    fmi3LogMessageCallback, fmi3IntermediateUpdateCallback);
typedef void (*FreeInstance)(fmi3Instance);
typedef fmi3Status (*EnterInitialization)(fmi3Instance, fmi3Boolean, fmi3Float64, fmi3Float64, fmi3Boolean,
                                          fmi3Float64);
typedef fmi3Status (*Plain)(fmi3Instance);
typedef fmi3Status (*GetValues)(fmi3Instance, const fmi3ValueReference[], size_t, void *, size_t);
typedef fmi3Status (*SetValues)(fmi3Instance, const fmi3ValueReference[], size_t, const void *, size_t);
typedef fmi3Status (*GetState)(fmi3Instance, fmi3FMUState *);
typedef fmi3Status (*SetState)(fmi3Instance, fmi3FMUState);
typedef fmi3Status (*StateSize)(fmi3Instance, fmi3FMUState, size_t *);
typedef fmi3Status (*Serialize)(fmi3Instance, fmi3FMUState, fmi3Byte[], size_t);
typedef fmi3Status (*Deserialize)(fmi3Instance, const fmi3Byte[], size_t, fmi3FMUState *);
typedef fmi3Status (*DoStep)(fmi3Instance, fmi3Float64, fmi3Float64, fmi3Boolean, fmi3Boolean *, fmi3Boolean *,
                             fmi3Boolean *, fmi3Float64 *);
static Instantiate o_fmi3InstantiateCoSimulation;
static FreeInstance o_fmi3FreeInstance;
static EnterInitialization o_fmi3EnterInitializationMode;
static Plain o_fmi3ExitInitializationMode, o_fmi3Terminate, o_fmi3Reset;
static GetValues o_fmi3GetFloat64, o_fmi3GetInt32, o_fmi3GetBoolean, o_fmi3GetString;
static SetValues o_fmi3SetFloat64, o_fmi3SetInt32, o_fmi3SetBoolean, o_fmi3SetString;
static GetState o_fmi3GetFMUState, o_fmi3FreeFMUState;
static SetState o_fmi3SetFMUState;
static StateSize o_fmi3SerializedFMUStateSize;
static Serialize o_fmi3SerializeFMUState;
static Deserialize o_fmi3DeserializeFMUState;
static DoStep o_fmi3DoStep;
#define O(name) o_fmi3##name
#define ORIGINAL_GET_STATE fmi3GetFMUState
#define o_ORIGINAL_GET_STATE o_fmi3GetFMUState
#define ORIGINAL_SET_STATE fmi3SetFMUState
#define o_ORIGINAL_SET_STATE o_fmi3SetFMUState
#define ORIGINAL_FREE_STATE fmi3FreeFMUState
#define o_ORIGINAL_FREE_STATE o_fmi3FreeFMUState
#define ORIGINAL_STATE_SIZE fmi3SerializedFMUStateSize
#define o_ORIGINAL_STATE_SIZE o_fmi3SerializedFMUStateSize
#define ORIGINAL_SERIALIZE fmi3SerializeFMUState
#define o_ORIGINAL_SERIALIZE o_fmi3SerializeFMUState
#define ORIGINAL_DESERIALIZE fmi3DeserializeFMUState
#define o_ORIGINAL_DESERIALIZE o_fmi3DeserializeFMUState
#define O_NAME(name) "fmi3" #name
#endif

__attribute__((constructor(300))) static void resolve_original(void)
{
#define RESOLVE(n) *(void **)&o_##n = original_symbol(#n);
    ORIGINAL_FUNCTIONS(RESOLVE)
}

/* ---- the original's logger ------------------------------------------------------------------ */
#if FMI_RULE_FMI_VERSION == 2
/* pythonfmu calls it with env = our instance; its message is plain text */
static void inner_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                         fmi2String message, ...)
{
    Instance *w = (Instance *)env;
    (void)name;
    if (w && w->magic == 0x45534f57u) core_backend_message(w, (int)status, category, message);
}

#else
/* pythonfmu3 calls it with its own Component as the environment: the instance is the one whose
   call is forwarded right now (or, outside calls, the one owning that Component) */
static void inner_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    Instance *w = calling ? calling : core_by_inner(env);
    if (w) core_backend_message(w, (int)status, category, message);
    else backend_stderr(message ? message : "");
}
#endif

/* The backend's data: what pythonfmu keeps a pointer to (FMI 2: our logger, env = the instance)
 * and our copy of every value. The core checks the values against the table (backend_values)
 * and the host reads them: what is set is copied on its way to Python; what the FMU computes is
 * read back once after each call that computes it (exitInitializationMode, doStep, a restored
 * state, reset), so the host's getters in step mode and after never call into Python. */
typedef struct {
#if FMI_RULE_FMI_VERSION == 2
    fmi2CallbackFunctions callbacks;
#endif
    double value[FMI_RULE_N_VARIABLES + 1];
    /* Model Exchange (no pythonfmu instance): the Python object (fmi_layer/model_exchange.py),
       whether the host set values since it last read them, and the array it shares with us:
       the states x, their derivatives dx (of the last evaluation), the pending time event */
    PyObj *me;
    int me_changed;
    /* FMI 3.0 Co-Simulation: the FMU script's module name (resources/slavemodule.txt), whose
       slave class takes fmi3EnterInitializationMode's startTime (enter_initialization3) */
    char *script;
    double io[2 * FMI_RULE_N_CONTINUOUS_STATES + 1];
} Layer;
#define IO_DX FMI_RULE_N_CONTINUOUS_STATES
#define IO_NEXT_EVENT (2 * FMI_RULE_N_CONTINUOUS_STATES)

static Layer *layer_of(Instance *w) { return (Layer *)w->backend; }

void backend_values(Instance *w, const unsigned vr[], size_t n, double out[])
{
    size_t k;
    for (k = 0; k < n; k++) out[k] = layer_of(w)->value[vr[k]];
}

static GetValues *const *getters_table(void);
#define MAX_LIST (FMI_RULE_N_VARIABLES + 1)

/* read vr[] of `type` from Python into the copy; the status of that get */
static int read_back(Instance *w, int type, const unsigned vr[], size_t n)
{
    GetValues get = *getters_table()[type];
    double *value = layer_of(w)->value;
    double reals[MAX_LIST];
    int ints[MAX_LIST];
#if FMI_RULE_FMI_VERSION == 3
    _Bool bools[MAX_LIST];
#endif
    void *out = type == FMI_RULE_REAL ? (void *)reals : (void *)ints;
    size_t k;
    int s;
    if (n == 0 || !get || w->state == FMI_RULE_FATAL) return CORE_OK;
#if FMI_RULE_FMI_VERSION == 3
    if (type == FMI_RULE_BOOLEAN) out = bools;
#endif
    calling = w;
#if FMI_RULE_FMI_VERSION == 2
    s = (int)get(w->inner, vr, n, out);
#else
    s = (int)get(w->inner, vr, n, out, n);
#endif
    calling = NULL;
    if (s > CORE_WARNING) return s;
    for (k = 0; k < n; k++) {
        if (type == FMI_RULE_REAL) value[vr[k]] = reals[k];
#if FMI_RULE_FMI_VERSION == 3
        else if (type == FMI_RULE_BOOLEAN) value[vr[k]] = bools[k] ? 1.0 : 0.0;
#endif
        else value[vr[k]] = (double)ints[k];
    }
    return s;
}

/* the copy of what the FMU computes (every_value: of every value, after a restore or reset) */
static void refresh(Instance *w, int every_value)
{
    if (every_value) {
        read_back(w, FMI_RULE_REAL, fmi_rule_all_reals, FMI_RULE_N_ALL_REALS);
        read_back(w, FMI_RULE_INTEGER, fmi_rule_all_integers, FMI_RULE_N_ALL_INTEGERS);
        read_back(w, FMI_RULE_BOOLEAN, fmi_rule_all_booleans, FMI_RULE_N_ALL_BOOLEANS);
    } else {
        read_back(w, FMI_RULE_REAL, fmi_rule_computed_reals, FMI_RULE_N_COMPUTED_REALS);
        read_back(w, FMI_RULE_INTEGER, fmi_rule_computed_integers, FMI_RULE_N_COMPUTED_INTEGERS);
        read_back(w, FMI_RULE_BOOLEAN, fmi_rule_computed_booleans, FMI_RULE_N_COMPUTED_BOOLEANS);
    }
}

/* ---- Model Exchange: our Python object per instance, over the model's ME hooks ---------------
 * pythonfmu(3) are Co-Simulation only. An instance made for Model Exchange instantiates no
 * pythonfmu(3) slave: it imports the FMU's script (resources/slavemodule.txt) through the Python
 * C API (python_host.c's python_api: resolved in the global scope, the interpreter started in a
 * native host), takes the model's slave class (NATIVE_MODEL_IDENTIFIER) and makes its
 * ModelExchangeEntry.model_exchange object, which shares the copy of every value and the io array with
 * us. Each call holds the GIL (PyGILState_Ensure/Release) and gets None, or the lines to log
 * with status Error (formatted on the Python side with rules.py's formats, as the native backend
 * formats them in C). The core's checks and lazy evaluation are those of the native builds. */
typedef struct { size_t n; unsigned char bytes[]; } MeState;   /* an FMU state: the saved layout */

static int me_lines(Instance *w, const PythonApi *py, PyObj *lines)
{
    long n = 0;
    const char *text = py->Unicode_AsUTF8AndSize(lines, &n), *end;
    if (!text) { py->Err_Clear(); return CORE_ERROR; }
    for (;;) {   /* one logged line each */
        end = memchr(text, '\n', (size_t)n);
        core_say(w, CORE_ERROR, "%.*s", (int)(end ? end - text : n), text);
        if (!end) break;
        n -= (long)(end - text) + 1;
        text = end + 1;
    }
    return CORE_ERROR;
}

/* a Python exception that reached us (the Python side catches the model's): one line */
static int me_exception(Instance *w, const PythonApi *py, const char *fn)
{
    PyObj *type = NULL, *value = NULL, *trace = NULL, *text;
    const char *why = NULL;
    py->Err_Fetch(&type, &value, &trace);
    py->Err_NormalizeException(&type, &value, &trace);
    text = value ? py->Object_Str(value) : NULL;
    if (text) why = py->Unicode_AsUTF8AndSize(text, NULL);
    if (!why) { py->Err_Clear(); why = "?"; }
    core_say(w, CORE_ERROR, FMI_RULE_FMT_CALL_FAILED, w->name, fn, why);
    if (text) py->DecRef(text);
    if (type) py->DecRef(type);
    if (value) py->DecRef(value);
    if (trace) py->DecRef(trace);
    return CORE_ERROR;
}

/* the status of a call's result (None: OK; a str: its lines, Error), the result released */
static int me_status(Instance *w, const PythonApi *py, const char *fn, PyObj *result)
{
    int s;
    if (!result) return me_exception(w, py, fn);
    s = result == py->None ? CORE_OK : me_lines(w, py, result);
    py->DecRef(result);
    return s;
}

static int me_changed(Instance *w)   /* and read from now on */
{
    int changed = layer_of(w)->me_changed;
    layer_of(w)->me_changed = 0;
    return changed;
}

static int me_instantiate(Instance *w, const Instantiation *a, const char *folder, const char *fn)
{
    const char *missing = NULL;
    const PythonApi *py = python_api(&missing);
    Layer *layer = layer_of(w);
    PyObj *sys = NULL, *path = NULL, *script = NULL, *cls = NULL, *values = NULL, *io = NULL, *r;
    char *module;
    int gil, s = CORE_OK;
    if (!py) {   /* not a CPython of the C API we use */
        core_say(w, CORE_ERROR, FMI_RULE_FMT_MISSING_FUNCTION, a->name, missing, "Python " NATIVE_PY_VERSION);
        return CORE_ERROR;
    }
    if (!(module = resources_script(folder))) {   /* resources_folder read it a moment ago */
        core_say(w, CORE_ERROR, FMI_RULE_FMT_SLAVEMODULE_MISSING, folder);
        return CORE_ERROR;
    }
    gil = py->GILState_Ensure();
    /* the FMU's script and bundle first on the path, as pythonfmu(3) put them (the Python side
       drops a repeated entry) */
    if (!(sys = py->Import_ImportModule("sys")) || !(path = py->Object_GetAttrString(sys, "path"))
        || !(r = py->Object_CallMethod(path, "insert", "is", 0, folder))
        || (py->DecRef(r), !(script = py->Import_ImportModule(module)))
        || !(cls = py->Object_GetAttrString(script, NATIVE_MODEL_IDENTIFIER))
        || !(values = py->MemoryView_FromMemory((char *)layer->value, (long)sizeof layer->value, PY_BUF_WRITE))
        || !(io = py->MemoryView_FromMemory((char *)layer->io, (long)sizeof layer->io, PY_BUF_WRITE))
        || !(layer->me = py->Object_CallMethod(cls, "model_exchange", "ssOO", a->name, folder, values, io)))
        s = me_exception(w, py, fn);
    if (io) py->DecRef(io);
    if (values) py->DecRef(values);
    if (cls) py->DecRef(cls);
    if (script) py->DecRef(script);
    if (path) py->DecRef(path);
    if (sys) py->DecRef(sys);
    py->GILState_Release(gil);
    free(module);
    layer->io[IO_NEXT_EVENT] = INFINITY;
    w->inner = layer;   /* no pythonfmu instance: a pointer of its own for the registry */
    return s;
}

static void me_free(Instance *w)
{
    const PythonApi *py = python_api(NULL);
    int gil;
    /* a host freeing at its exit after pythonfmu(3) finalized the interpreter they started: the
       object went with it */
    if (!py->IsInitialized()) return;
    gil = py->GILState_Ensure();
    py->DecRef(layer_of(w)->me);
    py->GILState_Release(gil);
}

int backend_me_get_states(Instance *w, const char *fn, double x[])
{
    const PythonApi *py = python_api(NULL);
    int gil = py->GILState_Ensure(), s;
    s = me_status(w, py, fn, py->Object_CallMethod(layer_of(w)->me, "states", "is", me_changed(w), fn));
    py->GILState_Release(gil);
    if (s == CORE_OK) memcpy(x, layer_of(w)->io, sizeof(double) * FMI_RULE_N_CONTINUOUS_STATES);
    return s;
}

int backend_me_set_states(Instance *w, const char *fn, const double x[])
{
    const PythonApi *py = python_api(NULL);
    int gil, s;
    memcpy(layer_of(w)->io, x, sizeof(double) * FMI_RULE_N_CONTINUOUS_STATES);
    gil = py->GILState_Ensure();
    s = me_status(w, py, fn, py->Object_CallMethod(layer_of(w)->me, "set_states", "s", fn));
    py->GILState_Release(gil);
    return s;
}

int backend_me_evaluate(Instance *w, const char *fn, double t)
{
    const PythonApi *py = python_api(NULL);
    int initialization = w->state == FMI_RULE_INITIALIZATION, gil, s;
    if (initialization) {   /* the model made from what is set now, when the table accepts it */
        char problems[CORE_MAX_PROBLEMS][CORE_PROBLEM_LENGTH];
        if (core_value_problems(w, problems, CORE_MAX_PROBLEMS, 1) > 0) return CORE_OK;
        t = w->start_time;
    }
    gil = py->GILState_Ensure();
    s = me_status(w, py, fn, py->Object_CallMethod(layer_of(w)->me, "evaluate", "idis", me_changed(w), t,
                                                   initialization, fn));
    py->GILState_Release(gil);
    return s;
}

int backend_me_derivatives(Instance *w, const char *fn, double dx[])
{
    (void)fn;
    memcpy(dx, layer_of(w)->io + IO_DX, sizeof(double) * FMI_RULE_N_CONTINUOUS_STATES);
    return CORE_OK;
}

int backend_me_event(Instance *w, const char *fn, double t, double *next_event)
{
    const PythonApi *py = python_api(NULL);
    int gil, s;
    layer_of(w)->io[IO_NEXT_EVENT] = *next_event;
    gil = py->GILState_Ensure();
    s = me_status(w, py, fn, py->Object_CallMethod(layer_of(w)->me, "event", "ids", me_changed(w), t, fn));
    py->GILState_Release(gil);
    if (s == CORE_OK) *next_event = layer_of(w)->io[IO_NEXT_EVENT];
    return s;
}

static int me_exit_initialization(Instance *w)
{
    const char *fn = FMI_RULE_FMI_VERSION == 2 ? "fmi2ExitInitializationMode" : "fmi3ExitInitializationMode";
    const PythonApi *py = python_api(NULL);
    int gil = py->GILState_Ensure(), s;
    s = me_status(w, py, fn, py->Object_CallMethod(layer_of(w)->me, "exit_initialization", "ids", me_changed(w),
                                                   w->start_time, fn));
    py->GILState_Release(gil);
    return s;
}

static int me_reset(Instance *w)
{
    const char *fn = FMI_RULE_FMI_VERSION == 2 ? "fmi2Reset" : "fmi3Reset";
    const PythonApi *py = python_api(NULL);
    int gil = py->GILState_Ensure(), s;
    layer_of(w)->me_changed = 0;
    s = me_status(w, py, fn, py->Object_CallMethod(layer_of(w)->me, "reset", "s", fn));
    py->GILState_Release(gil);
    return s;
}

/* bytes from the Python side (a saved state) into *body (reused when it fits); a str: its lines */
static int me_state_bytes(Instance *w, const PythonApi *py, const char *fn, PyObj *r, MeState **body)
{
    char *bytes = NULL;
    long n = 0;
    MeState *st;
    if (!r) return me_exception(w, py, fn);
    if (r != py->None && py->Bytes_AsStringAndSize(r, &bytes, &n) == 0) {
        st = *body && (*body)->n == (size_t)n ? *body : (MeState *)malloc(sizeof *st + (size_t)n);
        if (!st) {
            py->DecRef(r);
            core_say(w, CORE_ERROR, FMI_RULE_FMT_STATE_OUT_OF_MEMORY, w->name);
            return CORE_ERROR;
        }
        if (*body && st != *body) free(*body);
        st->n = (size_t)n;
        memcpy(st->bytes, bytes, (size_t)n);
        *body = st;
        py->DecRef(r);
        return CORE_OK;
    }
    py->Err_Clear();
    return me_status(w, py, fn, r);   /* a str: why not */
}

static int me_get_state(Instance *w, void **body)
{
    const char *fn = FMI_RULE_FMI_VERSION == 2 ? "fmi2GetFMUstate" : "fmi3GetFMUState";
    const PythonApi *py = python_api(NULL);
    int gil = py->GILState_Ensure(), s;
    s = me_state_bytes(w, py, fn, py->Object_CallMethod(layer_of(w)->me, "get_state", "si", fn, w->state),
                       (MeState **)body);
    py->GILState_Release(gil);
    return s;
}

static int me_set_state(Instance *w, MeState *st)
{
    const char *fn = FMI_RULE_FMI_VERSION == 2 ? "fmi2SetFMUstate" : "fmi3SetFMUState";
    const PythonApi *py = python_api(NULL);
    int gil = py->GILState_Ensure(), s;
    PyObj *view = py->MemoryView_FromMemory((char *)st->bytes, (long)st->n, PY_BUF_READ);
    s = view ? me_status(w, py, fn, py->Object_CallMethod(layer_of(w)->me, "set_state", "Os", view, fn))
             : me_exception(w, py, fn);
    if (view) py->DecRef(view);
    py->GILState_Release(gil);
    layer_of(w)->me_changed = 0;
    return s;
}

static int me_deserialize(Instance *w, const unsigned char *bytes, size_t size, const char *fn, void **body)
{
    const PythonApi *py = python_api(NULL);
    int gil = py->GILState_Ensure(), s;
    PyObj *view = py->MemoryView_FromMemory((char *)bytes, (long)size, PY_BUF_READ);
    MeState *st = NULL;
    s = view ? me_state_bytes(w, py, fn, py->Object_CallMethod(layer_of(w)->me, "from_bytes", "Os", view, fn), &st)
             : me_exception(w, py, fn);
    if (view) py->DecRef(view);
    py->GILState_Release(gil);
    if (s == CORE_OK) *body = st;
    return s;
}

int backend_instantiate(Instance *w, const Instantiation *a)
{
    const char *fn = FMI_RULE_FMI_VERSION == 2 ? "fmi2Instantiate" : "fmi3InstantiateCoSimulation";
    char *why = NULL, *folder;
    if (a->model_exchange) fn = FMI_RULE_FMI_VERSION == 2 ? "fmi2Instantiate" : "fmi3InstantiateModelExchange";
    folder = resources_folder(a->resources, &why);
    if (!folder) {
        core_say(w, CORE_ERROR, FMI_RULE_FMT_CALL_FAILED, a->name, fn, why ? why : FMI_RULE_FMT_OUT_OF_MEMORY);
        free(why);
        return CORE_ERROR;
    }
    Layer *layer = (Layer *)calloc(1, sizeof *layer);
    if (!layer) { free(folder); core_say(w, CORE_ERROR, FMI_RULE_FMT_INSTANCE_OUT_OF_MEMORY, a->name, fn); return CORE_ERROR; }
    w->backend = layer;
    if (a->model_exchange) {
        int s = me_instantiate(w, a, folder, fn);
        free(folder);
        if (s != CORE_OK) { free(w->backend); w->backend = NULL; }
        return s;
    }
#if FMI_RULE_FMI_VERSION == 2
    {
        const fmi2CallbackFunctions *cb = (const fmi2CallbackFunctions *)a->callbacks;
        layer->callbacks.logger = inner_logger;
        layer->callbacks.allocateMemory = cb ? cb->allocateMemory : NULL;
        layer->callbacks.freeMemory = cb ? cb->freeMemory : NULL;
        layer->callbacks.componentEnvironment = w;
        /* pythonfmu's logger passes nothing on unless logging is on: always on, the core filters */
        w->inner = o_fmi2Instantiate(a->name, (fmi2Type)a->fmu_type, a->token, folder, &layer->callbacks,
                                     a->visible, fmi2True);
    }
#else
    calling = w;
    /* pythonfmu3's logger drops debug messages unless logging is on: always on, the core filters */
    w->inner = o_fmi3InstantiateCoSimulation(a->name, a->token, folder, a->visible, 1, 0, a->early_return,
                                             a->required, a->n_required, w, inner_logger, NULL);
    calling = NULL;
    layer->script = resources_script(folder);
#endif
    free(folder);
    if (!w->inner) {
        core_say(w, CORE_ERROR, FMI_RULE_FMT_COULD_NOT_CREATE, a->name, fn, NATIVE_ORIGINAL_KIND);
        free(layer->script);
        free(w->backend);
        w->backend = NULL;
        return CORE_ERROR;
    }
    refresh(w, 1);
    return CORE_OK;
}

void backend_free(Instance *w)
{
    /* After Fatal the original has released the Python objects but kept the pointers; its
       freeInstance would release them again. Leak it instead. */
    if (layer_of(w) && layer_of(w)->me) me_free(w);
    else if (w->state != FMI_RULE_FATAL && O(FreeInstance)) {
        calling = w;
        O(FreeInstance)(w->inner);
        calling = NULL;
    }
    if (layer_of(w)) free(layer_of(w)->script);
    free(w->backend);
    w->backend = NULL;
}

/* ---- the state machine's steps ------------------------------------------------------------------ */
#if FMI_RULE_FMI_VERSION == 3
/* pythonfmu3 0.3.4 drops fmi3EnterInitializationMode's startTime (cppfmu calls the slave's
   enter_initialization_mode() without it), so outputs read in Initialization Mode would be those
   of t = 0: the slave's class is handed startTime just before the call is forwarded, the GIL
   held across both, so that the slave taking it is this call's (esoservo/fmi_layer/slave3.py) */
static int enter_initialization3(Instance *w, int tolerance_defined, double tolerance, double start,
                                 int stop_defined, double stop)
{
    const PythonApi *py = layer_of(w)->script ? python_api(NULL) : NULL;
    PyObj *script = NULL, *cls = NULL, *r = NULL;
    int gil = 0, s;
    if (py) {
        gil = py->GILState_Ensure();
        if ((script = py->Import_ImportModule(layer_of(w)->script))
            && (cls = py->Object_GetAttrString(script, NATIVE_MODEL_IDENTIFIER)))
            r = py->Object_CallMethod(cls, "hand_start_time", "d", start);
        if (r) py->DecRef(r);
        else py->Err_Clear();   /* not with the bundle built beside it; else: t = 0's outputs */
    }
    s = FORWARD(w, o_fmi3EnterInitializationMode(w->inner, tolerance_defined, tolerance, start, stop_defined,
                                                 stop));
    if (py) {
        if (cls) py->DecRef(cls);
        if (script) py->DecRef(script);
        py->GILState_Release(gil);
    }
    return s;
}
#endif

int backend_setup(Instance *w, int tolerance_defined, double tolerance, double start, int stop_defined, double stop)
{
    if (layer_of(w)->me) return CORE_OK;   /* the core keeps the times */
#if FMI_RULE_FMI_VERSION == 2
    NEED(w, fmi2SetupExperiment);
    return FORWARD(w, o_fmi2SetupExperiment(w->inner, tolerance_defined, tolerance, start, stop_defined, stop));
#else
    NEED(w, fmi3EnterInitializationMode);   /* the core keeps the times; the slave gets startTime */
    return enter_initialization3(w, tolerance_defined, tolerance, start, stop_defined, stop);
#endif
}

int backend_enter_initialization(Instance *w)
{
    if (layer_of(w)->me) return CORE_OK;
#if FMI_RULE_FMI_VERSION == 2
    NEED(w, fmi2EnterInitializationMode);
    return FORWARD(w, o_fmi2EnterInitializationMode(w->inner));
#else
    (void)w;
    return CORE_OK;
#endif
}

#define PLAIN(function, name) \
    int function(Instance *w) \
    { \
        if (layer_of(w)->me) return CORE_OK; \
        if (!O(name)) return missing(w, O_NAME(name)); \
        return FORWARD(w, O(name)(w->inner)); \
    }
PLAIN(backend_terminate, Terminate)

int backend_exit_initialization(Instance *w)
{
    int s;
    if (layer_of(w)->me) return me_exit_initialization(w);
    if (!O(ExitInitializationMode)) return missing(w, O_NAME(ExitInitializationMode));
    s = FORWARD(w, O(ExitInitializationMode)(w->inner));
    if (s < CORE_FATAL) refresh(w, 0);
    return s;
}

int backend_reset(Instance *w)
{
    int s;
    if (layer_of(w)->me) return me_reset(w);
    if (!O(Reset)) return missing(w, O_NAME(Reset));
    s = FORWARD(w, O(Reset)(w->inner));
    if (s < CORE_FATAL) refresh(w, 1);
    return s;
}

/* ---- values ------------------------------------------------------------------------------------- */
#if FMI_RULE_FMI_VERSION == 2
static GetValues *const getters[FMI_RULE_N_TYPES] = {&o_fmi2GetReal, &o_fmi2GetInteger, &o_fmi2GetBoolean, &o_fmi2GetString};
static SetValues *const setters[FMI_RULE_N_TYPES] = {&o_fmi2SetReal, &o_fmi2SetInteger, &o_fmi2SetBoolean, &o_fmi2SetString};
#define VALUES_ARGS(n)
#else
static GetValues *const getters[FMI_RULE_N_TYPES] = {&o_fmi3GetFloat64, &o_fmi3GetInt32, &o_fmi3GetBoolean, &o_fmi3GetString};
static SetValues *const setters[FMI_RULE_N_TYPES] = {&o_fmi3SetFloat64, &o_fmi3SetInt32, &o_fmi3SetBoolean, &o_fmi3SetString};
#define VALUES_ARGS(n) , (n)   /* nValues: our variables are scalars */
#endif
static GetValues *const *getters_table(void) { return getters; }

/* the copy's values of vr[] in the FMI version's C type */
static void from_copy(Instance *w, int type, const unsigned vr[], size_t n, void *values)
{
    const double *value = layer_of(w)->value;
    size_t k;
    for (k = 0; k < n; k++) {
        if (type == FMI_RULE_REAL) ((double *)values)[k] = value[vr[k]];
#if FMI_RULE_FMI_VERSION == 3
        else if (type == FMI_RULE_BOOLEAN) ((_Bool *)values)[k] = value[vr[k]] != 0.0;
#endif
        else ((int *)values)[k] = (int)value[vr[k]];
    }
}

int backend_get(Instance *w, int type, const unsigned vr[], size_t n, void *values)
{
    GetValues get = *getters[type];
    char problems[CORE_MAX_PROBLEMS][CORE_PROBLEM_LENGTH];
    int s = CORE_OK;
    if (n == 0) return CORE_OK;   /* nothing to read: pythonfmu is not asked */
    if (layer_of(w)->me) {
        /* Model Exchange: the copy, which the core's evaluation (me_refresh) made current */
        if (type != FMI_RULE_STRING) from_copy(w, type, vr, n, values);
    } else if (!get) return missing(w, fmi_rule_type_names[type]);
    else if (type != FMI_RULE_STRING && (w->state != FMI_RULE_INITIALIZATION
                                    || core_value_problems(w, problems, CORE_MAX_PROBLEMS, 1) > 0)) {
        /* what Python holds is in the copy (in initialization mode outputs follow what is set,
           which Python computes: only from values the table accepts) */
        from_copy(w, type, vr, n, values);
    } else {
        s = FORWARD(w, get(w->inner, vr, n, values VALUES_ARGS(n)));
        /* the copy holds what Python computed last, as the physics backend's block does: read
           while a later value is refused, outputs are those of the last accepted values */
        if (s <= CORE_WARNING) refresh(w, 0);
    }
#if FMI_RULE_FMI_VERSION == 3
    /* the independent variable is the layer's, as in the physics backend: pythonfmu3 drops
       fmi3EnterInitializationMode's startTime (its `time` would read 0.0 until the first step),
       and the layer's machine says where the last successful step ended */
    if (s <= CORE_WARNING && type == FMI_RULE_REAL) {
        size_t k;
        for (k = 0; k < n; k++)
            if ((long)vr[k] == FMI_RULE_VR_INDEPENDENT)
                ((double *)values)[k] = w->t_end_known ? w->t_end : w->start_time;
    }
#endif
    return s;
}

int backend_set(Instance *w, int type, const unsigned vr[], size_t n, const void *values)
{
    SetValues set = *setters[type];
    double *value = layer_of(w)->value;
    size_t k;
    int s;
    if (n == 0) return CORE_OK;   /* nothing to write: pythonfmu is not asked */
    if (layer_of(w)->me) {   /* into the copy; the Python side reads it when it computes next */
        s = CORE_OK;
        layer_of(w)->me_changed = 1;
    } else if (!set) return missing(w, fmi_rule_type_names[type]);
    else s = FORWARD(w, set(w->inner, vr, n, values VALUES_ARGS(n)));
    if (s <= CORE_WARNING && type != FMI_RULE_STRING)
        for (k = 0; k < n; k++) {
            if (type == FMI_RULE_REAL) value[vr[k]] = ((const double *)values)[k];
#if FMI_RULE_FMI_VERSION == 3
            else if (type == FMI_RULE_BOOLEAN) value[vr[k]] = ((const _Bool *)values)[k] ? 1.0 : 0.0;
#endif
            else if (type == FMI_RULE_BOOLEAN) value[vr[k]] = ((const int *)values)[k] != 0;
            else value[vr[k]] = (double)((const int *)values)[k];
        }
    return s;
}

int backend_do_step(Instance *w, double t, double h, int no_set_prior)
{
    int s;
#if FMI_RULE_FMI_VERSION == 2
    NEED(w, fmi2DoStep);
    s = FORWARD(w, o_fmi2DoStep(w->inner, t, h, no_set_prior));
#else
    fmi3Boolean e1 = 0, e2 = 0, e3 = 0;   /* pythonfmu3 writes none of these: the layer does */
    double last = t;
    NEED(w, fmi3DoStep);
    s = FORWARD(w, o_fmi3DoStep(w->inner, t, h, no_set_prior, &e1, &e2, &e3, &last));
#endif
    if (s < CORE_DISCARD) refresh(w, 0);   /* the outputs it computed, which the core checks */
    return s;
}

/* ---- FMU states: the original's ------------------------------------------------------------------- */
int backend_get_state(Instance *w, void **body)
{
    void *inner = NULL;
    int s;
    if (layer_of(w)->me) return me_get_state(w, body);
    NEED(w, ORIGINAL_GET_STATE);
    s = FORWARD(w, o_ORIGINAL_GET_STATE(w->inner, &inner));
    if (s > CORE_WARNING) return s;
    if (*body) backend_free_state(w, *body);   /* updated in place */
    *body = inner;
    return s;
}

/* The copy of every value from the restored state's own bytes (the layout's values in table
   order), as the physics block holds them: 1, or 0 when they cannot be read. Not by asking
   Python: a get in initialization mode makes the Python side build its model from whatever the
   state holds (also values the table refuses), which the native build never does. */
static int values_from_state(Instance *w, void *body)
{
#if SAVED_MODEL_KNOWN
    size_t n = 0, offset = SAVED_HEADER_SIZE;
    unsigned char *bytes;
    int i, ok = 0;
    if ((int)o_ORIGINAL_STATE_SIZE(w->inner, body, &n) > CORE_WARNING || n != SAVED_STATE_SIZE) return 0;
    if (!(bytes = (unsigned char *)malloc(n))) return 0;
    if ((int)o_ORIGINAL_SERIALIZE(w->inner, body, (void *)bytes, n) <= CORE_WARNING
        && memcmp(bytes, SAVED_MAGIC, 8) == 0) {
        double *value = layer_of(w)->value;
        for (i = 0; i < FMI_RULE_N_VARIABLES; i++) {
            if ((long)i == FMI_RULE_VR_INDEPENDENT) continue;
            if (fmi_rule_variables[i].type == FMI_RULE_REAL) { value[i] = saved_get_f64(bytes + offset); offset += 8; }
            else { value[i] = (double)(int32_t)saved_get_u32(bytes + offset); offset += 4; }
        }
        ok = 1;
    }
    free(bytes);
    return ok;
#else
    (void)w; (void)body;
    return 0;
#endif
}

int backend_set_state(Instance *w, void *body)
{
    int s;
    if (layer_of(w)->me) return me_set_state(w, (MeState *)body);
    NEED(w, ORIGINAL_SET_STATE);
    s = FORWARD(w, o_ORIGINAL_SET_STATE(w->inner, body));
    if (s <= CORE_WARNING) {
        calling = w;
        if (!values_from_state(w, body)) refresh(w, 1);
        calling = NULL;
    }
    return s;
}

void backend_free_state(Instance *w, void *body)
{
    if (layer_of(w)->me) { free(body); return; }
    if (body && w->state != FMI_RULE_FATAL && o_ORIGINAL_FREE_STATE) {
        calling = w;
        o_ORIGINAL_FREE_STATE(w->inner, &body);
        calling = NULL;
    }
}

int backend_state_size(Instance *w, void *body, size_t *size)
{
    size_t n = 0;
    int s;
    if (layer_of(w)->me) { *size = ((MeState *)body)->n; return CORE_OK; }
    NEED(w, ORIGINAL_STATE_SIZE);
    s = FORWARD(w, o_ORIGINAL_STATE_SIZE(w->inner, body, &n));
    *size = n;
    return s;
}

int backend_serialize(Instance *w, void *body, unsigned char *out, size_t size)
{
    if (layer_of(w)->me) { memcpy(out, ((MeState *)body)->bytes, ((MeState *)body)->n); (void)size; return CORE_OK; }
    NEED(w, ORIGINAL_SERIALIZE);
    return FORWARD(w, o_ORIGINAL_SERIALIZE(w->inner, body, (void *)out, size));
}

/* The Python side checks the restored parameters (the model's check) at deserialization, after
   the core checked every field, but cannot log there (pythonfmu calls
   the decoder on the class): a refused buffer comes back as a state whose bytes say why
   (table_logic._RefusedState); 1 after that line. */
static int python_refused(Instance *w, void *inner, const char *fn)
{
    size_t n = 0, length = sizeof SAVED_REFUSED_PREFIX - 1;
    int refused = 0;
    char *bytes;
    if ((int)o_ORIGINAL_STATE_SIZE(w->inner, inner, &n) > CORE_WARNING || n > (1u << 20)) return 0;
    bytes = (char *)malloc(n ? n : 1);
    if (bytes && (int)o_ORIGINAL_SERIALIZE(w->inner, inner, (void *)bytes, n) <= CORE_WARNING
        && n >= length && memcmp(bytes, SAVED_REFUSED_PREFIX, length) == 0) {
        char *why = strndup(bytes + length, n - length);
        core_say(w, CORE_ERROR, FMI_RULE_FMT_STATE_REFUSED, w->name, fn, why ? why : FMI_RULE_FMT_OUT_OF_MEMORY);
        free(why);
        refused = 1;
    }
    free(bytes);
    return refused;
}

int backend_deserialize(Instance *w, const unsigned char *bytes, size_t size, const char *fn,
                        const SavedStateHeader *h, void **body)
{
    void *inner = NULL;
    int s;
    (void)h;   /* checked by the core; the model's own checks of the parameters: the Python side */
    if (layer_of(w)->me) return me_deserialize(w, bytes, size, fn, body);
    NEED(w, ORIGINAL_DESERIALIZE);
    s = FORWARD(w, o_ORIGINAL_DESERIALIZE(w->inner, (const void *)bytes, size, &inner));
    if (s <= CORE_WARNING && python_refused(w, inner, fn)) s = CORE_ERROR;
    if (s > CORE_WARNING) {
        if (w->state != FMI_RULE_FATAL && inner) backend_free_state(w, inner);
        return s;
    }
    *body = inner;
    return s;
}
