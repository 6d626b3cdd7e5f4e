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

/* The handle the host gets: pythonfmu's component plus what we must remember. */
typedef struct {
    fmi2Component inner;
    int fatal;                      /* a call returned fmi2Fatal */
    char fatal_in[48];              /* ... this one */
    fmi2CallbackLogger logger;      /* copied: the host's struct need not outlive the call */
    fmi2ComponentEnvironment env;
    char name[128];
} Instance;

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

static void log_to(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, fmi2String name,
                   fmi2Status status, const char *msg)
{
    if (logger) logger(env, name, status, status == fmi2Warning ? "logStatusWarning" : "logStatusError",
                       "%s", msg);
    else fprintf(stderr, "pythonfmu-native: %s\n", msg);
}

static fmi2Status refuse(Instance *w, const char *fn)
{
    char msg[256];
    snprintf(msg, sizeof msg, "%s refused: this instance returned fmi2Fatal from %s (a Python exception, "
             "reported above); only fmi2FreeInstance is allowed now", fn, w->fatal_in);
    log_to(w->logger, w->env, w->name, fmi2Error, msg);
    return fmi2Error;
}

static fmi2Status missing(Instance *w, const char *fn)
{
    char msg[128];
    snprintf(msg, sizeof msg, "%s is not provided by pythonfmu's library", fn);
    log_to(w->logger, w->env, w->name, fmi2Error, msg);
    return fmi2Error;
}

/* Forward a call with the instance as first argument; remember fmi2Fatal. */
#define FORWARD(fn, c, ...) do { \
        Instance *w_ = (Instance *)(c); \
        if (!w_) return fmi2Error; \
        if (w_->fatal) return refuse(w_, #fn); \
        if (!o_##fn) return missing(w_, #fn); \
        fmi2Status s_ = o_##fn(w_->inner, ##__VA_ARGS__); \
        if (s_ == fmi2Fatal) { w_->fatal = 1; snprintf(w_->fatal_in, sizeof w_->fatal_in, "%s", #fn); } \
        return s_; \
    } while (0)

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging)
{
    fmi2CallbackLogger logger = cb ? cb->logger : NULL;
    fmi2ComponentEnvironment env = cb ? cb->componentEnvironment : NULL;
    if (*load_error || !o_fmi2Instantiate) {
        log_to(logger, env, name, fmi2Error, *load_error ? load_error : "pythonfmu's library has no fmi2Instantiate");
        return NULL;
    }
    if (*load_warning) log_to(logger, env, name, fmi2Warning, load_warning);
    Instance *w = calloc(1, sizeof *w);
    if (!w) return NULL;
    w->inner = o_fmi2Instantiate(name, type, guid, resources, cb, visible, logging);
    if (!w->inner) { free(w); return NULL; }
    w->logger = logger;
    w->env = env;
    snprintf(w->name, sizeof w->name, "%s", name ? name : "");
    return w;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *w = (Instance *)c;
    if (!w) return;
    /* After fmi2Fatal pythonfmu has released the Python objects but kept the pointers;
       its fmi2FreeInstance would release them again. Leak it instead. */
    if (!w->fatal && o_fmi2FreeInstance) o_fmi2FreeInstance(w->inner);
    free(w);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{ FORWARD(fmi2SetDebugLogging, c, on, n, cat); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop)
{ FORWARD(fmi2SetupExperiment, c, tolDefined, tol, start, stopDefined, stop); }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { FORWARD(fmi2EnterInitializationMode, c); }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { FORWARD(fmi2ExitInitializationMode, c); }
fmi2Status fmi2Terminate(fmi2Component c) { FORWARD(fmi2Terminate, c); }
fmi2Status fmi2Reset(fmi2Component c) { FORWARD(fmi2Reset, c); }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{ FORWARD(fmi2GetReal, c, vr, n, v); }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{ FORWARD(fmi2GetInteger, c, vr, n, v); }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{ FORWARD(fmi2GetBoolean, c, vr, n, v); }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{ FORWARD(fmi2GetString, c, vr, n, v); }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{ FORWARD(fmi2SetReal, c, vr, n, v); }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{ FORWARD(fmi2SetInteger, c, vr, n, v); }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{ FORWARD(fmi2SetBoolean, c, vr, n, v); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{ FORWARD(fmi2SetString, c, vr, n, v); }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { FORWARD(fmi2GetFMUstate, c, s); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { FORWARD(fmi2SetFMUstate, c, s); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { FORWARD(fmi2FreeFMUstate, c, s); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{ FORWARD(fmi2SerializedFMUstateSize, c, s, n); }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{ FORWARD(fmi2SerializeFMUstate, c, s, b, n); }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{ FORWARD(fmi2DeSerializeFMUstate, c, b, n, s); }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference unknown[], size_t nu,
                                        const fmi2ValueReference known[], size_t nk,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{ FORWARD(fmi2GetDirectionalDerivative, c, unknown, nu, known, nk, dvKnown, dvUnknown); }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[])
{ FORWARD(fmi2SetRealInputDerivatives, c, vr, n, order, v); }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[])
{ FORWARD(fmi2GetRealOutputDerivatives, c, vr, n, order, v); }
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{ FORWARD(fmi2DoStep, c, t, h, noSetPrior); }
fmi2Status fmi2CancelStep(fmi2Component c) { FORWARD(fmi2CancelStep, c); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { FORWARD(fmi2GetStatus, c, k, v); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{ FORWARD(fmi2GetRealStatus, c, k, v); }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{ FORWARD(fmi2GetIntegerStatus, c, k, v); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{ FORWARD(fmi2GetBooleanStatus, c, k, v); }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{ FORWARD(fmi2GetStringStatus, c, k, v); }
