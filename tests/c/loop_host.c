/* A minimal FMI 2.0 host in C: the paper's three-FMU loop (Gauss-Seidel: reference, plant,
 * controller) over the native FMUs, timed. The floor of any host's per-step cost
 * (benchmarks/bench_native.py). Value references and GUIDs come on the command line:
 *   loop_host STEPS H  DIR GUID  (Trajectory)  DIR GUID VRS VALUES (DCMotor)
 *                      DIR GUID (ESOController)  x1d dx1d ddx1d  u theta  theta_meas x1d dx1d ddx1d  u
 * VRS and VALUES: the DCMotor parameters to set, comma-separated (e.g. 17,18 1.0,1.0).
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

typedef void *Component;
typedef struct { void *logger, *allocate, *free, *step_finished, *environment; } Callbacks;
typedef struct {
    Component c;
    int (*step)(Component, double, double, int);
    int (*set_real)(Component, const unsigned *, size_t, const double *);
    int (*get_real)(Component, const unsigned *, size_t, double *);
} Fmu;

#define MAX_PARAMETERS 16

static Fmu load(const char *dir, const char *model, const char *guid, const char *vrs, const char *values)
{
    char path[4096];
    Fmu f;
    Callbacks callbacks = {0};
    void *h;
    Component (*instantiate)(const char *, int, const char *, const char *, const Callbacks *, int, int);
    int (*setup)(Component, int, double, double, int, double), (*enter)(Component), (*leave)(Component);
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, model);
    h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (h == NULL) { fprintf(stderr, "%s\n", dlerror()); exit(2); }
    *(void **)&instantiate = dlsym(h, "fmi2Instantiate");
    *(void **)&setup = dlsym(h, "fmi2SetupExperiment");
    *(void **)&enter = dlsym(h, "fmi2EnterInitializationMode");
    *(void **)&leave = dlsym(h, "fmi2ExitInitializationMode");
    *(void **)&f.step = dlsym(h, "fmi2DoStep");
    *(void **)&f.set_real = dlsym(h, "fmi2SetReal");
    *(void **)&f.get_real = dlsym(h, "fmi2GetReal");
    f.c = instantiate(model, 1, guid, "", &callbacks, 0, 0);
    if (f.c == NULL) { fprintf(stderr, "%s: instantiate failed\n", model); exit(2); }
    setup(f.c, 0, 0.0, 0.0, 0, 0.0);
    if (vrs && values) {
        unsigned vr[MAX_PARAMETERS];
        double value[MAX_PARAMETERS];
        size_t n = 0;
        char *a = (char *)vrs, *b = (char *)values;
        while (n < MAX_PARAMETERS && *a && *b) {
            vr[n] = (unsigned)strtoul(a, &a, 10);
            value[n++] = strtod(b, &b);
            if (*a == ',') a++;
            if (*b == ',') b++;
        }
        if (f.set_real(f.c, vr, n, value) != 0) { fprintf(stderr, "%s: setting parameters failed\n", model); exit(2); }
    }
    enter(f.c);
    if (leave(f.c) != 0) { fprintf(stderr, "%s: exitInitializationMode failed\n", model); exit(2); }
    return f;
}

/* the value references of the loop's connections */
typedef struct { unsigned ref[3], u, theta, in[4], out_u; } Wiring;

/* STEPS macro steps of fresh instances; seconds of the loop, and the last u and theta */
static double run(char **argv, long n, double h, const Wiring *v, double *u_out, double *theta_out)
{
    long k;
    double ref[3], theta = 0.0, in[4], u;
    struct timespec a, b;
    Fmu traj = load(argv[3], "Trajectory", argv[4], NULL, NULL);
    Fmu plant = load(argv[5], "DCMotor", argv[6], argv[7], argv[8]);
    Fmu ctl = load(argv[9], "ESOController", argv[10], NULL, NULL);
    ctl.get_real(ctl.c, &v->out_u, 1, &u);
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (k = 0; k < n; k++) {
        double t = k * h;
        traj.step(traj.c, t, h, 1);
        traj.get_real(traj.c, v->ref, 3, ref);
        plant.set_real(plant.c, &v->u, 1, &u);
        plant.step(plant.c, t, h, 1);
        plant.get_real(plant.c, &v->theta, 1, &theta);
        in[0] = theta; in[1] = ref[0]; in[2] = ref[1]; in[3] = ref[2];
        ctl.set_real(ctl.c, v->in, 4, in);
        ctl.step(ctl.c, t, h, 1);
        ctl.get_real(ctl.c, &v->out_u, 1, &u);
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    *u_out = u;
    *theta_out = theta;
    return (b.tv_sec - a.tv_sec) + (b.tv_nsec - a.tv_nsec) * 1e-9;
}

int main(int argc, char **argv)
{
    long n;
    double h, u, theta, seconds;
    Wiring v;
    int i;
    if (argc != 22) { fprintf(stderr, "usage: see loop_host.c\n"); return 2; }
    n = atol(argv[1]);
    h = atof(argv[2]);
    for (i = 0; i < 3; i++) v.ref[i] = (unsigned)atol(argv[11 + i]);
    v.u = (unsigned)atol(argv[14]);
    v.theta = (unsigned)atol(argv[15]);
    for (i = 0; i < 4; i++) v.in[i] = (unsigned)atol(argv[16 + i]);
    v.out_u = (unsigned)atol(argv[20]);
    (void)argv[21];
    /* untimed passes first, each on its own instances, for 0.3 s at least: a new process lands
       on an idle core, whose clock takes a while to come up, and a short run would time that
       (seen: 2.6 us per step for 10,000 steps, 0.9 for 250,000), and the first touch of the
       code and data */
    for (seconds = 0.0; seconds < 0.3;)
        seconds += run(argv, n, h, &v, &u, &theta);
    seconds = run(argv, n, h, &v, &u, &theta);
    printf("US_PER_STEP %.4f u %.17g theta %.17g\n", seconds * 1e6 / n, u, theta);
    return 0;
}
