/* The FMI-version-free half of our native FMUs; see fmu_core.h. The rules (which call in
 * which state, which variable write in which state, the message formats) come from the
 * generated eso_tables.h (fmu_support/rules.py); the behaviour of initialization and of a
 * step is that of the Python builds' fmu_support/table_logic.py. */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmu_core.h"
#if defined(_MSC_VER)
#include <windows.h>
#endif

#define MAGIC 0x45534f53u                  /* "ESOS" */
#define STATE_FORMAT_VERSION 1u
#define ALIGN(n) (((n) + 15u) & ~(size_t)15u)
#define OFFSET_VALUES ALIGN(sizeof(Machine))
#define OFFSET_MODEL (OFFSET_VALUES + ALIGN(sizeof(Values)))
#define NO_FIELD ((size_t)-1)

/* ---- registries of live pointers (instances, FMU states): a freed pointer is recognised,
 * never dereferenced. Lookups scan only the slots ever used. ------------------------------- */
#define REGISTRY_SIZE 4096
typedef struct {
    void *volatile slot[REGISTRY_SIZE];
    volatile long top;
} Registry;
static Registry instances, states;

static int cas_pointer(void *volatile *where, void *expected, void *value)
{
#if defined(_MSC_VER)
    return InterlockedCompareExchangePointer((void *volatile *)where, value, expected) == expected;
#else
    return __sync_bool_compare_and_swap(where, expected, value);
#endif
}

static int registry_add(Registry *r, void *p)
{
    long i;
    for (i = 0; i < REGISTRY_SIZE; i++) {
        if (cas_pointer(&r->slot[i], NULL, p)) {
            while (r->top < i + 1) {   /* raise the high-water mark to i + 1 */
                long top = r->top;
#if defined(_MSC_VER)
                InterlockedCompareExchange(&r->top, i + 1, top);
#else
                __sync_bool_compare_and_swap(&r->top, top, i + 1);
#endif
            }
            return 1;
        }
    }
    return 0;
}

static int registry_remove(Registry *r, const void *p)
{
    long i, top = r->top;
    for (i = 0; i < top; i++)
        if (r->slot[i] == p && cas_pointer(&r->slot[i], (void *)p, NULL)) return 1;
    return 0;
}

static int registry_has(Registry *r, const void *p)
{
    long i, top = r->top;
    if (p == NULL) return 0;
    for (i = 0; i < top; i++)
        if (r->slot[i] == p) return 1;
    return 0;
}

int core_live(const void *p) { return registry_has(&instances, p); }

/* ---- instances ----------------------------------------------------------------------------- */
Machine *core_machine(Instance *inst) { return (Machine *)inst->data; }
Values *core_values(Instance *inst) { return (Values *)(inst->data + OFFSET_VALUES); }
static ModelState *model_of(Instance *inst) { return (ModelState *)(inst->data + OFFSET_MODEL); }

static void set_defaults(Instance *inst)
{
    Values *v = core_values(inst);
    int i;
    for (i = 0; i < ESO_N_VARIABLES; i++) {
        size_t offset = model_value_offsets[i];
        if (offset == NO_FIELD) continue;
        if (eso_variables[i].type == ESO_REAL)
            *(double *)((char *)v + offset) = eso_variables[i].start;
        else
            *(int *)((char *)v + offset) = (int)eso_variables[i].start;
    }
}

static void machine_reset(Instance *inst)
{
    Machine *m = core_machine(inst);
    memset(inst->data, 0, inst->data_size);
    m->state = ESO_INSTANTIATED;
    set_defaults(inst);
}

Instance *core_instantiate(const char *name, EmitLog emit, void *const host[4], int logging_on)
{
    Instance *inst = (Instance *)calloc(1, sizeof(Instance));
    size_t n = strlen(name ? name : "") + 1;
    if (inst == NULL) return NULL;
    inst->magic = MAGIC;
    inst->name = (char *)malloc(n);
    inst->data_size = OFFSET_MODEL + ALIGN(model_state_size());
    inst->data = (unsigned char *)calloc(1, inst->data_size);
    if (inst->name == NULL || inst->data == NULL || !registry_add(&instances, inst)) {
        free(inst->name);
        free(inst->data);
        free(inst);
        return NULL;
    }
    memcpy(inst->name, name ? name : "", n);
    inst->emit = emit;
    memcpy(inst->host, host, sizeof inst->host);
    inst->logging_on = logging_on;
    machine_reset(inst);
    return inst;
}

void core_free(Instance *inst)
{
    registry_remove(&instances, inst);
    inst->magic = 0;
    free(inst->name);
    free(inst->data);
    free(inst);
}

/* ---- logging: problems always, the rest when logging is on ---------------------------------- */
char *core_format(const char *format, va_list args)
{
    va_list again;
    int n;
    char *text;
    va_copy(again, args);
    n = vsnprintf(NULL, 0, format, again);
    va_end(again);
    if (n < 0 || (text = (char *)malloc((size_t)n + 1)) == NULL) return NULL;
    vsnprintf(text, (size_t)n + 1, format, args);
    return text;
}

void core_log(Instance *inst, int status, const char *format, ...)
{
    char *message;
    va_list args;
    if (status == CORE_OK && !inst->logging_on) return;
    va_start(args, format);
    message = core_format(format, args);   /* whole, however long the instance name */
    va_end(args);
    inst->emit(inst, status, status >= CORE_ERROR ? "logStatusError"
               : status == CORE_DISCARD ? "logStatusDiscard"
               : status == CORE_WARNING ? "logStatusWarning" : "logAll", message ? message : "out of memory");
    free(message);
}

static const char *state_name(Instance *inst) { return eso_state_names[core_machine(inst)->state]; }

static int refuse_call(Instance *inst, const char *function, int call)
{
    core_log(inst, CORE_ERROR, ESO_FMT_CALL_REFUSED, inst->name, function, state_name(inst),
             eso_calls[call].allowed);
    return 0;
}

int core_allowed(Instance *inst, int call)
{
    if (eso_calls[call].mask & ESO_BIT(core_machine(inst)->state)) return 1;
    return refuse_call(inst, eso_calls[call].name, call);
}

static void fail(Instance *inst, const char *message)
{
    Machine *m = core_machine(inst);
    if (!m->problem[0]) snprintf(m->problem, sizeof m->problem, "%s", message);
    m->state = ESO_ERROR;
    core_log(inst, CORE_ERROR, "%s: %s", inst->name, message);
}

/* ---- values ------------------------------------------------------------------------------------ */
static double real_value(Instance *inst, int vr)
{
    size_t offset = model_value_offsets[vr];
    if (offset == NO_FIELD) {   /* the FMI 3 independent variable */
        Machine *m = core_machine(inst);
        return m->t_end_known ? m->t_end : m->start_time;
    }
    return *(double *)((char *)core_values(inst) + offset);
}

static int check_refs(Instance *inst, int call, int type, const unsigned *vrs, size_t n)
{
    size_t k;
    for (k = 0; k < n; k++) {
        if (vrs[k] >= ESO_N_VARIABLES || eso_variables[vrs[k]].type != type) {
            core_log(inst, CORE_ERROR, ESO_FMT_UNKNOWN_VR, inst->name, eso_calls[call].name, vrs[k],
                     eso_type_names[type], eso_known_vrs[type]);
            return 0;
        }
    }
    return 1;
}

/* the Real variables of one causality, by value reference: looked up once, checked every step */
typedef struct { int count; int vr[ESO_N_VARIABLES]; } RealList;

enum { REALS_PARAMETER, REALS_INPUT, REALS_OUTPUT };
static const char *const real_causalities[3] = {"parameter", "input", "output"};

static const RealList *reals_of(int which)
{
    static RealList lists[3];
    static const char *const *const names = real_causalities;
    static volatile int ready;
    int c, i;
    if (!ready) {   /* the same result whoever fills it first */
        for (c = 0; c < 3; c++) {
            RealList list;
            list.count = 0;
            for (i = 0; i < ESO_N_VARIABLES; i++)
                if (eso_variables[i].type == ESO_REAL && strcmp(eso_variables[i].causality, names[c]) == 0)
                    list.vr[list.count++] = i;
            lists[c] = list;
        }
        ready = 1;
    }
    return &lists[which];
}

/* "<causality> <name> = <value> [<unit>] is not finite; ..." for the first non-finite Real, or 0 */
static int first_non_finite(Instance *inst, int which, char *out, size_t size)
{
    const RealList *list = reals_of(which);
    const char *causality = real_causalities[which];
    int k;
    char text[40];
    for (k = 0; k < list->count; k++) {
        int vr = list->vr[k];
        double value = real_value(inst, vr);
        if (!isfinite(value)) {
            const eso_variable *var = &eso_variables[vr];
            py_repr(value, text, sizeof text);
            snprintf(out, size, "%s %s = %s [%s] is not finite; a finite real number is accepted",
                     causality, var->name, text, var->unit);
            return 1;
        }
    }
    return 0;
}

static int parameter_problems(Instance *inst, char problems[][PROBLEM_LENGTH])
{
    char bad[PROBLEM_LENGTH];
    const Values *v = core_values(inst);
    int n = model_check(v, problems, MAX_PROBLEMS - 3), k, c;   /* each names its unit */
    static const int causalities[2] = {REALS_PARAMETER, REALS_INPUT};
    for (c = 0; c < 2; c++) {
        if (first_non_finite(inst, causalities[c], bad, sizeof bad)) {
            /* bad = "<causality> <name> = ...": skip if a problem names the variable already */
            const char *name = strchr(bad, ' ') + 1;
            size_t length = (size_t)(strchr(name, ' ') - name);
            int named = 0;
            for (k = 0; k < n; k++)
                if (strncmp(problems[k], name, length) == 0 && problems[k][length] == ' ') named = 1;
            if (!named) snprintf(problems[n++], PROBLEM_LENGTH, "%s", bad);
        }
    }
    if (n == 0) {   /* Ts / h_internal so short that a default step is unbounded work */
        unsigned parameter = 0;
        double dt = MODEL_DEFAULT_STEP, count = model_internal_steps(v, dt, &parameter);
        if (!(count <= ESO_MAX_INTERNAL_STEPS)) {
            double value = real_value(inst, (int)parameter);
            double shortest = isfinite(count) ? value * count / ESO_MAX_INTERNAL_STEPS : INFINITY;
            char value_text[40], dt_text[40];
            py_repr(value, value_text, sizeof value_text);
            py_repr(dt, dt_text, sizeof dt_text);
            snprintf(problems[n++], PROBLEM_LENGTH, "%s = %s %s makes the default step of %s s need %.6g "
                     "internal steps, more than the %d allowed in one call; accepted: %s >= %.6g %s",
                     eso_variables[parameter].name, value_text, eso_variables[parameter].unit, dt_text,
                     count, ESO_MAX_INTERNAL_STEPS, eso_variables[parameter].name, shortest,
                     eso_variables[parameter].unit);
        }
    }
    return n;
}

static void build_quietly(Instance *inst)
{
    char problems[MAX_PROBLEMS][PROBLEM_LENGTH];
    Machine *m = core_machine(inst);
    if (parameter_problems(inst, problems) == 0) {
        model_create(model_of(inst), core_values(inst), m->start_time);
        model_outputs(model_of(inst), core_values(inst));
        m->has_model = 1;
    }
}

int core_get(Instance *inst, int call, int type, const unsigned *vrs, size_t n, double *reals, int *ints)
{
    size_t k;
    if (!core_allowed(inst, call) || !check_refs(inst, call, type, vrs, n)) return CORE_ERROR;
    if (core_machine(inst)->state == ESO_INITIALIZATION)   /* outputs follow what is set now */
        build_quietly(inst);
    for (k = 0; k < n; k++) {
        if (type == ESO_REAL)
            reals[k] = real_value(inst, (int)vrs[k]);
        else
            ints[k] = *(int *)((char *)core_values(inst) + model_value_offsets[vrs[k]]);
    }
    return CORE_OK;
}

int core_set(Instance *inst, int call, int type, const unsigned *vrs, size_t n, const double *reals,
             const int *ints)
{
    size_t k;
    int state = core_machine(inst)->state;
    if (!core_allowed(inst, call) || !check_refs(inst, call, type, vrs, n)) return CORE_ERROR;
    for (k = 0; k < n; k++) {   /* check all, then write: a refused call changes nothing */
        const eso_variable *var = &eso_variables[vrs[k]];
        if (!(var->set_mask & ESO_BIT(state))) {
            core_log(inst, CORE_ERROR, ESO_FMT_SET_REFUSED, inst->name, var->name, var->causality,
                     var->variability, eso_state_names[state], eso_set_rules[var->set_rule][state]);
            return CORE_ERROR;
        }
    }
    for (k = 0; k < n; k++) {
        char *field = (char *)core_values(inst) + model_value_offsets[vrs[k]];
        if (type == ESO_REAL)
            *(double *)field = reals[k];
        else if (type == ESO_BOOLEAN)
            *(int *)field = ints[k] != 0;
        else
            *(int *)field = ints[k];
    }
    return CORE_OK;
}

/* ---- the state machine --------------------------------------------------------------------------- */
int core_setup(Instance *inst, int call, double start_time)
{
    Machine *m = core_machine(inst);
    char text[40];
    if (!core_allowed(inst, call)) return CORE_ERROR;
    if (!isfinite(start_time)) {
        py_repr(start_time, text, sizeof text);
        core_log(inst, CORE_ERROR, "%s: %s: start time %s s is not finite; a finite time is accepted",
                 inst->name, eso_calls[call].name, text);
        return CORE_ERROR;
    }
    m->start_time = m->t_end = start_time;
    m->t_end_known = 1;
    return CORE_OK;
}

int core_enter_initialization(Instance *inst, int call)
{
    if (!core_allowed(inst, call)) return CORE_ERROR;
    core_machine(inst)->state = ESO_INITIALIZATION;
    return CORE_OK;
}

int core_exit_initialization(Instance *inst, int call)
{
    char problems[MAX_PROBLEMS][PROBLEM_LENGTH];
    Machine *m = core_machine(inst);
    int n, k;
    size_t pos;
    if (!core_allowed(inst, call)) return CORE_ERROR;
    n = parameter_problems(inst, problems);
    if (n > 0) {
        pos = (size_t)snprintf(m->problem, sizeof m->problem, "cannot initialize: ");
        for (k = 0; k < n; k++) {   /* one line per problem */
            core_log(inst, CORE_ERROR, "%s: cannot initialize: %s", inst->name, problems[k]);
            if (pos < sizeof m->problem)
                pos += (size_t)snprintf(m->problem + pos, sizeof m->problem - pos, "%s%s", k ? "; " : "",
                                        problems[k]);
        }
        m->state = ESO_ERROR;
        return CORE_ERROR;
    }
    model_create(model_of(inst), core_values(inst), m->start_time);
    model_outputs(model_of(inst), core_values(inst));
    m->has_model = 1;
    m->state = ESO_STEP;
    return CORE_OK;
}

int core_do_step(Instance *inst, int call, double t, double h)
{
    Machine *m = core_machine(inst);
    const char *function = eso_calls[call].name;
    char t_text[40], h_text[40], end_text[40], bad[PROBLEM_LENGTH], problem[PROBLEM_LENGTH];
    char line[1024];
    unsigned parameter = 0;
    double count;
    if (!(eso_calls[call].mask & ESO_BIT(m->state))) {
        refuse_call(inst, function, call);
        return CORE_ERROR;
    }
    /* illegal arguments (FMI: Error), the texts of rules.step_problem; made only when needed:
     * this runs every step */
    if (!isfinite(t) || !isfinite(h) || !(h > 0.0)
        || (m->t_end_known
            && fabs(t - m->t_end) > ESO_STEP_TIME_TOLERANCE * fmax(fmax(fabs(t), fabs(m->t_end)), h))) {
        py_repr(t, t_text, sizeof t_text);
        py_repr(h, h_text, sizeof h_text);
        if (!isfinite(t))
            snprintf(bad, sizeof bad, "currentCommunicationPoint = %s s is not finite", t_text);
        else if (!isfinite(h) || !(h > 0.0))
            snprintf(bad, sizeof bad, "communicationStepSize = %s s is not a finite number > 0 s", h_text);
        else {
            py_repr(m->t_end, end_text, sizeof end_text);
            snprintf(bad, sizeof bad, "currentCommunicationPoint = %s s is not where the previous step ended "
                     "(%s s)", t_text, end_text);
        }
        snprintf(line, sizeof line, "%s(%s, %s) is illegal: %s", function, t_text, h_text, bad);
        fail(inst, line);
        return CORE_ERROR;
    }
    /* a step the model cannot take (Discard, nothing changed) */
    bad[0] = '\0';
    count = 0.0;
    if (!first_non_finite(inst, REALS_INPUT, bad, sizeof bad)) {
        count = model_internal_steps(core_values(inst), h, &parameter);
        if (!(count <= ESO_MAX_INTERNAL_STEPS)) {
            double longest = count > 0 && isfinite(count) ? h * ESO_MAX_INTERNAL_STEPS / count : 0.0;
            char value_text[40];
            py_repr(h, h_text, sizeof h_text);
            py_repr(real_value(inst, (int)parameter), value_text, sizeof value_text);
            snprintf(bad, sizeof bad, "communication step %s s needs %.6g internal steps of %s = %s %s, more "
                     "than the %d allowed in one call; accepted: 0 < h <= %.6g s", h_text, count,
                     eso_variables[parameter].name, value_text, eso_variables[parameter].unit,
                     ESO_MAX_INTERNAL_STEPS, longest);
        }
    }
    if (!bad[0] && model_advance(model_of(inst), core_values(inst), t, h, problem, sizeof problem))
        snprintf(bad, sizeof bad, "%s", problem);
    if (bad[0]) {
        py_repr(t, t_text, sizeof t_text);
        core_log(inst, CORE_DISCARD, "%s: %s at t = %s s: %s", inst->name, function, t_text, bad);
        return CORE_DISCARD;
    }
    model_outputs(model_of(inst), core_values(inst));
    m->t_end = t + h;
    m->t_end_known = 1;
    if (first_non_finite(inst, REALS_OUTPUT, bad, sizeof bad)) {
        py_repr(t + h, end_text, sizeof end_text);
        snprintf(line, sizeof line, "at t = %s s: %s", end_text, bad);
        fail(inst, line);
        return CORE_ERROR;
    }
    return CORE_OK;
}

int core_terminate(Instance *inst, int call)
{
    if (!core_allowed(inst, call)) return CORE_ERROR;
    core_machine(inst)->state = ESO_TERMINATED;
    return CORE_OK;
}

int core_reset(Instance *inst, int call)
{
    if (!core_allowed(inst, call)) return CORE_ERROR;
    machine_reset(inst);
    return CORE_OK;
}

/* ---- FMU states: a copy of the instance's data, serialized with a header ---------------------- */
typedef struct {
    unsigned magic, format_version;
    unsigned long long size;
    char token[64];
} StateHeader;

/* an FMU state: the instance's data, owned by the registry of live states */
static void *new_state(Instance *inst)
{
    void *state = malloc(inst->data_size);
    if (state == NULL) {
        core_log(inst, CORE_ERROR, "%s: out of memory for an FMU state", inst->name);
        return NULL;
    }
    if (!registry_add(&states, state)) {
        free(state);
        core_log(inst, CORE_ERROR, "%s: more than %d FMU states alive; free some first", inst->name,
                 REGISTRY_SIZE);
        return NULL;
    }
    return state;
}

static int known_state(Instance *inst, const void *state, const char *function)
{
    if (registry_has(&states, state)) return 1;
    core_log(inst, CORE_ERROR, "%s: %s: %s is not an FMU state of this FMU that is still alive", inst->name,
             function, state ? "the pointer" : "NULL");
    return 0;
}

void *core_get_state(Instance *inst, void *reuse, const char *function)
{
    void *state;
    if (reuse != NULL) {   /* FMI: a state passed back is overwritten */
        if (!known_state(inst, reuse, function)) return NULL;
        memcpy(reuse, inst->data, inst->data_size);
        return reuse;
    }
    state = new_state(inst);
    if (state) memcpy(state, inst->data, inst->data_size);
    return state;
}

int core_set_state(Instance *inst, const void *state, const char *function)
{
    if (!known_state(inst, state, function)) return CORE_ERROR;
    memcpy(inst->data, state, inst->data_size);
    return CORE_OK;
}

int core_free_state(Instance *inst, void *state, const char *function)
{
    if (state == NULL) return CORE_OK;
    if (!registry_remove(&states, state)) {
        core_log(inst, CORE_ERROR, "%s: %s: the pointer is not an FMU state of this FMU that is still alive",
                 inst->name, function);
        return CORE_ERROR;
    }
    free(state);
    return CORE_OK;
}

size_t core_serialized_size(Instance *inst)
{
    return sizeof(StateHeader) + inst->data_size;
}

int core_serialize(Instance *inst, const void *state, unsigned char *out, size_t size, const char *function)
{
    StateHeader header;
    memset(&header, 0, sizeof header);
    header.magic = MAGIC;
    header.format_version = STATE_FORMAT_VERSION;
    header.size = inst->data_size;
    snprintf(header.token, sizeof header.token, "%s", MODEL_TOKEN);
    if (!known_state(inst, state, function)) return CORE_ERROR;
    if (out == NULL || size < core_serialized_size(inst)) {
        core_log(inst, CORE_ERROR, "%s: %s: the buffer has %u bytes, %u are needed", inst->name, function,
                 (unsigned)size, (unsigned)core_serialized_size(inst));
        return CORE_ERROR;
    }
    memcpy(out, &header, sizeof header);
    memcpy(out + sizeof header, state, inst->data_size);
    return CORE_OK;
}

void *core_deserialize(Instance *inst, const unsigned char *bytes, size_t size)
{
    StateHeader header;
    void *state;
    if (bytes == NULL || size != core_serialized_size(inst)) {
        core_log(inst, CORE_ERROR, "%s: a serialized FMU state of this FMU has %u bytes, not %u", inst->name,
                 (unsigned)core_serialized_size(inst), (unsigned)size);
        return NULL;
    }
    memcpy(&header, bytes, sizeof header);
    if (header.magic != MAGIC || header.format_version != STATE_FORMAT_VERSION || header.size != inst->data_size
        || strncmp(header.token, MODEL_TOKEN, sizeof header.token - 1) != 0) {
        core_log(inst, CORE_ERROR, "%s: the serialized FMU state is not one of this build of %s (%s)",
                 inst->name, MODEL_IDENTIFIER, MODEL_TOKEN);
        return NULL;
    }
    {   /* the machine state word must name a state we know */
        Machine m;
        memcpy(&m, bytes + sizeof header, sizeof m);
        if (m.state < 0 || m.state >= ESO_FREED) {
            core_log(inst, CORE_ERROR, "%s: the serialized FMU state is damaged", inst->name);
            return NULL;
        }
    }
    state = new_state(inst);
    if (state) memcpy(state, bytes + sizeof header, inst->data_size);
    return state;
}
