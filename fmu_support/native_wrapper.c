/*
 * native_wrapper.c - binaries/linux64/<id>.so of a pythonfmu FMU made loadable by
 * native (non-Python) FMI hosts; see NATIVE.md.
 *
 * pythonfmu's own library embeds CPython without linking libpython. It ships
 * unmodified next to this one as <id>_pythonfmu.so. This library exports the FMI 2.0
 * functions and forwards them to it, after making sure the Python C API is there:
 *
 *   - Python host (the C API is in the global scope already, whether the python
 *     executable is static or links libpython): load nothing else;
 *   - native host: dlopen libpython RTLD_GLOBAL (the building Python's file, then the
 *     soname via the normal search), so that pythonfmu and Python's extension modules
 *     (which do not link libpython) find its symbols; pin PYTHONHOME to the building
 *     installation when that is what we loaded; append the building environment's
 *     site-packages to PYTHONPATH.
 *
 * If that fails, fmi2Instantiate logs why through the host's logger and returns NULL.
 *
 * It is also the FMI 2.0 state machine of our Python builds (see "The FMI 2.0 state
 * machine" below and NATIVE.md): calls, value references and writes are checked against
 * tables generated from fmu_support/rules.py before they reach pythonfmu; the resource
 * URI is decoded; Errors the Python side logs make the call return fmi2Error.
 * Once a call returned fmi2Fatal (pythonfmu: a Python exception, after which it has
 * already released the Python instance but kept the pointers) every further call is
 * refused and fmi2FreeInstance does not forward: the half-destroyed instance is leaked
 * rather than freed twice.
 *
 * Build-time values come in as -D string macros (native.py).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <math.h>
#include <pthread.h>
#include <sys/stat.h>

#include "eso_tables.h"     /* generated: fmu_support/ctables.py */

#ifndef NATIVE_PY_VERSION       /* "3.11" */
#define NATIVE_PY_VERSION ""
#endif
#ifndef NATIVE_LIBPYTHON_SONAME /* "libpython3.11.so.1.0" */
#define NATIVE_LIBPYTHON_SONAME ""
#endif
#ifndef NATIVE_LIBPYTHON_PATH   /* absolute path on the building machine */
#define NATIVE_LIBPYTHON_PATH ""
#endif
#ifndef NATIVE_PYTHONHOME       /* "prefix" or "prefix:exec_prefix" */
#define NATIVE_PYTHONHOME ""
#endif
#ifndef NATIVE_STDLIB_LANDMARK  /* <stdlib>/os.py */
#define NATIVE_STDLIB_LANDMARK ""
#endif
#ifndef NATIVE_PYTHONPATH       /* ':'-separated site-packages of the building environment */
#define NATIVE_PYTHONPATH ""
#endif
#ifndef NATIVE_GUID            /* the modelDescription.xml's guid */
#define NATIVE_GUID ""
#endif
#ifndef NATIVE_ORIGINAL         /* "<id>_pythonfmu.so", in this library's folder */
#define NATIVE_ORIGINAL ""
#endif

#define EXPORT __attribute__((visibility("default")))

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

/* The handle the host gets: see "The FMI 2.0 state machine" below. */
typedef struct Instance Instance;

static char load_error[2048];       /* why the original cannot run; empty when fine */
static char load_warning[2048];     /* logged at each fmi2Instantiate */
static char status_text[2048] = "not run";
static int status_code = -1;        /* 0 native host ok, 1 Python host, 2 warning, 3 error */
static void *original;

/* What the constructor did, for tests and diagnostics. */
EXPORT const char *pythonfmu_native_status(int *code)
{
    if (code) *code = status_code;
    return status_text;
}

static void report(int code, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(status_text, sizeof status_text, fmt, ap);
    va_end(ap);
    status_code = code;
    if (code == 3) snprintf(load_error, sizeof load_error, "%s", status_text);
    if (code == 2) snprintf(load_warning, sizeof load_warning, "%s", status_text);
    /* problems also go to stderr, once: some hosts (ecos) show no FMU log messages */
    const char *v = getenv("PYTHONFMU_NATIVE_VERBOSE");
    if (code >= 2 || (v && *v && strcmp(v, "0") != 0)) fprintf(stderr, "pythonfmu-native: %s\n", status_text);
}

static int same_file(const char *a, const char *b)
{
    char ra[PATH_MAX], rb[PATH_MAX];
    return realpath(a, ra) && realpath(b, rb) && strcmp(ra, rb) == 0;
}

/* Does the standard library live under this PYTHONHOME? (else Py_Initialize aborts) */
static int home_has_stdlib(const char *home)
{
    char prefix[PATH_MAX], p[PATH_MAX + 64];
    snprintf(prefix, sizeof prefix, "%.*s", (int)strcspn(home, ":"), home);
    const char *forms[] = {"%s/lib/python" NATIVE_PY_VERSION "/os.py",
                           "%s/lib64/python" NATIVE_PY_VERSION "/os.py"};
    for (int i = 0; i < 2; i++) {
        snprintf(p, sizeof p, forms[i], prefix);
        if (access(p, R_OK) == 0) return 1;
    }
    return 0;
}

/* Append the entries of `extra` to PYTHONPATH that exist and are not there yet. */
static void extend_pythonpath(const char *extra)
{
    if (!*extra) return;
    const char *old = getenv("PYTHONPATH");
    char *out = malloc((old ? strlen(old) : 0) + strlen(extra) + 2);
    char *work = strdup(extra);
    if (!out || !work) { free(out); free(work); return; }
    strcpy(out, old ? old : "");
    for (char *save = NULL, *tok = strtok_r(work, ":", &save); tok; tok = strtok_r(NULL, ":", &save)) {
        size_t n = strlen(tok);
        int present = 0;
        for (const char *p = out; *p;) {
            const char *e = strchr(p, ':');
            size_t len = e ? (size_t)(e - p) : strlen(p);
            if (len == n && strncmp(p, tok, n) == 0) { present = 1; break; }
            if (!e) break;
            p = e + 1;
        }
        if (present || access(tok, F_OK) != 0) continue;
        if (*out) strcat(out, ":");
        strcat(out, tok);
    }
    setenv("PYTHONPATH", out, 1);
    free(out);
    free(work);
}

/* Native host: libpython into the global scope and the environment Python reads. 0 = ok. */
static int prepare_native_host(void)
{
    const char *fix = "Install Python " NATIVE_PY_VERSION " with its shared library (Debian/Ubuntu: "
                      "apt-get install libpython" NATIVE_PY_VERSION "; pyenv: PYTHON_CONFIGURE_OPTS="
                      "--enable-shared), or put the folder holding " NATIVE_LIBPYTHON_SONAME
                      " on LD_LIBRARY_PATH (and PYTHONHOME on that installation's prefix)";
    char first_error[512] = "";
    void *h = NULL;
    if (*NATIVE_LIBPYTHON_PATH) {
        h = dlopen(NATIVE_LIBPYTHON_PATH, RTLD_NOW | RTLD_GLOBAL);
        if (!h) snprintf(first_error, sizeof first_error, "%s", dlerror());
    }
    if (!h) h = dlopen(NATIVE_LIBPYTHON_SONAME, RTLD_NOW | RTLD_GLOBAL);
    if (!h) {
        report(3, "this FMU runs Python code and needs Python " NATIVE_PY_VERSION "'s shared library "
                  NATIVE_LIBPYTHON_SONAME ", which was not found (tried %s: %s; then the library search "
                  "path: %s). %s.", NATIVE_LIBPYTHON_PATH, first_error, dlerror(), fix);
        return -1;
    }
    Dl_info info;
    void *sym = dlsym(h, "Py_Initialize");
    const char *loaded = (sym && dladdr(sym, &info) && info.dli_fname) ? info.dli_fname : "?";

    const char *home = getenv("PYTHONHOME");
    const char *home_note = "PYTHONHOME set by the user";
    if (home && *home) {
        if (!home_has_stdlib(home)) {
            report(3, "PYTHONHOME=%s has no standard library of Python " NATIVE_PY_VERSION
                      " (no lib/python" NATIVE_PY_VERSION "/os.py): Python would abort the process. "
                      "Set PYTHONHOME to the prefix of a Python " NATIVE_PY_VERSION
                      " installation, or unset it.", home);
            return -1;
        }
    } else if (*NATIVE_PYTHONHOME && same_file(loaded, NATIVE_LIBPYTHON_PATH)) {
        if (access(NATIVE_STDLIB_LANDMARK, R_OK) != 0) {
            report(3, "the standard library of Python " NATIVE_PY_VERSION " (" NATIVE_STDLIB_LANDMARK
                      ") is missing although %s is there: Python would abort the process. Set "
                      "PYTHONHOME to the prefix of a complete Python " NATIVE_PY_VERSION
                      " installation.", loaded);
            return -1;
        }
        setenv("PYTHONHOME", NATIVE_PYTHONHOME, 1);
        home_note = "PYTHONHOME=" NATIVE_PYTHONHOME;
    } else {
        home_note = "PYTHONHOME left unset";
    }
    extend_pythonpath(NATIVE_PYTHONPATH);
    const char *pp = getenv("PYTHONPATH");
    report(0, "loaded %s globally; %s; PYTHONPATH=%s", loaded, home_note, pp ? pp : "");
    return 0;
}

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
static void (*o_finalizePythonInterpreter)(void);

__attribute__((constructor)) static void load_original(void)
{
    /* Python host (fmpy, libcosimpy, ...): the C API is there already, static or shared. */
    void *is_init = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (is_init) {
        const char *(*get_version)(void) = (const char *(*)(void))dlsym(RTLD_DEFAULT, "Py_GetVersion");
        const char *v = get_version ? get_version() : "";
        size_t n = strlen(NATIVE_PY_VERSION);
        if (n && (strncmp(v, NATIVE_PY_VERSION, n) != 0 || (v[n] != '.' && v[n] != ' ' && v[n] != '+')))
            report(2, "this FMU was built for Python " NATIVE_PY_VERSION " but the host process runs "
                      "Python %.20s; its Python code may fail. Rebuild the FMU with the host's Python.", v);
        else
            report(1, "Python host (Python %.20s): libpython not loaded", v);
    } else if (prepare_native_host() != 0) {
        return;
    }

    /* The original sits next to us. */
    Dl_info self;
    char path[PATH_MAX];
    if (!dladdr((void *)load_original, &self) || !self.dli_fname) {
        report(3, "cannot find the folder of this library");
        return;
    }
    snprintf(path, sizeof path, "%s", self.dli_fname);
    char *slash = strrchr(path, '/');
    size_t dir = slash ? (size_t)(slash - path + 1) : 0;
    snprintf(path + dir, sizeof path - dir, "%s", NATIVE_ORIGINAL);
    original = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!original) {
        report(3, "cannot load pythonfmu's library of this FMU: %s", dlerror());
        return;
    }
#define RESOLVE(n) o_##n = (__typeof__(o_##n))dlsym(original, #n);
    FMI2_FUNCTIONS(RESOLVE)
    o_finalizePythonInterpreter = (void (*)(void))dlsym(original, "finalizePythonInterpreter");
    /* pythonfmu's static Python-state pointer is destroyed by an exit handler the original
       registered while loading, then reset again by its ELF destructor: a use-after-free.
       Exit handlers run last in, first out, so this reset runs first and leaves both later
       steps an empty pointer. (We are linked -z nodelete: still mapped at exit.) */
    if (o_finalizePythonInterpreter) atexit(o_finalizePythonInterpreter);
}

/* pythonfmu's Python-state reset; fmu_support/slave.py registers it as an exit handler. */
EXPORT void finalizePythonInterpreter(void)
{
    if (o_finalizePythonInterpreter) o_finalizePythonInterpreter();
}

/* ==========================================================================================
 * The FMI 2.0 state machine of our Python builds (fmu_support/rules.py, as C tables in
 * eso_tables.h, generated by fmu_support/ctables.py from the modelDescription.xml).
 * Every call is checked here BEFORE it reaches pythonfmu: the instance pointer is a live
 * instance of ours, the call is allowed in the instance's state, the value references
 * exist and have the call's type, a write is allowed for each variable (all checked,
 * then all forwarded, so a refused call changes nothing), doStep's arguments are legal.
 * A refusal logs one line and returns fmi2Error.
 * pythonfmu gets our logger (env = our instance): messages with status Error logged
 * while a call runs turn that call's status into fmi2Error (the Python side logs Error
 * exactly when the call must fail: pythonfmu 0.7.0 can only return OK/Discard from
 * Python); errors reach the host whatever loggingOn says, OK-status (debug) messages only
 * when the host asked for them; every message goes out as "%s" (text is not a format).
 * ========================================================================================== */

#define LIVE_MAGIC 0x45534f57u    /* "ESOW" */
#define STATE_MAGIC 0x45534f53u   /* "ESOS" */

struct Instance {
    unsigned magic;
    fmi2Component inner;            /* pythonfmu's component */
    int state;                      /* ESO_INSTANTIATED ... */
    char fatal_in[48];              /* the call that returned fmi2Fatal */
    fmi2CallbackLogger logger;      /* the host's, copied: its struct need not outlive the call */
    fmi2ComponentEnvironment env;
    fmi2CallbackFunctions inner_cb; /* what pythonfmu keeps a pointer to: our logger, env = this */
    int logging_on;                 /* the host's debug logging setting ... */
    size_t n_categories;            /* ... and categories (0: all) */
    char **categories;
    int logged_error;               /* pythonfmu logged status Error/Fatal during this call */
    double start_time;              /* s, from fmi2SetupExperiment */
    double t_end;                   /* s, where the last step ended (start_time before) */
    char *name;
    struct Instance *next;          /* the registry of live instances */
};

/* An FMU state: pythonfmu's and the state machine's. */
typedef struct {
    unsigned magic;
    fmi2FMUstate inner;
    int state;
    double start_time, t_end;
} SavedState;

/* the header of a serialized FMU state, before pythonfmu's bytes */
typedef struct {
    unsigned magic;
    int state;
    double start_time, t_end;
} SavedHeader;

static Instance *live;
static pthread_mutex_t live_lock = PTHREAD_MUTEX_INITIALIZER;

static char *format_alloc(const char *fmt, va_list ap)
{
    va_list copy;
    va_copy(copy, ap);
    int n = vsnprintf(NULL, 0, fmt, copy);
    va_end(copy);
    if (n < 0) return NULL;
    char *out = malloc((size_t)n + 1);
    if (out) vsnprintf(out, (size_t)n + 1, fmt, ap);
    return out;
}

/* x with the fewest digits that read back as x (as Python's repr) */
static const char *shortest(char buf[32], double x)
{
    for (int digits = 1; digits <= 17; digits++) {
        snprintf(buf, 32, "%.*g", digits, x);
        if (strtod(buf, NULL) == x || x != x) break;
    }
    if (isfinite(x) && !strpbrk(buf, ".e")) strcat(buf, ".0");   /* 1.0, not 1 */
    return buf;
}

static const char *category_of(fmi2Status status)
{
    switch (status) {
    case fmi2OK: return "logAll";
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logStatusPending";
    }
}

/* One message to the host: never formatted a second time (instance names may hold '%'). */
static void log_to(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, fmi2String name,
                   fmi2Status status, const char *category, const char *msg)
{
    if (logger) logger(env, name ? name : "", status, category ? category : category_of(status), "%s", msg);
    else fprintf(stderr, "pythonfmu-native: %s\n", msg);
}

/* Our own lines: "<instance>: ..." (the formats of eso_tables.h carry the instance first). */
static void say(Instance *w, fmi2Status status, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    char *msg = format_alloc(fmt, ap);
    va_end(ap);
    log_to(w->logger, w->env, w->name, status, NULL, msg ? msg : fmt);
    free(msg);
}

static void say_to(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, fmi2String name,
                   const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    char *msg = format_alloc(fmt, ap);
    va_end(ap);
    log_to(logger, env, name, fmi2Error, NULL, msg ? msg : fmt);
    free(msg);
}

static int category_enabled(const Instance *w, const char *category)
{
    if (!w->logging_on) return 0;
    if (w->n_categories == 0) return 1;
    for (size_t i = 0; i < w->n_categories; i++)
        if (category && strcmp(w->categories[i], category) == 0) return 1;
    return 0;
}

/* The logger pythonfmu calls; its message is plain text. */
static void inner_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                         fmi2String category, fmi2String message, ...)
{
    (void)name;
    Instance *w = (Instance *)env;
    if (!w || w->magic != LIVE_MAGIC) return;
    if (status == fmi2Error || status == fmi2Fatal) w->logged_error = 1;
    if ((status == fmi2OK || status == fmi2Pending) && !category_enabled(w, category)) return;
    log_to(w->logger, w->env, w->name, status, category, message ? message : "");
}

/* A live instance of ours, or NULL (then nothing of it is touched). */
static Instance *find(fmi2Component c, const char *fn)
{
    if (!c) return NULL;
    Instance *w;
    pthread_mutex_lock(&live_lock);
    for (w = live; w && w != (Instance *)c; w = w->next) {}
    pthread_mutex_unlock(&live_lock);
    if (!w) fprintf(stderr, "pythonfmu-native: %s: %p is not a live instance of this FMU (freed "
                            "already, or never returned by fmi2Instantiate); the call is refused\n", fn, c);
    return w;
}

static void unregister(Instance *w)
{
    pthread_mutex_lock(&live_lock);
    for (Instance **p = &live; *p; p = &(*p)->next)
        if (*p == w) { *p = w->next; break; }
    pthread_mutex_unlock(&live_lock);
}

static fmi2Status refuse_after_fatal(Instance *w, const char *fn)
{
    say(w, fmi2Error, "%s refused: this instance returned fmi2Fatal from %s (a Python exception, "
        "reported above); only fmi2FreeInstance is allowed now", fn, w->fatal_in);
    return fmi2Error;
}

/* Is `call` allowed in the instance's state? Logs the refusal. */
static int allowed(Instance *w, int call)
{
    if (w->state == ESO_FATAL) { refuse_after_fatal(w, eso_calls[call].name); return 0; }
    if (eso_calls[call].mask & ESO_BIT(w->state)) return 1;
    say(w, fmi2Error, ESO_FMT_CALL_REFUSED, w->name, eso_calls[call].name, eso_state_names[w->state],
        eso_calls[call].allowed);
    return 0;
}

static fmi2Status missing(Instance *w, const char *fn)
{
    say(w, fmi2Error, "%s: %s is not provided by pythonfmu's library", w->name, fn);
    return fmi2Error;
}

/* The status of a forwarded call and the state it leads to. */
static fmi2Status finish(Instance *w, int call, fmi2Status s)
{
    if (s < fmi2Error && w->logged_error) s = fmi2Error;   /* the Python side logged an Error */
    if (s == fmi2Fatal) {
        w->state = ESO_FATAL;
        snprintf(w->fatal_in, sizeof w->fatal_in, "%s", eso_calls[call].name);
    } else if (s == fmi2Error) {
        w->state = ESO_ERROR;
    } else if (eso_calls[call].next >= 0 && s != fmi2Discard) {
        w->state = eso_calls[call].next;
    }
    return s;
}

#define BEGIN(fn) \
    Instance *w = find(c, #fn); \
    if (!w) return fmi2Error; \
    if (!allowed(w, ESO_CALL_##fn)) return fmi2Error; \
    if (!o_##fn) return missing(w, #fn); \
    w->logged_error = 0

#define FORWARD(fn, ...) do { \
        BEGIN(fn); \
        return finish(w, ESO_CALL_##fn, o_##fn(w->inner, ##__VA_ARGS__)); \
    } while (0)

/* Value references exist, have `type` and,
   when writing, may be set in this state: all checked before anything is forwarded. */
static int check_refs(Instance *w, const char *fn, const fmi2ValueReference vr[], size_t n,
                      const void *values, int type, int writing)
{
    if (n == 0) return 1;
    if (!vr || !values) {
        say(w, fmi2Error, "%s: %s: vr[] or value[] is NULL with nvr = %zu", w->name, fn, n);
        return 0;
    }
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= ESO_N_VARIABLES || eso_variables[vr[i]].type != type) {
            say(w, fmi2Error, ESO_FMT_UNKNOWN_VR, w->name, fn, vr[i], eso_type_names[type], eso_known_vrs[type]);
            return 0;
        }
    }
    if (!writing) return 1;
    for (size_t i = 0; i < n; i++) {
        const eso_variable *v = &eso_variables[vr[i]];
        const char *rule = eso_set_rules[v->set_rule][w->state];
        if (rule) {
            say(w, fmi2Error, ESO_FMT_SET_REFUSED, w->name, v->name, v->causality, v->variability,
                eso_state_names[w->state], rule);
            return 0;
        }
    }
    return 1;
}

#define GET_SET(fn, type, writing, ...) do { \
        BEGIN(fn); \
        if (!check_refs(w, #fn, vr, n, v, type, writing)) return fmi2Error; \
        return finish(w, ESO_CALL_##fn, o_##fn(w->inner, vr, n, v)); \
    } while (0)

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

static int valid_utf8(const unsigned char *s)
{
    while (*s) {
        int extra;
        if (*s < 0x80) { s++; continue; }
        else if ((*s & 0xE0) == 0xC0 && *s >= 0xC2) extra = 1;
        else if ((*s & 0xF0) == 0xE0) extra = 2;
        else if ((*s & 0xF8) == 0xF0 && *s <= 0xF4) extra = 3;
        else return 0;
        s++;
        for (int i = 0; i < extra; i++, s++)
            if ((*s & 0xC0) != 0x80) return 0;
    }
    return 1;
}

static int hex_value(char ch)
{
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

/* The resources folder named by fmuResourceLocation (file:///p, file://localhost/p, file:/p,
   percent-encoded; or a plain absolute path, taken as it is), checked to be what pythonfmu
   will read. Returns a malloc'ed path, or NULL with the reason in `why` (malloc'ed). */
static char *resources_folder(const char *location, char **why)
{
#define WHY(...) do { *why = NULL; if (asprintf(why, __VA_ARGS__) < 0) *why = NULL; free(path); return NULL; } while (0)
    char *path = NULL;
    if (!location || !*location)
        WHY("no fmuResourceLocation given: this FMU runs the Python code in its resources folder");
    const char *p = NULL;
    int decode = 1;
    if (strncmp(location, "file://localhost/", 17) == 0) p = location + 16;
    else if (strncmp(location, "file:///", 8) == 0) p = location + 7;
    else if (strncmp(location, "file://", 7) == 0)
        WHY("fmuResourceLocation %s names another host; only local folders (file:///...) are supported", location);
    else if (strncmp(location, "file:/", 6) == 0) p = location + 5;
    else if (location[0] == '/') { p = location; decode = 0; }
    else
        WHY("fmuResourceLocation %s is neither a file URI (file:///...) nor an absolute path", location);
    path = malloc(strlen(p) + 1);
    if (!path) WHY("out of memory");
    char *out = path;
    for (; *p; p++) {
        if (decode && *p == '%') {
            int hi = hex_value(p[1]), lo = hi < 0 ? -1 : hex_value(p[2]);
            if (lo < 0 || (hi == 0 && lo == 0))
                WHY("fmuResourceLocation %s: '%%' must be followed by two hexadecimal digits (not %%00)", location);
            *out++ = (char)(hi * 16 + lo);
            p += 2;
        } else if (decode && (*p == '?' || *p == '#')) {
            break;   /* a query or fragment names no folder */
        } else {
            *out++ = *p;
        }
    }
    *out = '\0';
    while (out - path > 1 && out[-1] == '/') *--out = '\0';
    if (!valid_utf8((const unsigned char *)path))
        WHY("the resources folder %s is not valid UTF-8: the FMU's Python code cannot be imported from it; "
            "extract the FMU to a folder whose name is UTF-8", path);
    /* pythonfmu 0.7.0 turns every "%20" into a space and cuts the first "file://" */
    if (strstr(path, "%20") || strstr(path, "file://"))
        WHY("the resources folder %s contains \"%%20\" or \"file://\", which pythonfmu 0.7.0 rewrites; "
            "extract the FMU to another folder", path);
    struct stat st;
    if (stat(path, &st) != 0 || !S_ISDIR(st.st_mode))
        WHY("the FMU's resources folder %s does not exist (fmuResourceLocation %s): it holds this FMU's "
            "Python code; extract the whole FMU archive", path, location);
    /* what pythonfmu reads first: slavemodule.txt names the script <module>.py */
    char *file = NULL, line[512] = "";
    if (asprintf(&file, "%s/slavemodule.txt", path) < 0) WHY("out of memory");
    FILE *f = fopen(file, "r");
    free(file);
    if (!f || !fgets(line, sizeof line, f)) {
        if (f) fclose(f);
        WHY("%s/slavemodule.txt is missing or empty: the resources folder is not the one of this FMU "
            "or was not extracted completely", path);
    }
    fclose(f);
    line[strcspn(line, "\r\n")] = '\0';
    if (asprintf(&file, "%s/%s.py", path, line) < 0) WHY("out of memory");
    int readable = access(file, R_OK) == 0;
    free(file);
    if (!*line || !readable)
        WHY("%s/%s.py (the model script named by slavemodule.txt) is missing: the resources folder is not "
            "the one of this FMU or was not extracted completely", path, line);
    return path;
#undef WHY
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging)
{
    fmi2CallbackLogger logger = cb ? cb->logger : NULL;
    fmi2ComponentEnvironment env = cb ? cb->componentEnvironment : NULL;
    const char *shown = name ? name : "";
    if (*load_error || !o_fmi2Instantiate) {
        log_to(logger, env, shown, fmi2Error, NULL,
               *load_error ? load_error : "pythonfmu's library has no fmi2Instantiate");
        return NULL;
    }
    if (*load_warning) log_to(logger, env, shown, fmi2Warning, NULL, load_warning);
    if (!name || !name[strspn(name, " \t\r\n")]) {
        say_to(logger, env, shown, "fmi2Instantiate: the instance name must be a non-empty string "
               "(with a character that is not white space), FMI 2.0 section 2.1.5");
        return NULL;
    }
    if (!valid_utf8((const unsigned char *)name)) {
        say_to(logger, env, "?", "fmi2Instantiate: the instance name is not valid UTF-8; use a UTF-8 "
               "name (any characters)");
        return NULL;
    }
    if (type != fmi2CoSimulation) {
        say_to(logger, env, name, "%s: fmi2Instantiate: this FMU implements Co-Simulation only "
               "(fmuType = %d given, fmi2CoSimulation = 1)", name, (int)type);
        return NULL;
    }
    if (!guid || strcmp(guid, NATIVE_GUID) != 0) {
        say_to(logger, env, name, "%s: fmi2Instantiate: GUID %s is not this FMU's %s (its "
               "modelDescription.xml): the model description and the binary are from different builds",
               name, guid ? guid : "(NULL)", NATIVE_GUID);
        return NULL;
    }
    char *why = NULL;
    char *folder = resources_folder(resources, &why);
    if (!folder) {
        say_to(logger, env, name, "%s: fmi2Instantiate: %s", name, why ? why : "out of memory");
        free(why);
        return NULL;
    }
    Instance *w = calloc(1, sizeof *w);
    char *copy = strdup(name);
    if (!w || !copy) { free(w); free(copy); free(folder); return NULL; }
    w->magic = LIVE_MAGIC;
    w->name = copy;
    w->logger = logger;
    w->env = env;
    w->logging_on = logging != fmi2False;
    w->inner_cb.logger = inner_logger;
    w->inner_cb.allocateMemory = cb ? cb->allocateMemory : NULL;
    w->inner_cb.freeMemory = cb ? cb->freeMemory : NULL;
    w->inner_cb.componentEnvironment = w;
    w->state = ESO_INSTANTIATED;
    /* pythonfmu's logger passes nothing on unless logging is on: always on, we filter */
    w->inner = o_fmi2Instantiate(name, type, guid, folder, &w->inner_cb, visible, fmi2True);
    free(folder);
    if (!w->inner) {
        say(w, fmi2Error, "%s: fmi2Instantiate: pythonfmu could not create the instance (see above)", name);
        free(w->name);
        free(w);
        return NULL;
    }
    pthread_mutex_lock(&live_lock);
    w->next = live;
    live = w;
    pthread_mutex_unlock(&live_lock);
    return w;
}

static void free_categories(Instance *w)
{
    for (size_t i = 0; i < w->n_categories; i++) free(w->categories[i]);
    free(w->categories);
    w->categories = NULL;
    w->n_categories = 0;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *w = find(c, "fmi2FreeInstance");
    if (!w) return;   /* NULL, freed already, or not ours: nothing to do (FMI: ignore NULL) */
    unregister(w);
    /* After fmi2Fatal pythonfmu has released the Python objects but kept the pointers;
       its fmi2FreeInstance would release them again. Leak it instead. */
    if (w->state != ESO_FATAL && o_fmi2FreeInstance) o_fmi2FreeInstance(w->inner);
    free_categories(w);
    free(w->name);
    w->magic = 0;
    free(w);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    Instance *w = find(c, "fmi2SetDebugLogging");
    if (!w) return fmi2Error;
    if (!allowed(w, ESO_CALL_fmi2SetDebugLogging)) return fmi2Error;
    if (n > 0 && !cat) {
        say(w, fmi2Error, "%s: fmi2SetDebugLogging: categories[] is NULL with nCategories = %zu", w->name, n);
        return fmi2Error;
    }
    /* pythonfmu keeps logging everything to us (see fmi2Instantiate); we filter */
    free_categories(w);
    w->logging_on = on != fmi2False;
    if (n > 0) {
        w->categories = calloc(n, sizeof *w->categories);
        if (!w->categories) return fmi2Error;
        for (size_t i = 0; i < n; i++) w->categories[i] = strdup(cat[i] ? cat[i] : "");
        w->n_categories = n;
    }
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop)
{
    BEGIN(fmi2SetupExperiment);
    if (!isfinite(start) || (stopDefined && !(isfinite(stop) && stop >= start))) {
        char b1[32], b2[32];
        say(w, fmi2Error, "%s: fmi2SetupExperiment: startTime = %s s must be finite and stopTime = "
            "%s s (when defined) finite and >= startTime", w->name, shortest(b1, start), shortest(b2, stop));
        return fmi2Error;
    }
    fmi2Status s = finish(w, ESO_CALL_fmi2SetupExperiment,
                          o_fmi2SetupExperiment(w->inner, tolDefined, tol, start, stopDefined, stop));
    if (s <= fmi2Warning) w->start_time = w->t_end = start;
    return s;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { FORWARD(fmi2EnterInitializationMode); }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { FORWARD(fmi2ExitInitializationMode); }
fmi2Status fmi2Terminate(fmi2Component c) { FORWARD(fmi2Terminate); }

fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN(fmi2Reset);
    fmi2Status s = finish(w, ESO_CALL_fmi2Reset, o_fmi2Reset(w->inner));
    if (s <= fmi2Warning) w->start_time = w->t_end = 0.0;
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

/* ---- FMU states: pythonfmu's plus the state machine's ------------------------------------ */
static SavedState *saved(Instance *w, const char *fn, fmi2FMUstate s)
{
    SavedState *st = (SavedState *)s;
    if (!st || st->magic != STATE_MAGIC) {
        say(w, fmi2Error, "%s: %s: %p is not an FMU state of this FMU (from fmi2GetFMUstate or "
            "fmi2DeSerializeFMUstate, not freed)", w->name, fn, s);
        return NULL;
    }
    return st;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    BEGIN(fmi2GetFMUstate);
    if (!s) { say(w, fmi2Error, "%s: fmi2GetFMUstate: FMUstate is NULL", w->name); return fmi2Error; }
    SavedState *st = *s ? saved(w, "fmi2GetFMUstate", *s) : calloc(1, sizeof *st);
    if (!st) return fmi2Error;
    int fresh = *s == NULL;
    int state = w->state;
    fmi2FMUstate inner = NULL;
    fmi2Status r = finish(w, ESO_CALL_fmi2GetFMUstate, o_fmi2GetFMUstate(w->inner, &inner));
    if (r > fmi2Warning) { if (fresh) free(st); return r; }
    if (!fresh && st->inner && o_fmi2FreeFMUstate) o_fmi2FreeFMUstate(w->inner, &st->inner);  /* update in place */
    st->magic = STATE_MAGIC;
    st->inner = inner;
    st->state = state;
    st->start_time = w->start_time;
    st->t_end = w->t_end;
    *s = st;
    return r;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    BEGIN(fmi2SetFMUstate);
    SavedState *st = saved(w, "fmi2SetFMUstate", s);
    if (!st) return fmi2Error;
    fmi2Status r = finish(w, ESO_CALL_fmi2SetFMUstate, o_fmi2SetFMUstate(w->inner, st->inner));
    if (r <= fmi2Warning) {
        w->state = st->state;
        w->start_time = st->start_time;
        w->t_end = st->t_end;
    }
    return r;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    BEGIN(fmi2FreeFMUstate);
    if (!s || !*s) return fmi2OK;   /* FMI: nothing to free */
    SavedState *st = saved(w, "fmi2FreeFMUstate", *s);
    if (!st) return fmi2Error;
    fmi2Status r = finish(w, ESO_CALL_fmi2FreeFMUstate, o_fmi2FreeFMUstate(w->inner, &st->inner));
    st->magic = 0;
    free(st);
    *s = NULL;
    return r;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{
    BEGIN(fmi2SerializedFMUstateSize);
    SavedState *st = saved(w, "fmi2SerializedFMUstateSize", s);
    if (!st || !n) return fmi2Error;
    size_t inner = 0;
    fmi2Status r = finish(w, ESO_CALL_fmi2SerializedFMUstateSize,
                          o_fmi2SerializedFMUstateSize(w->inner, st->inner, &inner));
    *n = inner + sizeof(SavedHeader);
    return r;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{
    BEGIN(fmi2SerializeFMUstate);
    SavedState *st = saved(w, "fmi2SerializeFMUstate", s);
    if (!st) return fmi2Error;
    if (!b || n < sizeof(SavedHeader)) {
        say(w, fmi2Error, "%s: fmi2SerializeFMUstate: the buffer (%zu bytes) is smaller than "
            "fmi2SerializedFMUstateSize says", w->name, n);
        return fmi2Error;
    }
    SavedHeader h = {STATE_MAGIC, st->state, st->start_time, st->t_end};
    memcpy(b, &h, sizeof h);
    return finish(w, ESO_CALL_fmi2SerializeFMUstate,
                  o_fmi2SerializeFMUstate(w->inner, st->inner, b + sizeof h, n - sizeof h));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{
    BEGIN(fmi2DeSerializeFMUstate);
    SavedHeader h;
    if (b && n >= sizeof h) memcpy(&h, b, sizeof h);
    if (!s || !b || n < sizeof h || h.magic != STATE_MAGIC || h.state < 0 || h.state >= ESO_N_STATES) {
        say(w, fmi2Error, "%s: fmi2DeSerializeFMUstate: these %zu bytes are not an FMU state serialized "
            "by this FMU", w->name, n);
        return fmi2Error;
    }
    SavedState *st = calloc(1, sizeof *st);
    if (!st) return fmi2Error;
    fmi2Status r = finish(w, ESO_CALL_fmi2DeSerializeFMUstate,
                          o_fmi2DeSerializeFMUstate(w->inner, b + sizeof h, n - sizeof h, &st->inner));
    if (r > fmi2Warning) { free(st); return r; }
    st->magic = STATE_MAGIC;
    st->state = h.state;
    st->start_time = h.start_time;
    st->t_end = h.t_end;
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

/* doStep's arguments (rules.step_problem): illegal ones are an Error and the instance's end */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    BEGIN(fmi2DoStep);
    char bt[32], bh[32], be[32];
    shortest(bt, t), shortest(bh, h), shortest(be, w->t_end);
    const char *problem = NULL, *arg = bt;   /* a format of one or two %s: arg, then be */
    if (!isfinite(t)) problem = "currentCommunicationPoint = %s s is not finite";
    else if (!isfinite(h) || h <= 0.0) {
        problem = "communicationStepSize = %s s is not a finite number > 0 s";
        arg = bh;
    } else if (fabs(t - w->t_end) > ESO_STEP_TIME_TOLERANCE * fmax(fmax(fabs(t), fabs(w->t_end)), h))
        problem = "currentCommunicationPoint = %s s is not where the previous step ended (%s s)";
    if (problem) {
        char what[256];
        snprintf(what, sizeof what, problem, arg, be);
        say(w, fmi2Error, "%s: fmi2DoStep(%s, %s) is illegal: %s", w->name, bt, bh, what);
        w->state = ESO_ERROR;
        return fmi2Error;
    }
    fmi2Status s = finish(w, ESO_CALL_fmi2DoStep, o_fmi2DoStep(w->inner, t, h, noSetPrior));
    if (s <= fmi2Warning) w->t_end = t + h;
    return s;
}

fmi2Status fmi2CancelStep(fmi2Component c) { FORWARD(fmi2CancelStep); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
{ FORWARD(fmi2GetStatus, k, v); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{ FORWARD(fmi2GetRealStatus, k, v); }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{ FORWARD(fmi2GetIntegerStatus, k, v); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{ FORWARD(fmi2GetBooleanStatus, k, v); }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{ FORWARD(fmi2GetStringStatus, k, v); }
