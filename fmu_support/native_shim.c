/*
 * native_shim.c - makes a pythonfmu FMU loadable by native (non-Python) FMI hosts.
 *
 * pythonfmu's binaries/linux64/<id>.so embeds CPython but does not link libpython.
 * fmu_support/native.py compiles this file into binaries/linux64/lib<id>_native.so,
 * makes it (and libpython) a DT_NEEDED of <id>.so and sets <id>.so's RUNPATH to
 * "$ORIGIN:<libpython dir>".  When a host dlopens <id>.so, this constructor runs
 * before any FMI call and
 *
 *   1. if a Python interpreter is already in the process (fmpy and other Python
 *      hosts) does nothing but warn on a Python version mismatch;
 *   2. otherwise re-opens libpython with RTLD_GLOBAL, so that Python's extension
 *      modules (lib-dynload/math*.so, numpy, ...), which do not link libpython,
 *      find its symbols even when the host opened the FMU with RTLD_LOCAL;
 *   3. sets PYTHONHOME (only if unset, and only if libpython is the one the FMU
 *      was built with and that installation's standard library exists), so that
 *      the embedded interpreter does not guess its prefix from the working folder;
 *   4. appends the building environment's site-packages (e.g. a venv's) to
 *      PYTHONPATH, keeping whatever the user already put there first.
 *
 * Problems are printed to stderr, prefixed "pythonfmu-native:", and kept for
 * pythonfmu_native_status().  Set PYTHONFMU_NATIVE_VERBOSE=1 to see what it did.
 *
 * Build-time values come in as -D macros (see native.py), all string literals.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#ifndef NATIVE_PY_VERSION /* "3.11" */
#define NATIVE_PY_VERSION ""
#endif
#ifndef NATIVE_LIBPYTHON_SONAME /* "libpython3.11.so.1.0" */
#define NATIVE_LIBPYTHON_SONAME ""
#endif
#ifndef NATIVE_LIBPYTHON_PATH /* absolute path on the building machine */
#define NATIVE_LIBPYTHON_PATH ""
#endif
#ifndef NATIVE_PYTHONHOME /* "prefix" or "prefix:exec_prefix" */
#define NATIVE_PYTHONHOME ""
#endif
#ifndef NATIVE_STDLIB_LANDMARK /* <stdlib>/os.py */
#define NATIVE_STDLIB_LANDMARK ""
#endif
#ifndef NATIVE_PYTHONPATH /* ':'-separated site-packages of the building environment */
#define NATIVE_PYTHONPATH ""
#endif

static char status_text[2048] = "not run";
static int status_code = -1; /* 0 ok, 1 python host, 2 warning, 3 error */

/* Human-readable outcome of the constructor, for tests and diagnostics. */
__attribute__((visibility("default"))) const char *pythonfmu_native_status(int *code)
{
    if (code) *code = status_code;
    return status_text;
}

static int verbose(void)
{
    const char *v = getenv("PYTHONFMU_NATIVE_VERBOSE");
    return v && *v && strcmp(v, "0") != 0;
}

static void report(int code, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(status_text, sizeof status_text, fmt, ap);
    va_end(ap);
    status_code = code;
    if (code >= 2 || verbose()) fprintf(stderr, "pythonfmu-native: %s\n", status_text);
}

static int same_file(const char *a, const char *b)
{
    char ra[PATH_MAX], rb[PATH_MAX];
    if (!realpath(a, ra) || !realpath(b, rb)) return 0;
    return strcmp(ra, rb) == 0;
}

/* Append the entries of `extra` to PYTHONPATH that are not there yet. */
static void extend_pythonpath(const char *extra)
{
    if (!*extra) return;
    const char *old = getenv("PYTHONPATH");
    size_t cap = (old ? strlen(old) : 0) + strlen(extra) + 2;
    char *out = malloc(cap);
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

__attribute__((constructor)) static void pythonfmu_native_init(void)
{
    /* 1. A Python host (fmpy, ...): the interpreter is in the global scope already. */
    void *prog = dlopen(NULL, RTLD_NOW);
    int (*is_init)(void) = prog ? (int (*)(void))dlsym(prog, "Py_IsInitialized") : NULL;
    if (is_init && is_init()) {
        const char *(*get_version)(void) = (const char *(*)(void))dlsym(prog, "Py_GetVersion");
        const char *v = get_version ? get_version() : "";
        size_t n = strlen(NATIVE_PY_VERSION);
        if (n && (strncmp(v, NATIVE_PY_VERSION, n) != 0 || (v[n] != '.' && v[n] != ' ' && v[n] != '+'))) {
            report(2, "this FMU was built for Python %s but the host process runs Python %.20s; "
                      "its Python code may fail. Rebuild the FMU with the host's Python.",
                   NATIVE_PY_VERSION, v);
        } else {
            report(1, "Python host detected (Python %.20s): nothing to do", v);
        }
        return;
    }

    /* 2. Native host: put libpython into the global symbol scope. */
    void *h = dlopen(NATIVE_LIBPYTHON_SONAME, RTLD_NOW | RTLD_GLOBAL | RTLD_NOLOAD);
    if (!h && *NATIVE_LIBPYTHON_PATH) h = dlopen(NATIVE_LIBPYTHON_PATH, RTLD_NOW | RTLD_GLOBAL);
    if (!h) h = dlopen(NATIVE_LIBPYTHON_SONAME, RTLD_NOW | RTLD_GLOBAL);
    if (!h) {
        report(3, "cannot load %s (Python %s, built from %s): %s. Install Python %s with its shared "
                  "library, or put the folder holding %s on LD_LIBRARY_PATH.",
               NATIVE_LIBPYTHON_SONAME, NATIVE_PY_VERSION, NATIVE_LIBPYTHON_PATH, dlerror(),
               NATIVE_PY_VERSION, NATIVE_LIBPYTHON_SONAME);
        return;
    }
    Dl_info info;
    void *sym = dlsym(h, "Py_Initialize");
    const char *loaded = (sym && dladdr(sym, &info) && info.dli_fname) ? info.dli_fname : "?";

    /* 3. PYTHONHOME: pin it to the building installation when that is what we loaded. */
    const char *home_note = "PYTHONHOME left as is";
    if (getenv("PYTHONHOME")) {
        home_note = "PYTHONHOME set by the user";
    } else if (*NATIVE_PYTHONHOME && same_file(loaded, NATIVE_LIBPYTHON_PATH)) {
        if (access(NATIVE_STDLIB_LANDMARK, R_OK) == 0) {
            setenv("PYTHONHOME", NATIVE_PYTHONHOME, 1);
            home_note = "PYTHONHOME=" NATIVE_PYTHONHOME;
        } else {
            report(3, "the standard library of Python %s (%s) is missing although %s is there; "
                      "Python will abort. Set PYTHONHOME to the installation's prefix.",
                   NATIVE_PY_VERSION, NATIVE_STDLIB_LANDMARK, loaded);
            return;
        }
    }

    /* 4. The building environment's packages. */
    extend_pythonpath(NATIVE_PYTHONPATH);
    const char *pp = getenv("PYTHONPATH");
    report(0, "loaded %s globally; %s; PYTHONPATH=%s", loaded, home_note, pp ? pp : "");
}
