/* An FMI 2.0 / 3.0 co-simulation host of our own, one source for every platform (dlopen on
 * Linux, LoadLibrary on Windows), cross-compiled beside each binary of our native FMUs and
 * run there (tests/test_platforms.py: natively, under wine, under qemu-aarch64). It drives
 * the three models through their binaries in BINDIR and prints what they answer: numbers
 * with %.17g (read back exactly), statuses and every logged line, so that the runs of two
 * platforms can be compared as text.
 *
 *   platform_host VERSION BINDIR SUFFIX MODE STEPS H FILE1 FILE2  (Trajectory) (DCMotor) (ESOController)
 *   each model: TOKEN SETTINGS OUTPUTS INPUTS
 *     SETTINGS  comma-separated r<vr>=<real>, i<vr>=<integer>, b<vr>=<0|1> ("-": none)
 *     OUTPUTS   value references of the Real outputs printed; INPUTS those of its inputs
 *     (the wiring: Trajectory's 3 outputs -> ESOController inputs 2..4; DCMotor's first
 *     output (theta) -> ESOController input 1; ESOController's first output (u) -> DCMotor's
 *     first input)
 *   MODE  motor            DCMotor alone, u = 2 V, STEPS steps of H s; prints its outputs
 *         loop             the three in a loop (Gauss-Seidel: reference, plant, controller)
 *         save             the loop for STEPS steps, the three FMU states serialized into
 *                          FILE1, then STEPS steps more
 *         restore          fresh instances take the states of FILE1, then STEPS steps more
 *         hostile-<Model>  untrusted names and values: odd instance names; each SETTINGS
 *                          entry alone at initialization; NaN/inf inputs; illegal doStep
 *                          arguments; unknown value references
 *         mutate-<Model>   each state of FILE2 (u32 length + bytes, repeated) given to an
 *                          instance of the loop at step STEPS: status, lines, and whether
 *                          the instance is unchanged (its own state serialized again)
 * Exit 0, or 2 with a line on stderr when a binary cannot be loaded or a run fails. */
#if defined(_WIN32)
#include <windows.h>
#include <fcntl.h>
#include <io.h>
#else
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#endif
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_VRS 64
enum { TRAJECTORY, DCMOTOR, CONTROLLER, N_MODELS };
static const char *const MODEL_NAMES[N_MODELS] = {"Trajectory", "DCMotor", "ESOController"};

typedef struct {
    char type;          /* 'r', 'i', 'b' */
    unsigned vr;
    double value;
} Setting;

typedef struct {
    const char *model, *token;
    Setting settings[MAX_VRS];
    size_t n_settings;
    unsigned outputs[MAX_VRS], inputs[MAX_VRS];
    size_t n_outputs, n_inputs;
    void *library;
    void *c;            /* the instance */
} Fmu;

static int version;

/* ---- loading ---------------------------------------------------------------------------- */
static void *open_library(const char *path)
{
#if defined(_WIN32)
    return (void *)LoadLibraryA(path);
#else
    return dlopen(path, RTLD_NOW | RTLD_LOCAL);
#endif
}

typedef void (*Function)(void);

static Function symbol(const Fmu *f, const char *name)
{
    Function fn;
#if defined(_WIN32)
    fn = (Function)(void (*)(void))GetProcAddress((HMODULE)f->library, name);
#else
    *(void **)&fn = dlsym(f->library, name);
#endif
    if (!fn) { fprintf(stderr, "%s: no %s\n", f->model, name); exit(2); }
    return fn;
}

/* the FMU's function `name` as a pointer of `type` (exit 2 when the binary has none) */
#define CALL(f, type, name) ((type)symbol(f, name))

/* ---- logging: every line the FMU gives a host, as data -------------------------------- */
static void print_line(const char *who, int status, const char *category, const char *message)
{
    printf("  log %s %d %s: %s\n", who ? who : "(null)", status, category ? category : "(null)",
           message ? message : "(null)");
}

static void logger2(void *env, const char *name, int status, const char *category, const char *message, ...)
{
    char text[8192];
    va_list args;
    (void)env;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    print_line(name, status, category, text);
}

static void logger3(void *env, int status, const char *category, const char *message)
{
    (void)env;
    print_line("-", status, category, message);
}

typedef struct { void *logger, *allocate, *free, *step_finished, *environment; } Callbacks2;
static Callbacks2 callbacks2 = {(void *)logger2, (void *)calloc, (void *)free, NULL, NULL};

/* ---- the FMI calls, one function per call for both versions ---------------------------- */
static void *instantiate(Fmu *f, const char *name)
{
    if (version == 2)
        return CALL(f, void *(*)(const char *, int, const char *, const char *, const void *, int, int),
                    "fmi2Instantiate")(name, 1, f->token, "", &callbacks2, 0, 0);
    return CALL(f, void *(*)(const char *, const char *, const char *, _Bool, _Bool, _Bool, _Bool,
                             const unsigned *, size_t, void *, void *, void *),
                "fmi3InstantiateCoSimulation")(name, f->token, "", 0, 0, 0, 0, NULL, 0, NULL,
                                               (void *)logger3, NULL);
}

static int enter_initialization(Fmu *f)
{
    if (version == 2) {
        int s = CALL(f, int (*)(void *, int, double, double, int, double), "fmi2SetupExperiment")(
            f->c, 0, 0.0, 0.0, 0, 0.0);
        return s > 1 ? s : CALL(f, int (*)(void *), "fmi2EnterInitializationMode")(f->c);
    }
    return CALL(f, int (*)(void *, _Bool, double, double, _Bool, double), "fmi3EnterInitializationMode")(
        f->c, 0, 0.0, 0.0, 0, 0.0);
}

static int exit_initialization(Fmu *f)
{
    return CALL(f, int (*)(void *), version == 2 ? "fmi2ExitInitializationMode" : "fmi3ExitInitializationMode")(f->c);
}

static int set_real(Fmu *f, const unsigned *vr, size_t n, const double *x)
{
    if (version == 2) return CALL(f, int (*)(void *, const unsigned *, size_t, const double *), "fmi2SetReal")(f->c, vr, n, x);
    return CALL(f, int (*)(void *, const unsigned *, size_t, const double *, size_t), "fmi3SetFloat64")(f->c, vr, n, x, n);
}

static int get_real(Fmu *f, const unsigned *vr, size_t n, double *x)
{
    if (version == 2) return CALL(f, int (*)(void *, const unsigned *, size_t, double *), "fmi2GetReal")(f->c, vr, n, x);
    return CALL(f, int (*)(void *, const unsigned *, size_t, double *, size_t), "fmi3GetFloat64")(f->c, vr, n, x, n);
}

static int set_setting(Fmu *f, const Setting *s)
{
    if (s->type == 'r') return set_real(f, &s->vr, 1, &s->value);
    if (s->type == 'i') {
        int32_t i = (int32_t)s->value;
        if (version == 2) return CALL(f, int (*)(void *, const unsigned *, size_t, const int32_t *), "fmi2SetInteger")(f->c, &s->vr, 1, &i);
        return CALL(f, int (*)(void *, const unsigned *, size_t, const int32_t *, size_t), "fmi3SetInt32")(f->c, &s->vr, 1, &i, 1);
    }
    if (version == 2) {
        int b = s->value != 0.0;
        return CALL(f, int (*)(void *, const unsigned *, size_t, const int *), "fmi2SetBoolean")(f->c, &s->vr, 1, &b);
    } else {
        _Bool b = s->value != 0.0;
        return CALL(f, int (*)(void *, const unsigned *, size_t, const _Bool *, size_t), "fmi3SetBoolean")(f->c, &s->vr, 1, &b, 1);
    }
}

static int do_step(Fmu *f, double t, double h)
{
    _Bool event = 0, terminate = 0, early = 0;
    double last = 0.0;
    if (version == 2) return CALL(f, int (*)(void *, double, double, int), "fmi2DoStep")(f->c, t, h, 1);
    return CALL(f, int (*)(void *, double, double, _Bool, _Bool *, _Bool *, _Bool *, double *), "fmi3DoStep")(
        f->c, t, h, 1, &event, &terminate, &early, &last);
}

static void free_instance(Fmu *f)
{
    CALL(f, void (*)(void *), version == 2 ? "fmi2FreeInstance" : "fmi3FreeInstance")(f->c);
    f->c = NULL;
}

/* the instance's FMU state, serialized: malloc'd bytes (*size), or NULL */
static unsigned char *serialize(Fmu *f, size_t *size)
{
    void *state = NULL;
    unsigned char *bytes;
    const char *get = version == 2 ? "fmi2GetFMUstate" : "fmi3GetFMUState";
    const char *measure = version == 2 ? "fmi2SerializedFMUstateSize" : "fmi3SerializedFMUStateSize";
    const char *write = version == 2 ? "fmi2SerializeFMUstate" : "fmi3SerializeFMUState";
    const char *release = version == 2 ? "fmi2FreeFMUstate" : "fmi3FreeFMUState";
    if (CALL(f, int (*)(void *, void **), get)(f->c, &state) > 1) return NULL;
    if (CALL(f, int (*)(void *, void *, size_t *), measure)(f->c, state, size) > 1) return NULL;
    bytes = (unsigned char *)malloc(*size ? *size : 1);
    if (!bytes || CALL(f, int (*)(void *, void *, unsigned char *, size_t), write)(f->c, state, bytes, *size) > 1) {
        free(bytes);
        return NULL;
    }
    CALL(f, int (*)(void *, void **), release)(f->c, &state);
    return bytes;
}

/* the state `bytes` restored into the instance: the status of the first call that failed */
static int deserialize(Fmu *f, const unsigned char *bytes, size_t size)
{
    void *state = NULL;
    int s = CALL(f, int (*)(void *, const unsigned char *, size_t, void **),
                 version == 2 ? "fmi2DeSerializeFMUstate" : "fmi3DeserializeFMUState")(f->c, bytes, size, &state);
    if (s > 1) return s;
    s = CALL(f, int (*)(void *, void *), version == 2 ? "fmi2SetFMUstate" : "fmi3SetFMUState")(f->c, state);
    CALL(f, int (*)(void *, void **), version == 2 ? "fmi2FreeFMUstate" : "fmi3FreeFMUState")(f->c, &state);
    return s;
}

/* ---- the command line -------------------------------------------------------------------- */
static size_t parse_vrs(const char *text, unsigned *out)
{
    size_t n = 0;
    char *end;
    if (strcmp(text, "-") == 0) return 0;
    while (*text && n < MAX_VRS) {
        out[n++] = (unsigned)strtoul(text, &end, 10);
        text = *end == ',' ? end + 1 : end;
        if (end == text && *end) break;
    }
    return n;
}

static size_t parse_settings(const char *text, Setting *out)
{
    size_t n = 0;
    char *end;
    if (strcmp(text, "-") == 0) return 0;
    while (*text && n < MAX_VRS) {
        out[n].type = *text++;
        out[n].vr = (unsigned)strtoul(text, &end, 10);
        out[n].value = strtod(end + 1, &end);     /* after '=' */
        n++;
        if (*end != ',') break;
        text = end + 1;
    }
    return n;
}

static void load(Fmu *f, const char *bindir, const char *suffix)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/%s%s", bindir, f->model, suffix);
    f->library = open_library(path);
    if (!f->library) { fprintf(stderr, "cannot load %s\n", path); exit(2); }
}

/* a fresh instance, in initialization mode with the settings set (all, or only `only`) */
static int start(Fmu *f, const char *name, const Setting *only)
{
    size_t k;
    f->c = instantiate(f, name);
    if (!f->c) return 3;
    if (enter_initialization(f) > 1) return 3;
    if (only) return set_setting(f, only);
    for (k = 0; k < f->n_settings; k++)
        if (set_setting(f, &f->settings[k]) > 1) return 3;
    return 0;
}

static void ready(Fmu *f)
{
    if (start(f, f->model, NULL) > 1 || exit_initialization(f) > 1) {
        fprintf(stderr, "%s: initialization failed\n", f->model);
        exit(2);
    }
}

static void print_values(const char *label, long k, double h, Fmu *f)
{
    double x[MAX_VRS];
    size_t i;
    get_real(f, f->outputs, f->n_outputs, x);
    printf("%s %ld %.17g", label, k, k * h);
    for (i = 0; i < f->n_outputs; i++) printf(" %.17g", x[i]);
    printf("\n");
}

/* ---- the runs -------------------------------------------------------------------------------- */
static void step_or_die(Fmu *f, double t, double h)
{
    int s = do_step(f, t, h);
    if (s > 1) { fprintf(stderr, "%s: doStep at t = %.17g gave %d\n", f->model, t, s); exit(2); }
}

/* steps k0 .. k1-1 of the loop; prints the three's outputs every `every` steps and at the end */
static void loop(Fmu *fmu, long k0, long k1, double h, long every)
{
    Fmu *traj = &fmu[TRAJECTORY], *plant = &fmu[DCMOTOR], *ctl = &fmu[CONTROLLER];
    double ref[3], theta, in[4], u;
    long k;
    get_real(ctl, ctl->outputs, 1, &u);
    for (k = k0; k < k1; k++) {
        double t = k * h;
        step_or_die(traj, t, h);
        get_real(traj, traj->outputs, 3, ref);
        set_real(plant, plant->inputs, 1, &u);
        step_or_die(plant, t, h);
        get_real(plant, plant->outputs, 1, &theta);
        in[0] = theta; in[1] = ref[0]; in[2] = ref[1]; in[3] = ref[2];
        set_real(ctl, ctl->inputs, 4, in);
        step_or_die(ctl, t, h);
        get_real(ctl, ctl->outputs, 1, &u);
        if ((k + 1) % every == 0 || k + 1 == k1) {
            int i;
            for (i = 0; i < N_MODELS; i++) print_values(fmu[i].model, k + 1, h, &fmu[i]);
        }
    }
}

static void write_states(Fmu *fmu, const char *file)
{
    FILE *out = fopen(file, "wb");
    int i;
    if (!out) { fprintf(stderr, "cannot write %s\n", file); exit(2); }
    for (i = 0; i < N_MODELS; i++) {
        size_t size;
        unsigned char *bytes = serialize(&fmu[i], &size);
        uint32_t n = (uint32_t)size;
        if (!bytes) { fprintf(stderr, "%s: serializing failed\n", fmu[i].model); exit(2); }
        fwrite(&n, 4, 1, out);     /* little-endian on every platform here */
        fwrite(bytes, 1, size, out);
        free(bytes);
    }
    fclose(out);
}

/* the next record of a file of (u32 length, bytes): malloc'd, or NULL at its end */
static unsigned char *read_record(FILE *in, size_t *size)
{
    uint32_t n;
    unsigned char *bytes;
    if (fread(&n, 4, 1, in) != 1) return NULL;
    bytes = (unsigned char *)malloc(n ? n : 1);
    if (!bytes || fread(bytes, 1, n, in) != n) { fprintf(stderr, "a truncated record\n"); exit(2); }
    *size = n;
    return bytes;
}

static FILE *open_or_die(const char *file)
{
    FILE *in = fopen(file, "rb");
    if (!in) { fprintf(stderr, "cannot read %s\n", file); exit(2); }
    return in;
}

static void read_states(Fmu *fmu, const char *file)
{
    FILE *in = open_or_die(file);
    int i;
    for (i = 0; i < N_MODELS; i++) {
        size_t size;
        unsigned char *bytes = read_record(in, &size);
        int s;
        if (!bytes) { fprintf(stderr, "%s: no state for %s\n", file, fmu[i].model); exit(2); }
        s = deserialize(&fmu[i], bytes, size);
        if (s > 1) { fprintf(stderr, "%s: restoring the state gave %d\n", fmu[i].model, s); exit(2); }
        free(bytes);
    }
    fclose(in);
}

/* untrusted input to one model: every answer printed */
static void hostile(Fmu *f, double h)
{
    static const char *const names[] = {"", " \t\n", "\xff\xfe", "bad%s%n%d", "\xc3\xbcn\xc3\xaf", "\xe2\x82", NULL};
    char long_name[1001];
    size_t k;
    int s;
    memset(long_name, 'n', sizeof long_name - 1);
    long_name[sizeof long_name - 1] = '\0';
    printf("name NULL\n");
    f->c = instantiate(f, NULL);
    printf(" -> %s\n", f->c ? "instance" : "NULL");
    if (f->c) free_instance(f);
    for (k = 0; names[k]; k++) {
        printf("name %zu\n", k);
        f->c = instantiate(f, names[k]);
        printf(" -> %s\n", f->c ? "instance" : "NULL");
        if (f->c) free_instance(f);
    }
    printf("name long\n");
    f->c = instantiate(f, long_name);
    if (f->c) {
        unsigned unknown = 100000;
        double x = 0.0;
        printf(" -> instance; unknown vr: %d\n", get_real(f, &unknown, 1, &x));   /* a line with the name */
        free_instance(f);
    }
    for (k = 0; k < f->n_settings; k++) {   /* each value alone, then initialization */
        const Setting *v = &f->settings[k];
        s = start(f, "v", v);
        printf("set %c%u=%.17g -> %d\n", v->type, v->vr, v->value, s);
        printf("exit initialization -> %d\n", s > 1 ? -1 : exit_initialization(f));
        if (f->c) free_instance(f);
    }
    for (k = 0; k < f->n_inputs; k++) {     /* each input NaN, inf, then a step */
        static const double bad[] = {NAN, INFINITY, -INFINITY};
        size_t b;
        for (b = 0; b < 3; b++) {
            Fmu g = *f;
            g.n_settings = 0;
            s = start(&g, "i", NULL);
            if (s <= 1) s = exit_initialization(&g);
            printf("input %u=%g: init %d\n", f->inputs[k], bad[b], s);
            printf("set %d\n", set_real(&g, &f->inputs[k], 1, &bad[b]));
            printf("step %d\n", do_step(&g, 0.0, h));
            free_instance(&g);
        }
    }
    {   /* illegal doStep arguments, then references that do not exist */
        static const double steps[][2] = {{NAN, 2e-4}, {0.0, 0.0}, {0.0, -2e-4}, {0.0, INFINITY}, {1.0, 2e-4}};
        unsigned unknown[2] = {100000, 4294967295u};
        double x[2] = {1.0, 1.0};
        Fmu g = *f;
        g.n_settings = 0;
        for (k = 0; k < sizeof steps / sizeof steps[0]; k++) {
            s = start(&g, "s", NULL);
            if (s <= 1) s = exit_initialization(&g);
            printf("step t=%g h=%g: init %d\n", steps[k][0], steps[k][1], s);
            printf("step %d\n", do_step(&g, steps[k][0], steps[k][1]));
            free_instance(&g);
        }
        start(&g, "r", NULL);
        printf("unknown vrs: set %d\n", set_real(&g, unknown, 2, x));
        printf("get %d\n", get_real(&g, unknown, 2, x));
        free_instance(&g);
    }
}

/* each state of `file` offered to model `f` of a loop at step `steps` */
static void mutate(Fmu *fmu, Fmu *f, const char *file, long steps, double h)
{
    FILE *in = open_or_die(file);
    size_t size, before_size, after_size;
    unsigned char *bytes, *before, *after;
    long k = 0;
    int i;
    for (i = 0; i < N_MODELS; i++) ready(&fmu[i]);
    loop(fmu, 0, steps, h, steps + 1);
    before = serialize(f, &before_size);
    if (!before) { fprintf(stderr, "%s: serializing failed\n", f->model); exit(2); }
    while ((bytes = read_record(in, &size)) != NULL) {
        int s = deserialize(f, bytes, size);
        after = serialize(f, &after_size);
        printf("mutation %ld (%zu bytes) -> %d, unchanged %d\n", k++, size, s,
               after && after_size == before_size && memcmp(after, before, before_size) == 0);
        free(after);
        free(bytes);
    }
    fclose(in);
    free(before);
}

int main(int argc, char **argv)
{
    Fmu fmu[N_MODELS];
    const char *mode;
    long steps;
    double h;
    int i;
#if defined(_WIN32)
    _setmode(_fileno(stdout), _O_BINARY);   /* the same bytes as on Linux: no \r\n */
#endif
    if (argc != 9 + 4 * N_MODELS) { fprintf(stderr, "usage: see platform_host.c\n"); return 2; }
    version = atoi(argv[1]);
    mode = argv[4];
    steps = atol(argv[5]);
    h = strtod(argv[6], NULL);
    memset(fmu, 0, sizeof fmu);
    for (i = 0; i < N_MODELS; i++) {
        char **a = argv + 9 + 4 * i;
        fmu[i].model = MODEL_NAMES[i];
        fmu[i].token = a[0];
        fmu[i].n_settings = parse_settings(a[1], fmu[i].settings);
        fmu[i].n_outputs = parse_vrs(a[2], fmu[i].outputs);
        fmu[i].n_inputs = parse_vrs(a[3], fmu[i].inputs);
        load(&fmu[i], argv[2], argv[3]);
    }
    if (strcmp(mode, "motor") == 0) {
        Fmu *plant = &fmu[DCMOTOR];
        double u = 2.0;          /* V */
        long k;
        ready(plant);
        for (k = 0; k < steps; k++) {
            set_real(plant, plant->inputs, 1, &u);
            step_or_die(plant, k * h, h);
            print_values("DCMotor", k + 1, h, plant);
        }
    } else if (strcmp(mode, "loop") == 0 || strcmp(mode, "save") == 0) {
        for (i = 0; i < N_MODELS; i++) ready(&fmu[i]);
        loop(fmu, 0, steps, h, 1);
        if (strcmp(mode, "save") == 0) {
            write_states(fmu, argv[7]);
            printf("saved\n");
            loop(fmu, steps, 2 * steps, h, 1);
        }
    } else if (strcmp(mode, "restore") == 0) {
        for (i = 0; i < N_MODELS; i++) ready(&fmu[i]);
        read_states(fmu, argv[7]);
        printf("saved\n");
        loop(fmu, steps, 2 * steps, h, 1);
    } else if (strncmp(mode, "hostile-", 8) == 0 || strncmp(mode, "mutate-", 7) == 0) {
        const char *model = strchr(mode, '-') + 1;
        for (i = 0; i < N_MODELS && strcmp(model, MODEL_NAMES[i]) != 0; i++) {}
        if (i == N_MODELS) { fprintf(stderr, "unknown model in %s\n", mode); return 2; }
        if (mode[0] == 'h') hostile(&fmu[i], h);
        else mutate(fmu, &fmu[i], argv[8], steps, h);
    } else {
        fprintf(stderr, "unknown mode %s\n", mode);
        return 2;
    }
    for (i = 0; i < N_MODELS; i++)
        if (fmu[i].c) free_instance(&fmu[i]);
    return 0;
}
