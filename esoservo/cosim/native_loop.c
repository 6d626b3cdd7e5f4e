/* The master's macro-step loop (esoservo/cosim/master.py, plan.py), in C.

   It calls the FMUs' FMI functions through the pointers of the libraries the master
   loaded (fmpy), on the master's own ctypes arrays, and records rows into the master's
   numpy buffer; it returns to Python after the ticks it was given, when the recorder's
   block is full, or at the first failing call. Everything else (initialization, the
   guard, sinks, progress, signals and their interpolation, errors) stays in Python.

   Arithmetic is the Python loop's, operation for operation, compiled without fused
   multiply-add or fast-math, so the results are bit for bit those of
   tests/loop_oracle.py: t = t0 + k*h; an input = output * factor + offset. */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

/* element types of the ctypes arrays (loop.py: _TYPE_CODES) */
enum { T_F64, T_F32, T_I8, T_U8, T_I16, T_U16, T_I32, T_U32, T_I64, T_U64, T_BOOL };

typedef int (*rw2_fn)(void *, const unsigned *, size_t, void *);
typedef int (*rw3_fn)(void *, const unsigned *, size_t, void *, size_t);
typedef int (*step2_fn)(void *, double, double, int);
typedef int (*step3_fn)(void *, double, double, bool, bool *, bool *, bool *, double *);

typedef struct {            /* fmiXGet<T> / fmiXSet<T> on fixed value references */
    void *fn;
    void *instance;
    const unsigned *vrs;
    size_t n;
    void *values;
    int32_t fmi3;
    int32_t pad;
} Call;

typedef struct {            /* dst[di] = src[si] (* factor + offset when scaled) */
    void *dst;
    void *src;
    int64_t di, si;
    double factor, offset;
    int32_t dtype, stype;
    int32_t scaled, pad;
} Copy;

enum { STEP_NONE, STEP_FMI2, STEP_FMI3, STEP_SIGNAL };

typedef struct {
    int64_t m;              /* steps at ticks k % m == 0 ... */
    double hm;              /* ... over m * step_size seconds */
    Copy *copies; int64_t n_copies;
    Call *setters; int64_t n_setters;
    Call *getters; int64_t n_getters;
    int32_t step_kind, pad;
    void *step_fn;
    void *instance;
    void *step_outputs[4];  /* FMI 3 doStep's outputs: the Instance's own (fmu.py) */
    /* a signal table: its published values (n_columns doubles) at tick k are
       table[(k - table_tick0) * n_columns ...], filled by Python for each chunk */
    double *table; int64_t table_tick0; int64_t n_columns; double *published;
} Entry;

typedef struct {            /* a recorder.Recorder, the part the loop fills (the recorded
                               rows; the rows of every step for the sinks that want them) */
    double *data;
    int64_t columns;
    int64_t fill, flushed, block_rows, rows, last_tick, next_tick;
    int64_t record_every, n_steps;
    double start_time, step_size, stop_time;
    void **src; int64_t *src_index; int32_t *src_type;   /* columns 1.. */
} Recorder;

typedef struct {            /* where the loop stopped */
    int64_t tick;           /* ticks done: the next one to run */
    int64_t entry;          /* the failing entry, */
    int32_t what;           /* 0 a setter, 1 the step, 2 a getter (FAILED), */
    int32_t call;           /* which setter / getter, */
    int32_t status;         /* its status (5: FMI 3 asked to terminate) */
    int32_t pad;
} Stop;

enum { DONE = 0, BLOCK_FULL = 1, FAILED = 2 };

static inline double as_double(const void *a, int64_t i, int32_t t) {
    switch (t) {
    case T_F64: return ((const double *)a)[i];
    case T_F32: return (double)((const float *)a)[i];
    case T_I8: return (double)((const int8_t *)a)[i];
    case T_U8: return (double)((const uint8_t *)a)[i];
    case T_I16: return (double)((const int16_t *)a)[i];
    case T_U16: return (double)((const uint16_t *)a)[i];
    case T_I32: return (double)((const int32_t *)a)[i];
    case T_U32: return (double)((const uint32_t *)a)[i];
    case T_I64: return (double)((const int64_t *)a)[i];
    case T_U64: return (double)((const uint64_t *)a)[i];
    default: return ((const bool *)a)[i] ? 1.0 : 0.0;
    }
}

static inline uint64_t as_bits(const void *a, int64_t i, int32_t t) {
    switch (t) {          /* an integer, as ctypes wraps it on assignment */
    case T_I8: return (uint64_t)(int64_t)((const int8_t *)a)[i];
    case T_U8: return ((const uint8_t *)a)[i];
    case T_I16: return (uint64_t)(int64_t)((const int16_t *)a)[i];
    case T_U16: return ((const uint16_t *)a)[i];
    case T_I32: return (uint64_t)(int64_t)((const int32_t *)a)[i];
    case T_U32: return ((const uint32_t *)a)[i];
    case T_I64: return (uint64_t)((const int64_t *)a)[i];
    case T_U64: return ((const uint64_t *)a)[i];
    default: return ((const bool *)a)[i] ? 1u : 0u;
    }
}

static inline void copy_value(const Copy *c) {
    if (c->dtype == T_F64 || c->dtype == T_F32) {
        double x = as_double(c->src, c->si, c->stype);
        if (c->scaled)
            x = x * c->factor + c->offset;
        if (c->dtype == T_F64)
            ((double *)c->dst)[c->di] = x;
        else
            ((float *)c->dst)[c->di] = (float)x;
        return;
    }
    uint64_t v = as_bits(c->src, c->si, c->stype);
    switch (c->dtype) {
    case T_I8: ((int8_t *)c->dst)[c->di] = (int8_t)v; break;
    case T_U8: ((uint8_t *)c->dst)[c->di] = (uint8_t)v; break;
    case T_I16: ((int16_t *)c->dst)[c->di] = (int16_t)v; break;
    case T_U16: ((uint16_t *)c->dst)[c->di] = (uint16_t)v; break;
    case T_I32: ((int32_t *)c->dst)[c->di] = (int32_t)v; break;
    case T_U32: ((uint32_t *)c->dst)[c->di] = (uint32_t)v; break;
    case T_I64: ((int64_t *)c->dst)[c->di] = (int64_t)v; break;
    case T_U64: ((uint64_t *)c->dst)[c->di] = v; break;
    default: ((bool *)c->dst)[c->di] = v != 0; break;
    }
}

static inline int call(const Call *c) {
    if (c->fmi3)
        return ((rw3_fn)c->fn)(c->instance, c->vrs, c->n, c->values, c->n);
    return ((rw2_fn)c->fn)(c->instance, c->vrs, c->n, c->values);
}

static void take(Recorder *r, int64_t k) {
    double *row = r->data + r->fill * r->columns;
    row[0] = k != r->n_steps ? r->start_time + (double)k * r->step_size : r->stop_time;
    for (int64_t j = 1; j < r->columns; j++)
        row[j] = as_double(r->src[j - 1], r->src_index[j - 1], r->src_type[j - 1]);
    r->fill++;
    r->rows++;
    r->last_tick = k;
    int64_t following = k + r->record_every - k % r->record_every;
    r->next_tick = following < r->n_steps ? following : (k < r->n_steps ? r->n_steps : -1);
}

__attribute__((visibility("default")))
int esoservo_macro_steps(Entry *entries, int64_t n_entries, double t0, double h,
                         int64_t k0, int64_t k1, Recorder *recs, int64_t n_recs,
                         Stop *stop) {
    for (int64_t k = k0; k < k1; k++) {
        double t = t0 + (double)k * h;
        int64_t k_next = k + 1;
        for (int64_t e = 0; e < n_entries; e++) {
            Entry *en = &entries[e];
            int st;
            if (en->m == 1 || k % en->m == 0) {
                for (int64_t i = 0; i < en->n_copies; i++)
                    copy_value(&en->copies[i]);
                for (int64_t i = 0; i < en->n_setters; i++) {
                    st = call(&en->setters[i]);
                    if (st > 1) {
                        *stop = (Stop){k, e, 0, (int32_t)i, st, 0};
                        return FAILED;
                    }
                }
                switch (en->step_kind) {
                case STEP_FMI2:
                    st = ((step2_fn)en->step_fn)(en->instance, t, en->hm, 1);
                    break;
                case STEP_FMI3: {
                    bool *term = en->step_outputs[1];
                    st = ((step3_fn)en->step_fn)(en->instance, t, en->hm, true,
                                                 en->step_outputs[0], term,
                                                 en->step_outputs[2], en->step_outputs[3]);
                    if (st <= 1 && *term)
                        st = 5;   /* the FMU asked to terminate: Instance.stepper's 5 */
                    break;
                }
                default:
                    st = 0;
                }
                if (st > 1) {
                    *stop = (Stop){k, e, 1, 0, st, 0};
                    return FAILED;
                }
            }
            if (en->m == 1 || k_next % en->m == 0) {
                if (en->table != NULL) {
                    const double *row = en->table + (k_next - en->table_tick0) * en->n_columns;
                    for (int64_t j = 0; j < en->n_columns; j++)
                        en->published[j] = row[j];
                }
                for (int64_t i = 0; i < en->n_getters; i++) {
                    st = call(&en->getters[i]);
                    if (st > 1) {
                        *stop = (Stop){k, e, 2, (int32_t)i, st, 0};
                        return FAILED;
                    }
                }
            }
        }
        bool full = false;
        for (int64_t i = 0; i < n_recs; i++) {
            Recorder *rec = &recs[i];
            if (k_next == rec->next_tick) {
                take(rec, k_next);
                full = full || rec->fill - rec->flushed == rec->block_rows;
            }
        }
        if (full) {
            stop->tick = k_next;
            return BLOCK_FULL;
        }
    }
    stop->tick = k1;
    return DONE;
}
