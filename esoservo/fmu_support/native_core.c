/*
 * native_core.c - the version-free part of our forwarding wrappers in front of pythonfmu's
 * (FMI 2) and pythonfmu3's (FMI 3) libraries; see native_core.h and NATIVE.md.
 *
 * pythonfmu's and pythonfmu3's libraries embed CPython without linking libpython. They ship
 * unmodified next to the wrapper (<id>_pythonfmu.so / <id>_pythonfmu3.so). When a host loads
 * the wrapper, its constructor makes sure the Python C API is there:
 *
 *   - Python host (the C API is in the global scope already, whether the python
 *     executable is static or links libpython): load nothing else;
 *   - native host: dlopen libpython RTLD_GLOBAL (the building Python's file, then the
 *     soname via the normal search), so that the original and Python's extension modules
 *     (which do not link libpython) find its symbols; pin PYTHONHOME to the building
 *     installation when that is what we loaded; append the building environment's
 *     site-packages to PYTHONPATH;
 *
 * then loads the original. If that fails, the layer's instantiate logs why and returns NULL.
 *
 * The rest is the state machine of our Python builds (tables of eso_tables.h generated from
 * fmu_support/rules.py): every call is checked BEFORE it reaches the original (live instance,
 * call allowed in the state, value references and types, may_set for every value of a set
 * call before any is forwarded, doStep's arguments); a refusal logs one line and returns
 * Error. The original logs to us: messages with status Error while a call runs turn its status
 * into Error; errors reach the host whatever loggingOn says, debug messages only on request.
 * Once a call returned Fatal (a Python exception, after which the original has released the
 * Python instance but kept the pointers) every further call is refused, and freeInstance does
 * not forward: the half-destroyed instance is leaked rather than released twice.
 *
 * Build-time values come in as -D string macros (native.py).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "native_core.h"

#define CORE_STR(x) #x
#define CORE_FMI(x) "fmi" CORE_STR(x)   /* CORE_FMI(ESO_FMI_VERSION): "fmi2" / "fmi3" */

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
#ifndef NATIVE_ORIGINAL         /* "<id>_pythonfmu.so" / "<id>_pythonfmu3.so", in this library's folder */
#define NATIVE_ORIGINAL ""
#endif
#ifndef NATIVE_ORIGINAL_KIND    /* "pythonfmu" / "pythonfmu3": for messages */
#define NATIVE_ORIGINAL_KIND "pythonfmu"
#endif

char core_load_error[2048];
char core_load_warning[2048];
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
    if (code == 3) snprintf(core_load_error, sizeof core_load_error, "%s", status_text);
    if (code == 2) snprintf(core_load_warning, sizeof core_load_warning, "%s", status_text);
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


static void (*o_finalizePythonInterpreter)(void);

/* Runs before the layers' constructors (which resolve their functions with core_symbol). */
__attribute__((constructor(200))) static void load_original(void)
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
        report(3, "cannot load " NATIVE_ORIGINAL_KIND "'s library of this FMU: %s", dlerror());
        return;
    }
    o_finalizePythonInterpreter = (void (*)(void))dlsym(original, "finalizePythonInterpreter");
    /* pythonfmu's static Python-state pointer is destroyed by an exit handler the original
       registered while loading, then reset again by its ELF destructor: a use-after-free.
       Exit handlers run last in, first out, so this reset runs first and leaves both later
       steps an empty pointer. (We are linked -z nodelete: still mapped at exit.) */
    if (o_finalizePythonInterpreter) atexit(o_finalizePythonInterpreter);
}

void *core_symbol(const char *name)
{
    return original ? dlsym(original, name) : NULL;
}

/* the original's Python-state reset; fmu_support/slave.py registers it as an exit handler */
EXPORT void finalizePythonInterpreter(void)
{
    if (o_finalizePythonInterpreter) o_finalizePythonInterpreter();
}

/* ==========================================================================================
 * The registries, the logger, the state machine
 * ========================================================================================== */
#define LIVE_MAGIC 0x45534f57u    /* "ESOW" */
#define STATE_MAGIC 0x45534f53u   /* "ESOS" */

static Instance *live;
static SavedState *live_states;
static pthread_mutex_t live_lock = PTHREAD_MUTEX_INITIALIZER;   /* both registries */
__thread Instance *core_calling;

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
const char *core_shortest(char buf[32], double x)
{
    for (int digits = 1; digits <= 17; digits++) {
        snprintf(buf, 32, "%.*g", digits, x);
        if (strtod(buf, NULL) == x || x != x) break;
    }
    if (isfinite(x) && !strpbrk(buf, ".e")) strcat(buf, ".0");   /* 1.0, not 1 */
    return buf;
}

const char *core_category(int status)
{
    switch (status) {
    case CORE_OK: return "logAll";
    case CORE_WARNING: return "logStatusWarning";
    case CORE_DISCARD: return "logStatusDiscard";
    case CORE_ERROR: return "logStatusError";
    case CORE_FATAL: return "logStatusFatal";
    default: return "logStatusPending";
    }
}

static void emit(Instance *w, int status, const char *category, const char *msg)
{
    if (w->host_logger) w->emit(w, status, category ? category : core_category(status), msg);
    else fprintf(stderr, "pythonfmu-native: %s\n", msg);
}

/* Our own lines: "<instance>: ..." (the formats of eso_tables.h carry the instance first). */
void core_say(Instance *w, int status, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    char *msg = format_alloc(fmt, ap);
    va_end(ap);
    emit(w, status, NULL, msg ? msg : fmt);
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

/* A message of the original (plain text): Warning and worse always, OK-status ones on request. */
void core_inner_message(Instance *w, int status, const char *category, const char *message)
{
    if (status == CORE_ERROR || status == CORE_FATAL) w->logged_error = 1;
    if ((status == CORE_OK || status == CORE_PENDING) && !category_enabled(w, category)) return;
    emit(w, status, category && *category ? category : NULL, message ? message : "");
}

static void free_categories(Instance *w)
{
    for (size_t i = 0; i < w->n_categories; i++) free(w->categories[i]);
    free(w->categories);
    w->categories = NULL;
    w->n_categories = 0;
}

/* setDebugLogging: the original keeps logging everything to us; we filter */
int core_set_logging(Instance *w, int on, size_t n, const char *const cat[], const char *fn)
{
    if (n > 0 && !cat) {
        core_say(w, CORE_ERROR, "%s: %s: categories[] is NULL with nCategories = %zu", w->name, fn, n);
        return CORE_ERROR;
    }
    free_categories(w);
    w->logging_on = on != 0;
    if (n > 0) {
        w->categories = calloc(n, sizeof *w->categories);
        if (!w->categories) return CORE_ERROR;
        for (size_t i = 0; i < n; i++) w->categories[i] = strdup(cat[i] ? cat[i] : "");
        w->n_categories = n;
    }
    return CORE_OK;
}

Instance *core_new(const char *name, core_emit_fn emit_fn, void *logger, void *env, int logging_on)
{
    Instance *w = calloc(1, sizeof *w);
    char *copy = strdup(name ? name : "");
    if (!w || !copy) { free(w); free(copy); return NULL; }
    w->magic = LIVE_MAGIC;
    w->name = copy;
    w->emit = emit_fn;
    w->host_logger = logger;
    w->host_env = env;
    w->logging_on = logging_on != 0;
    w->state = ESO_INSTANTIATED;
    return w;
}

void core_register(Instance *w)
{
    pthread_mutex_lock(&live_lock);
    w->next = live;
    live = w;
    pthread_mutex_unlock(&live_lock);
}

/* A live instance of ours, or NULL (then nothing of it is touched). */
Instance *core_find(void *c, const char *fn)
{
    if (!c) return NULL;
    Instance *w;
    pthread_mutex_lock(&live_lock);
    for (w = live; w && w != (Instance *)c; w = w->next) {}
    pthread_mutex_unlock(&live_lock);
    if (!w) fprintf(stderr, "pythonfmu-native: %s: %p is not a live instance of this FMU (freed "
                            "already, or never returned by " CORE_FMI(ESO_FMI_VERSION) "%s); the call is refused\n", fn, c,
                            ESO_FMI_VERSION == 2 ? "Instantiate" : "InstantiateCoSimulation");
    return w;
}

Instance *core_by_inner(void *inner)
{
    Instance *w;
    pthread_mutex_lock(&live_lock);
    for (w = live; w && w->inner != inner; w = w->next) {}
    pthread_mutex_unlock(&live_lock);
    return w;
}

SavedState *core_unregister(Instance *w)
{
    SavedState *orphans = NULL;
    pthread_mutex_lock(&live_lock);
    for (Instance **p = &live; *p; p = &(*p)->next)
        if (*p == w) { *p = w->next; break; }
    for (SavedState **p = &live_states; *p;) {
        SavedState *st = *p;
        if (st->owner != w) { p = &st->next; continue; }
        *p = st->next;
        st->next = orphans;
        orphans = st;
    }
    pthread_mutex_unlock(&live_lock);
    return orphans;
}

void core_delete(Instance *w)
{
    free_categories(w);
    free(w->name);
    free(w->layer);
    w->magic = 0;
    free(w);
}

static int refuse_after_fatal(Instance *w, const char *fn)
{
    core_say(w, CORE_ERROR, "%s: %s refused: this instance returned " CORE_FMI(ESO_FMI_VERSION) "Fatal from %s "
             "(a Python exception, reported above); only " CORE_FMI(ESO_FMI_VERSION) "FreeInstance is allowed now",
             w->name, fn, w->fatal_in);
    return CORE_ERROR;
}

int core_allowed(Instance *w, int call)
{
    if (w->state == ESO_FATAL) { refuse_after_fatal(w, eso_calls[call].name); return 0; }
    if (eso_calls[call].mask & ESO_BIT(w->state)) return 1;
    core_say(w, CORE_ERROR, ESO_FMT_CALL_REFUSED, w->name, eso_calls[call].name, eso_state_names[w->state],
             eso_calls[call].allowed);
    return 0;
}

int core_missing(Instance *w, const char *fn)
{
    core_say(w, CORE_ERROR, "%s: %s is not provided by " NATIVE_ORIGINAL_KIND "'s library", w->name, fn);
    return CORE_ERROR;
}

/* The status of a forwarded call and the state it leads to. */
int core_finish(Instance *w, int call, int s)
{
    core_calling = NULL;
    if (s < CORE_ERROR && w->logged_error) s = CORE_ERROR;   /* the Python side logged an Error */
    if (s == CORE_FATAL) {
        w->state = ESO_FATAL;
        snprintf(w->fatal_in, sizeof w->fatal_in, "%s", eso_calls[call].name);
    } else if (s == CORE_ERROR) {
        w->state = ESO_ERROR;
    } else if (eso_calls[call].next >= 0 && s != CORE_DISCARD) {
        w->state = eso_calls[call].next;
    }
    return s;
}

/* Value references exist, have `type` and, when writing, may be set in this state: all
   checked before anything is forwarded. */
int core_check_refs(Instance *w, const char *fn, const unsigned vr[], size_t n, const void *values,
                    int type, int writing)
{
    if (n == 0) return 1;
    if (!vr || !values) {
        core_say(w, CORE_ERROR, "%s: %s: the value references or the values are NULL with %zu value "
                 "references", w->name, fn, n);
        return 0;
    }
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= ESO_N_VARIABLES || eso_variables[vr[i]].type != type) {
            core_say(w, CORE_ERROR, ESO_FMT_UNKNOWN_VR, w->name, fn, vr[i], eso_type_names[type],
                     eso_known_vrs[type]);
            return 0;
        }
    }
    if (!writing) return 1;
    for (size_t i = 0; i < n; i++) {
        const eso_variable *v = &eso_variables[vr[i]];
        const char *rule = eso_set_rules[v->set_rule][w->state];
        if (rule) {
            core_say(w, CORE_ERROR, ESO_FMT_SET_REFUSED, w->name, v->name, v->causality, v->variability,
                     eso_state_names[w->state], rule);
            return 0;
        }
    }
    return 1;
}

/* a call of a type that has no variables here: 1 when there is nothing to do (n == 0) */
int core_no_variables(Instance *w, const char *fn, const char *type, const unsigned vr[], size_t n)
{
    if (n == 0) return 1;
    if (!vr) {
        core_say(w, CORE_ERROR, "%s: %s: the value references are NULL with %zu value references", w->name, fn, n);
        return 0;
    }
    core_say(w, CORE_ERROR, ESO_FMT_UNKNOWN_VR, w->name, fn, vr[0], type, "none");
    return 0;
}

/* doStep's arguments (rules.step_problem): illegal ones are an Error and the instance's end */
int core_step_refused(Instance *w, const char *fn, double t, double h)
{
    char bt[32], bh[32], be[32];
    const char *problem = NULL, *arg = bt;   /* a format of one or two %s: arg, then be */
    if (!isfinite(t)) problem = "currentCommunicationPoint = %s s is not finite";
    else if (!isfinite(h) || h <= 0.0) {
        problem = "communicationStepSize = %s s is not a finite number > 0 s";
        arg = bh;
    } else if (w->t_end_known && fabs(t - w->t_end) > ESO_STEP_TIME_TOLERANCE * fmax(fmax(fabs(t), fabs(w->t_end)), h))
        problem = "currentCommunicationPoint = %s s is not where the previous step ended (%s s)";
    if (!problem) return 0;
    char what[256];
    core_shortest(bt, t), core_shortest(bh, h), core_shortest(be, w->t_end);   /* only now: it costs */
    snprintf(what, sizeof what, problem, arg, be);
    core_say(w, CORE_ERROR, "%s: %s(%s, %s) is illegal: %s", w->name, fn, bt, bh, what);
    w->state = ESO_ERROR;
    return 1;
}

int core_experiment_refused(Instance *w, const char *fn, double start, int stop_defined, double stop)
{
    if (!host_experiment_refused(start, stop_defined, stop)) return 0;
    char b1[32], b2[32];
    core_say(w, CORE_ERROR, ESO_FMT_EXPERIMENT_REFUSED, w->name, fn, core_shortest(b1, start), core_shortest(b2, stop));
    return 1;
}

/* ---- FMU states ---------------------------------------------------------------------------- */
SavedState *core_saved(Instance *w, const char *fn, void *s)
{
    SavedState *st;
    pthread_mutex_lock(&live_lock);
    for (st = live_states; st && st != (SavedState *)s; st = st->next) {}
    pthread_mutex_unlock(&live_lock);
    if (!st) {
        core_say(w, CORE_ERROR, ESO_FMT_STATE_UNKNOWN, w->name, fn, s ? "the pointer" : "NULL", HOST_STATE_GETTER,
                 HOST_STATE_DESERIALIZER);
        return NULL;
    }
    return st;
}

void core_keep_state(SavedState *st)
{
    pthread_mutex_lock(&live_lock);
    st->next = live_states;
    live_states = st;
    pthread_mutex_unlock(&live_lock);
}

void core_drop_state(SavedState *st)
{
    pthread_mutex_lock(&live_lock);
    for (SavedState **p = &live_states; *p; p = &(*p)->next)
        if (*p == st) { *p = st->next; break; }
    pthread_mutex_unlock(&live_lock);
    st->magic = 0;
    free(st);
}

void core_fill_state(SavedState *st, Instance *w, void *inner, int state)
{
    st->magic = STATE_MAGIC;
    st->inner = inner;
    st->state = state;
    st->start_time = w->start_time;
    st->t_end = w->t_end;
    st->t_end_known = w->t_end_known;
    st->owner = w;
}

/* ---- instantiation --------------------------------------------------------------------------- */
#define utf8_ok(s) host_utf8_ok((const char *)(s))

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
char *core_resources_folder(const char *location, char **why)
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
    if (!utf8_ok((const unsigned char *)path))
        WHY("the resources folder %s is not valid UTF-8: the FMU's Python code cannot be imported from it; "
            "extract the FMU to a folder whose name is UTF-8", path);
    /* pythonfmu 0.7.0 and pythonfmu3 0.3.4 turn every "%20" into a space and cut the first "file://" */
    if (strstr(path, "%20") || strstr(path, "file://"))
        WHY("the resources folder %s contains \"%%20\" or \"file://\", which pythonfmu rewrites; "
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


int core_check_name(Instance *w, const char *fn, const char *name)
{
    const char *problem = host_name_problem(name);
    if (problem) core_say(w, CORE_ERROR, problem, fn);
    return problem == NULL;
}

int core_state_header(Instance *w, const char *fn, const void *bytes, size_t n, SavedStateHeader *h)
{
    char why[256];
    if (saved_check_header((const unsigned char *)bytes, n, 0, 0, ESO_MODEL_NAME, ESO_FMI_VERSION, h, why,
                           sizeof why))
        return 1;
    core_say(w, CORE_ERROR, ESO_FMT_STATE_REFUSED, w->name, fn, why);
    return 0;
}

int core_python_refusal(Instance *w, const char *fn, const char *bytes, size_t n)
{
    size_t length = sizeof SAVED_REFUSED_PREFIX - 1;
    if (n < length || memcmp(bytes, SAVED_REFUSED_PREFIX, length) != 0) return 0;
    char *why = strndup(bytes + length, n - length);
    core_say(w, CORE_ERROR, ESO_FMT_STATE_REFUSED, w->name, fn, why ? why : "refused by the Python side");
    free(why);
    return 1;
}

void core_patch_machine(const SavedState *st, unsigned char *b, size_t n)
{
    if (!b || n < SAVED_HEADER_SIZE || memcmp(b, SAVED_MAGIC, 8) != 0 || saved_get_u32(b + 12) != n) return;
    uint32_t flags = (saved_get_u32(b + 64) & SAVED_FLAG_MODEL) | (st->t_end_known ? SAVED_FLAG_T_END : 0u);
    saved_put_u32(b + 60, (uint32_t)st->state);
    saved_put_u32(b + 64, flags);
    saved_put_f64(b + 68, st->start_time);
    saved_put_f64(b + 76, st->t_end_known ? st->t_end : 0.0);
    saved_put_u32(b + 16, saved_crc32(b + SAVED_CRC_FROM, n - SAVED_CRC_FROM));
}
