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
#include "host_args.h"
#if defined(_MSC_VER)
#include <windows.h>
#endif

#define MAGIC 0x45534f53u                  /* "ESOS" */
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

/* what exitInitializationMode refuses; a restored FMU state is checked without its inputs
 * (inputs 0): a host may have set a non-finite input before saving it */
static int parameter_problems(Instance *inst, char problems[][PROBLEM_LENGTH], int inputs)
{
    char bad[PROBLEM_LENGTH];
    const Values *v = core_values(inst);
    int n = model_check(v, problems, MAX_PROBLEMS - 3), k, c;   /* each names its unit */
    static const int causalities[2] = {REALS_PARAMETER, REALS_INPUT};
    for (c = 0; c < (inputs ? 2 : 1); c++) {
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
    if (parameter_problems(inst, problems, 1) == 0) {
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
int core_setup(Instance *inst, int call, double start_time, int stop_defined, double stop_time)
{
    Machine *m = core_machine(inst);
    char start_text[40], stop_text[40];
    if (!core_allowed(inst, call)) return CORE_ERROR;
    if (host_experiment_refused(start_time, stop_defined, stop_time)) {
        py_repr(start_time, start_text, sizeof start_text);
        py_repr(stop_time, stop_text, sizeof stop_text);
        core_log(inst, CORE_ERROR, ESO_FMT_EXPERIMENT_REFUSED, inst->name, eso_calls[call].name, start_text,
                 stop_text);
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
    n = parameter_problems(inst, problems, 1);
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

/* ---- FMU states: copies of the instance's data ------------------------------------------------ */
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
    core_log(inst, CORE_ERROR, ESO_FMT_STATE_UNKNOWN, inst->name, function, state ? "the pointer" : "NULL",
             HOST_STATE_GETTER, HOST_STATE_DESERIALIZER);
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
        core_log(inst, CORE_ERROR, ESO_FMT_STATE_UNKNOWN, inst->name, function, "the pointer", HOST_STATE_GETTER,
                 HOST_STATE_DESERIALIZER);
        return CORE_ERROR;
    }
    free(state);
    return CORE_OK;
}

/* ---- serialized FMU states: the layout of fmu_support/saved_state.py (saved_layout.h) ------ */
static size_t values_bytes(void)
{
    size_t n = 0;
    int i;
    for (i = 0; i < ESO_N_VARIABLES; i++)
        if (model_value_offsets[i] != NO_FIELD) n += eso_variables[i].type == ESO_REAL ? 8 : 4;
    return n;
}

static size_t model_bytes(void)
{
    size_t n = 0;
    int k;
    for (k = 0; k < MODEL_N_SAVED; k++) n += model_saved_kinds[k] == SAVED_F64 ? 8 : SAVED_MT_WORDS * 4 + 16;
    return n;
}

size_t core_serialized_size(Instance *inst)
{
    (void)inst;
    return SAVED_HEADER_SIZE + values_bytes() + model_bytes();
}

/* the instance data `data` (Machine, Values, ModelState) as layout bytes */
static void encode_state(Instance *inst, const unsigned char *data, unsigned char *out)
{
    Instance view = *inst;
    const Machine *m;
    unsigned char *p = out + SAVED_HEADER_SIZE;
    size_t total = core_serialized_size(inst);
    int i, k;
    view.data = (unsigned char *)data;
    m = core_machine(&view);
    memset(out, 0, total);
    memcpy(out, SAVED_MAGIC, 8);
    saved_put_u32(out + 8, SAVED_LAYOUT_VERSION);
    saved_put_u32(out + 12, (uint32_t)total);
    memcpy(out + 20, ESO_MODEL_NAME, strlen(ESO_MODEL_NAME) < 32 ? strlen(ESO_MODEL_NAME) : 32);
    saved_put_u32(out + 52, MODEL_STATE_SCHEMA);
    saved_put_u32(out + 56, ESO_FMI_VERSION);
    saved_put_u32(out + 60, (uint32_t)m->state);
    saved_put_u32(out + 64, (m->t_end_known ? SAVED_FLAG_T_END : 0u) | (m->has_model ? SAVED_FLAG_MODEL : 0u));
    saved_put_f64(out + 68, m->start_time);
    saved_put_f64(out + 76, m->t_end_known ? m->t_end : 0.0);
    for (i = 0; i < ESO_N_VARIABLES; i++) {
        const char *field = (const char *)core_values(&view) + model_value_offsets[i];
        if (model_value_offsets[i] == NO_FIELD) continue;
        if (eso_variables[i].type == ESO_REAL) { saved_put_f64(p, *(const double *)field); p += 8; }
        else { saved_put_u32(p, (uint32_t)*(const int *)field); p += 4; }
    }
    if (m->has_model) {
        void *fields[MODEL_N_SAVED + 1];
        model_saved_fields(model_of(&view), fields);
        for (k = 0; k < MODEL_N_SAVED; k++) {
            if (model_saved_kinds[k] == SAVED_F64) { saved_put_f64(p, *(const double *)fields[k]); p += 8; continue; }
#if MODEL_HAS_MT
            {
                uint32_t words[SAVED_MT_WORDS];
                int index, has_gauss, w;
                double gauss;
                model_mt_get(fields[k], words, &index, &has_gauss, &gauss);
                for (w = 0; w < SAVED_MT_WORDS; w++) saved_put_u32(p + 4 * w, words[w]);
                p += 4 * SAVED_MT_WORDS;
                saved_put_u32(p, (uint32_t)index);
                saved_put_u32(p + 4, (uint32_t)has_gauss);
                saved_put_f64(p + 8, gauss);
                p += 16;
            }
#endif
        }
    }
    saved_put_u32(out + 16, saved_crc32(out + SAVED_CRC_FROM, total - SAVED_CRC_FROM));
}

int core_serialize(Instance *inst, const void *state, unsigned char *out, size_t size, const char *function)
{
    if (!known_state(inst, state, function)) return CORE_ERROR;
    if (out == NULL || size < core_serialized_size(inst)) {
        core_log(inst, CORE_ERROR, ESO_FMT_BUFFER_TOO_SMALL, inst->name, function, out ? size : (size_t)0,
                 core_serialized_size(inst));
        return CORE_ERROR;
    }
    encode_state(inst, (const unsigned char *)state, out);
    return CORE_OK;
}

/* every field of `bytes` checked, in the order of saved_state.decode, into the new instance
 * data `data` (zeroed, data_size bytes): 1, or 0 with the reason in why */
static int decode_state(Instance *inst, const unsigned char *bytes, size_t size, unsigned char *data,
                        char *why, size_t why_size)
{
    SavedStateHeader h;
    Instance view = *inst;
    Machine *m;
    const unsigned char *p = bytes + SAVED_HEADER_SIZE, *fields_at;
    int i, k, built, steps;
    char text[40];
    if (!saved_check_header(bytes, size, core_serialized_size(inst), MODEL_STATE_SCHEMA, ESO_MODEL_NAME,
                            ESO_FMI_VERSION, &h, why, why_size))
        return 0;
    view.data = data;
    m = core_machine(&view);
    m->state = h.state;
    m->t_end_known = (h.flags & SAVED_FLAG_T_END) != 0;
    m->has_model = built = (h.flags & SAVED_FLAG_MODEL) != 0;
    m->start_time = h.start_time;
    m->t_end = m->t_end_known ? h.t_end : 0.0;
    steps = h.state == ESO_STEP || h.state == ESO_TERMINATED;
    for (i = 0; i < ESO_N_VARIABLES; i++) {
        char *field = (char *)core_values(&view) + model_value_offsets[i];
        if (model_value_offsets[i] == NO_FIELD) continue;
        if (eso_variables[i].type == ESO_REAL) { *(double *)field = saved_get_f64(p); p += 8; continue; }
        *(int *)field = (int)(int32_t)saved_get_u32(p);
        p += 4;
        if (eso_variables[i].type == ESO_BOOLEAN && *(int *)field != 0 && *(int *)field != 1) {
            snprintf(why, why_size, "Boolean %s = %d: 0 or 1 is accepted", eso_variables[i].name, *(int *)field);
            return 0;
        }
    }
    fields_at = p;
    for (k = 0; k < MODEL_N_SAVED; k++) {   /* checked here, written after the model is made */
        if (model_saved_kinds[k] == SAVED_F64) {
            double x = saved_get_f64(p);
            p += 8;
            if (built && steps && !isfinite(x)) {
                py_repr(x, text, sizeof text);
                snprintf(why, why_size, "model field %s = %s is not finite", model_saved_names[k], text);
                return 0;
            }
        } else {
            uint32_t any = 0;
            int w, index = (int)(int32_t)saved_get_u32(p + 4 * SAVED_MT_WORDS);
            int has_gauss = (int)(int32_t)saved_get_u32(p + 4 * SAVED_MT_WORDS + 4);
            double gauss = saved_get_f64(p + 4 * SAVED_MT_WORDS + 8);
            for (w = 0; w < SAVED_MT_WORDS; w++) any |= saved_get_u32(p + 4 * w);
            p += 4 * SAVED_MT_WORDS + 16;
            if (index < 0 || index > SAVED_MT_WORDS || (has_gauss != 0 && has_gauss != 1) || !isfinite(gauss)
                || (built && any == 0)) {
                py_repr(gauss, text, sizeof text);
                snprintf(why, why_size, "model field %s: generator index %d (0..%d), has_gauss %d (0/1), "
                         "gauss_next %s (finite) or all-zero words", model_saved_names[k], index, SAVED_MT_WORDS,
                         has_gauss, text);
                return 0;
            }
        }
    }
    if (!built) {
        const unsigned char *q;
        for (q = fields_at; q < bytes + size; q++)
            if (*q) { snprintf(why, why_size, "model fields are set although the model is not built"); return 0; }
        return 1;
    }
    if (steps) {   /* the restored parameters, checked as exitInitializationMode checks them */
        char problems[MAX_PROBLEMS][PROBLEM_LENGTH];
        int n = parameter_problems(&view, problems, 0);
        if (n > 0) {
            size_t pos = (size_t)snprintf(why, why_size, "its parameters are refused: ");
            for (k = 0; k < n && pos < why_size; k++)
                pos += (size_t)snprintf(why + pos, why_size - pos, "%s%s", k ? "; " : "", problems[k]);
            return 0;
        }
    }
    model_create(model_of(&view), core_values(&view), m->start_time);   /* the model's own copies */
    {
        void *fields[MODEL_N_SAVED + 1];
        model_saved_fields(model_of(&view), fields);
        p = fields_at;
        for (k = 0; k < MODEL_N_SAVED; k++) {
            if (model_saved_kinds[k] == SAVED_F64) { *(double *)fields[k] = saved_get_f64(p); p += 8; continue; }
#if MODEL_HAS_MT
            {
                uint32_t words[SAVED_MT_WORDS];
                int w;
                for (w = 0; w < SAVED_MT_WORDS; w++) words[w] = saved_get_u32(p + 4 * w);
                model_mt_set(fields[k], words, (int)(int32_t)saved_get_u32(p + 4 * SAVED_MT_WORDS),
                             (int)(int32_t)saved_get_u32(p + 4 * SAVED_MT_WORDS + 4),
                             saved_get_f64(p + 4 * SAVED_MT_WORDS + 8));
            }
#endif
            p += 4 * SAVED_MT_WORDS + 16;
        }
    }
    return 1;
}

void *core_deserialize(Instance *inst, const unsigned char *bytes, size_t size, const char *function)
{
    char why[1024];
    unsigned char *data = (unsigned char *)calloc(1, inst->data_size);
    void *state;
    if (data == NULL) {
        core_log(inst, CORE_ERROR, "%s: out of memory for an FMU state", inst->name);
        return NULL;
    }
    if (!decode_state(inst, bytes, size, data, why, sizeof why)) {
        core_log(inst, CORE_ERROR, ESO_FMT_STATE_REFUSED, inst->name, function, why);
        free(data);
        return NULL;
    }
    state = new_state(inst);
    if (state) memcpy(state, data, inst->data_size);
    free(data);
    return state;
}
