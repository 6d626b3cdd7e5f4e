/* Threads of one FMI 2.0 host using different instances of one native FMU at once, as FMI
 * allows: compiled together with the FMU's sources (the one C layer over the physics backend)
 * and -fsanitize=thread by tests/test_threads_tsan.py, so that every race of the layer's
 * registries (instances, FMU states) is a ThreadSanitizer report.
 *
 *   thread_host TOKEN THREADS ROUNDS
 *
 * Each thread, ROUNDS times: instantiates, initializes, steps, reads and writes values, gets
 * FMU states (some freed, some set, some serialized and deserialized, some left for
 * fmi2FreeInstance to free), then frees the instance. Every status is checked against what
 * one thread alone gets; exit 0, or 1 with a line on stderr. */
#define _POSIX_C_SOURCE 200809L
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *Component;
typedef struct {
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    void *(*allocate)(size_t, size_t);
    void (*release)(void *);
    void (*step_finished)(void *, int);
    void *environment;
} Callbacks;

Component fmi2Instantiate(const char *, int, const char *, const char *, const Callbacks *, int, int);
void fmi2FreeInstance(Component);
int fmi2SetupExperiment(Component, int, double, double, int, double);
int fmi2EnterInitializationMode(Component);
int fmi2ExitInitializationMode(Component);
int fmi2DoStep(Component, double, double, int);
int fmi2GetReal(Component, const unsigned *, size_t, double *);
int fmi2SetReal(Component, const unsigned *, size_t, const double *);
int fmi2GetFMUstate(Component, void **);
int fmi2SetFMUstate(Component, void *);
int fmi2FreeFMUstate(Component, void **);
int fmi2SerializedFMUstateSize(Component, void *, size_t *);
int fmi2SerializeFMUstate(Component, void *, char *, size_t);
int fmi2DeSerializeFMUstate(Component, const char *, size_t, void **);

static const char *token;
static int rounds;
static pthread_mutex_t failure_lock = PTHREAD_MUTEX_INITIALIZER;
static int failures;

static void quiet(void *env, const char *name, int status, const char *category, const char *format, ...)
{
    (void)env; (void)name; (void)status; (void)category; (void)format;
}

static void fail(int thread, int round, const char *what, int status)
{
    pthread_mutex_lock(&failure_lock);
    if (failures++ < 10) fprintf(stderr, "thread %d round %d: %s returned %d\n", thread, round, what, status);
    pthread_mutex_unlock(&failure_lock);
}

#define EXPECT_OK(call) do { int s_ = (call); if (s_ != 0) fail(id, round, #call, s_); } while (0)

static void *work(void *arg)
{
    int id = (int)(size_t)arg, round;
    Callbacks cb = {quiet, calloc, free, NULL, NULL};
    for (round = 0; round < rounds; round++) {
        char name[32];
        void *kept[4] = {NULL, NULL, NULL, NULL}, *copy = NULL;
        unsigned vr[3] = {0, 1, 2};
        double values[3], t = 0.0, h = 2e-4;   /* the paper's Ts: a whole sample of every model */
        size_t size = 0;
        char *bytes;
        int k;
        Component c;
        snprintf(name, sizeof name, "t%d_%d", id, round);
        c = fmi2Instantiate(name, 1, token, "file:///nowhere", &cb, 0, 0);
        if (!c) { fail(id, round, "fmi2Instantiate", -1); continue; }
        EXPECT_OK(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0));
        EXPECT_OK(fmi2EnterInitializationMode(c));
        EXPECT_OK(fmi2ExitInitializationMode(c));
        for (k = 0; k < 4; k++) {
            EXPECT_OK(fmi2DoStep(c, t, h, 1));
            t += h;
            EXPECT_OK(fmi2GetReal(c, vr, 3, values));
            EXPECT_OK(fmi2GetFMUstate(c, &kept[k]));
        }
        EXPECT_OK(fmi2SetFMUstate(c, kept[1]));
        EXPECT_OK(fmi2FreeFMUstate(c, &kept[0]));
        EXPECT_OK(fmi2SerializedFMUstateSize(c, kept[2], &size));
        bytes = (char *)malloc(size ? size : 1);
        if (bytes) {
            EXPECT_OK(fmi2SerializeFMUstate(c, kept[2], bytes, size));
            EXPECT_OK(fmi2DeSerializeFMUstate(c, bytes, size, &copy));
            free(bytes);
        }
        EXPECT_OK(fmi2SetFMUstate(c, copy));
        EXPECT_OK(fmi2GetFMUstate(c, &kept[3]));   /* overwrites that state in place */
        if (round % 2) EXPECT_OK(fmi2FreeFMUstate(c, &kept[1]));
        /* the others (kept[2], kept[3], copy, kept[1] every other round): fmi2FreeInstance's */
        fmi2FreeInstance(c);
    }
    return NULL;
}

int main(int argc, char **argv)
{
    pthread_t threads[64];
    int n, i;
    if (argc != 4 || (n = atoi(argv[2])) < 1 || n > 64 || (rounds = atoi(argv[3])) < 1) {
        fprintf(stderr, "usage: thread_host TOKEN THREADS(1-64) ROUNDS\n");
        return 2;
    }
    token = argv[1];
    for (i = 0; i < n; i++)
        if (pthread_create(&threads[i], NULL, work, (void *)(size_t)i) != 0) {
            fprintf(stderr, "cannot start thread %d\n", i);
            return 2;
        }
    for (i = 0; i < n; i++) pthread_join(threads[i], NULL);
    if (failures) { fprintf(stderr, "%d calls did not return OK\n", failures); return 1; }
    printf("%d threads x %d rounds: every call OK\n", n, rounds);
    return 0;
}
