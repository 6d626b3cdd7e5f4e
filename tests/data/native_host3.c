/* Minimal native FMI 3.0 co-simulation host for tests/test_fmi3_calling_sequences.py.
 * usage: native_host3 <unzipped fmu dir> <modelIdentifier> <instantiationToken> <vr x1d> <vr u>
 *                     <vr Ts> <steps> [thread]
 * dlopens binaries/x86_64-linux/<id>.so with RTLD_NOW | RTLD_LOCAL (as FMI hosts do), sets
 * x1d = 1 before initialization, starts at t = 0, tries to set Ts after initialization (a fixed
 * parameter: prints "setFloat64(Ts) after initialization: status <code>"), steps <steps> times
 * by 2e-4 s and prints "t=<time> u=<u>" (%.17g) per step; log messages as "log status=<s>: <text>".
 * Exit codes: 0 ok, 2 load/instantiate failure, 3 a call returned non-OK ("status <name> <code>").
 * With "thread" every call after loading runs on a second thread. */
#include <dlfcn.h>
#include <pthread.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi3Instance;
typedef uint32_t fmi3ValueReference;
typedef int fmi3Status;
typedef void (*fmi3LogMessageCallback)(void *, fmi3Status, const char *, const char *);

static void logger(void *env, fmi3Status s, const char *cat, const char *msg)
{
    (void)env; (void)cat;
    printf("log status=%d: %s\n", s, msg ? msg : "");
}

static const char **g_argv;
static int g_rc;

#define SYM(T, n) T *n = (T *)dlsym(lib, #n); if (!n) { printf("missing %s\n", #n); g_rc = 2; return NULL; }
#define CHECK(call, name) do { fmi3Status st_ = (call); if (st_ != 0) { printf("status %s %d\n", name, st_); g_rc = 3; goto done; } } while (0)

static void *run(void *lib)
{
    const char *dir = g_argv[1], *token = g_argv[3];
    fmi3ValueReference vx1d = (fmi3ValueReference)atoi(g_argv[4]), vu = (fmi3ValueReference)atoi(g_argv[5]),
                       vTs = (fmi3ValueReference)atoi(g_argv[6]);
    int steps = atoi(g_argv[7]);
    typedef fmi3Instance inst_t(const char *, const char *, const char *, bool, bool, bool, bool,
                                const fmi3ValueReference *, size_t, void *, fmi3LogMessageCallback, void *);
    SYM(inst_t, fmi3InstantiateCoSimulation)
    typedef fmi3Status enter_t(fmi3Instance, bool, double, double, bool, double);
    SYM(enter_t, fmi3EnterInitializationMode)
    typedef fmi3Status plain_t(fmi3Instance);
    SYM(plain_t, fmi3ExitInitializationMode)
    SYM(plain_t, fmi3Terminate)
    typedef fmi3Status set_t(fmi3Instance, const fmi3ValueReference *, size_t, const double *, size_t);
    SYM(set_t, fmi3SetFloat64)
    typedef fmi3Status get_t(fmi3Instance, const fmi3ValueReference *, size_t, double *, size_t);
    SYM(get_t, fmi3GetFloat64)
    typedef fmi3Status step_t(fmi3Instance, double, double, bool, bool *, bool *, bool *, double *);
    SYM(step_t, fmi3DoStep)
    typedef void free_t(fmi3Instance);
    SYM(free_t, fmi3FreeInstance)

    char resources[4096];
    snprintf(resources, sizeof resources, "%s/resources/", dir);
    fmi3Instance c = fmi3InstantiateCoSimulation("probe3", token, resources, false, false, false, false,
                                                 NULL, 0, NULL, logger, NULL);
    if (!c) { printf("instantiate failed\n"); g_rc = 2; return NULL; }
    double t = 0.0, h = 2e-4, x1d = 1.0, ts = 1e-3, u;
    bool event, terminate, early;
    double last;
    CHECK(fmi3SetFloat64(c, &vx1d, 1, &x1d, 1), "fmi3SetFloat64");
    CHECK(fmi3EnterInitializationMode(c, false, 0.0, 0.0, false, 0.0), "fmi3EnterInitializationMode");
    CHECK(fmi3ExitInitializationMode(c), "fmi3ExitInitializationMode");
    printf("setFloat64(Ts) after initialization: status %d\n", fmi3SetFloat64(c, &vTs, 1, &ts, 1));
    for (int i = 0; i < steps; i++) {
        CHECK(fmi3DoStep(c, t, h, true, &event, &terminate, &early, &last), "fmi3DoStep");
        t += h;
        CHECK(fmi3GetFloat64(c, &vu, 1, &u, 1), "fmi3GetFloat64");
        printf("t=%.6f u=%.17g\n", t, u);
    }
    CHECK(fmi3Terminate(c), "fmi3Terminate");
done:
    fmi3FreeInstance(c);
    fmi3FreeInstance(c);    /* twice: harmless */
    return NULL;
}

int main(int argc, const char **argv)
{
    if (argc < 8) { fprintf(stderr, "usage: %s dir id token vr_x1d vr_u vr_Ts steps [thread]\n", argv[0]); return 64; }
    g_argv = argv;
    char path[4096];
    snprintf(path, sizeof path, "%s/binaries/x86_64-linux/%s.so", argv[1], argv[2]);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { printf("dlopen failed: %s\n", dlerror()); return 2; }
    if (argc > 8 && strcmp(argv[8], "thread") == 0) {
        pthread_t th;
        pthread_create(&th, NULL, run, lib);
        pthread_join(th, NULL);
    } else {
        run(lib);
    }
    fflush(stdout);
    dlclose(lib);
    printf("exit %d\n", g_rc);
    return g_rc;
}
