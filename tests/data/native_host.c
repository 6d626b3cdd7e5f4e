/* Minimal native FMI 2.0 co-simulation host for tests/test_native_*.py.
 * usage: native_host <unzipped fmu dir> <modelIdentifier> <guid> <k> <mode> <steps> [thread]
 * dlopens binaries/linux64/<id>.so with RTLD_NOW | RTLD_LOCAL (like libcosim and
 * FMI Library do), sets k, mode and u = 1 + step, steps by 0.1 and prints
 * "t=<time> y=<y>" per step. Exit codes: 0 ok, 2 load/instantiate failure,
 * 3 a call returned non-OK (printed as "status <name> <code>"). With "thread"
 * every call after loading runs on a second thread. The instance name is "probe", or
 * $NATIVE_HOST_INSTANCE_NAME. */
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Status;
typedef struct {
    void (*logger)(void *, const char *, fmi2Status, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} fmi2CallbackFunctions;

static void logger(void *env, const char *name, fmi2Status s, const char *cat, const char *msg, ...)
{
    va_list ap; va_start(ap, msg);
    fprintf(stdout, "log [%s] status=%d: ", cat ? cat : "", s);
    vfprintf(stdout, msg, ap);
    fputc('\n', stdout);
    va_end(ap);
}

static const char **g_argv;
static int g_rc;

#define SYM(T, n) T *n = (T *)dlsym(lib, #n); if (!n) { printf("missing %s\n", #n); g_rc = 2; return NULL; }
#define CHECK(call, name) do { fmi2Status st_ = (call); if (st_ != 0) { printf("status %s %d\n", name, st_); g_rc = 3; goto done; } } while (0)

static void *run(void *lib)
{
    const char *dir = g_argv[1], *guid = g_argv[3];
    double k = atof(g_argv[4]);
    int mode = atoi(g_argv[5]), steps = atoi(g_argv[6]);
    typedef fmi2Component fmi2Instantiate_t(const char *, int, const char *, const char *, const fmi2CallbackFunctions *, int, int);
    SYM(fmi2Instantiate_t, fmi2Instantiate)
    typedef fmi2Status fmi2SetupExperiment_t(fmi2Component, int, double, double, int, double);
    SYM(fmi2SetupExperiment_t, fmi2SetupExperiment)
    typedef fmi2Status fmi2EnterInitializationMode_t(fmi2Component);
    SYM(fmi2EnterInitializationMode_t, fmi2EnterInitializationMode)
    typedef fmi2Status fmi2ExitInitializationMode_t(fmi2Component);
    SYM(fmi2ExitInitializationMode_t, fmi2ExitInitializationMode)
    typedef fmi2Status fmi2SetReal_t(fmi2Component, const fmi2ValueReference *, size_t, const double *);
    SYM(fmi2SetReal_t, fmi2SetReal)
    typedef fmi2Status fmi2GetReal_t(fmi2Component, const fmi2ValueReference *, size_t, double *);
    SYM(fmi2GetReal_t, fmi2GetReal)
    typedef fmi2Status fmi2SetInteger_t(fmi2Component, const fmi2ValueReference *, size_t, const int *);
    SYM(fmi2SetInteger_t, fmi2SetInteger)
    typedef fmi2Status fmi2DoStep_t(fmi2Component, double, double, int);
    SYM(fmi2DoStep_t, fmi2DoStep)
    typedef fmi2Status fmi2Terminate_t(fmi2Component);
    SYM(fmi2Terminate_t, fmi2Terminate)
    typedef void fmi2FreeInstance_t(fmi2Component);
    SYM(fmi2FreeInstance_t, fmi2FreeInstance)

    static fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    char uri[4096];
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
    const char *name = getenv("NATIVE_HOST_INSTANCE_NAME") ? getenv("NATIVE_HOST_INSTANCE_NAME") : "probe";
    fmi2Component c = fmi2Instantiate(name, 1 /* fmi2CoSimulation */, guid, uri, &cb, 0, 1);
    if (!c) { printf("instantiate failed\n"); g_rc = 2; return NULL; }
    /* value references in declaration order of native_probe_gain.py: k=0 mode=1 u=2 y=3 */
    fmi2ValueReference vk = 0, vmode = 1, vu = 2, vy = 3;
    double t = 0.0, dt = 0.1, u, y;
    CHECK(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), "fmi2SetupExperiment");
    CHECK(fmi2EnterInitializationMode(c), "fmi2EnterInitializationMode");
    CHECK(fmi2SetReal(c, &vk, 1, &k), "fmi2SetReal");
    CHECK(fmi2SetInteger(c, &vmode, 1, &mode), "fmi2SetInteger");
    CHECK(fmi2ExitInitializationMode(c), "fmi2ExitInitializationMode");
    for (int i = 0; i < steps; i++) {
        u = 1.0 + i;
        CHECK(fmi2SetReal(c, &vu, 1, &u), "fmi2SetReal");
        CHECK(fmi2DoStep(c, t, dt, 1), "fmi2DoStep");
        t += dt;
        CHECK(fmi2GetReal(c, &vy, 1, &y), "fmi2GetReal");
        printf("t=%.3f y=%.6f\n", t, y);
    }
    CHECK(fmi2Terminate(c), "fmi2Terminate");
done:
    if (g_rc == 3) {
        /* after an error a host may only free the instance (FMI 2.0 state machine);
           NATIVE_HOST_TERMINATE_ON_ERROR breaks that rule on purpose */
        if (getenv("NATIVE_HOST_TERMINATE_ON_ERROR")) printf("late fmi2Terminate %d\n", fmi2Terminate(c));
        if (!getenv("NATIVE_HOST_LEAK_ON_ERROR")) fmi2FreeInstance(c);
    } else {
        fmi2FreeInstance(c);
    }
    return NULL;
}

int main(int argc, const char **argv)
{
    if (argc < 7) { fprintf(stderr, "usage: %s dir id guid k mode steps [thread]\n", argv[0]); return 64; }
    g_argv = argv;
    char path[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { printf("dlopen failed: %s\n", dlerror()); return 2; }
    if (argc > 7 && strcmp(argv[7], "thread") == 0) {
        pthread_t th;
        pthread_create(&th, NULL, run, lib);
        pthread_join(th, NULL);
    } else {
        run(lib);
    }
    fflush(stdout);
    if (!getenv("NATIVE_HOST_NO_DLCLOSE")) dlclose(lib);
    printf("exit %d\n", g_rc);
    return g_rc;
}
