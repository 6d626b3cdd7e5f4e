/*
 * native_core.h - the version-free part of the forwarding wrappers in front of pythonfmu
 * (FMI 2, native_wrapper.c) and pythonfmu3 (FMI 3, native_wrapper3.c); see NATIVE.md.
 *
 * native_core.c: libpython for native hosts, loading the original library, the registries
 * of live instances and FMU states, the host's logger (errors always, debug messages on
 * request, an Error logged by the Python side turns the call into Error), the state machine
 * of eso_tables.h (calls allowed per state, value references, may_set, doStep arguments),
 * resource locations. The per-version layers hold the FMI signatures and forward.
 * Statuses are ints: FMI 2 and FMI 3 number OK .. Fatal alike (0 .. 4).
 */
#ifndef NATIVE_CORE_H
#define NATIVE_CORE_H

#include <stddef.h>

#include "eso_tables.h"     /* generated: fmu_support/ctables.py */
#include "host_args.h"      /* native/src: the instantiation checks of every C layer */
#include "saved_layout.h"   /* native/src: the serialized FMU state */

#define EXPORT __attribute__((visibility("default")))

enum { CORE_OK, CORE_WARNING, CORE_DISCARD, CORE_ERROR, CORE_FATAL, CORE_PENDING };

typedef struct Instance Instance;

/* the layer's way of passing one message to the host's logger */
typedef void (*core_emit_fn)(Instance *w, int status, const char *category, const char *message);

/* The handle the host gets. */
struct Instance {
    unsigned magic;
    void *inner;                    /* pythonfmu(3)'s instance */
    int state;                      /* ESO_INSTANTIATED ... */
    char fatal_in[48];              /* the call that returned Fatal */
    core_emit_fn emit;
    void *host_logger;              /* the host's logger and environment, copied */
    void *host_env;
    void *layer;                    /* the layer's data (freed with the instance) */
    int logging_on;                 /* the host's debug logging setting ... */
    size_t n_categories;            /* ... and categories (0: all) */
    char **categories;
    int logged_error;               /* the Python side logged Error/Fatal during this call */
    double start_time;              /* s */
    double t_end;                   /* s, where the last step ended (start_time before) */
    int last_step;                  /* the status the last doStep returned (OK before any) */
    int t_end_known;                /* t_end is set (setup, a step, a restored state): doStep must start there */
    char *name;
    struct Instance *next;          /* the registry of live instances */
};

/* An FMU state: the original's and the state machine's; live ones are in a registry too. */
typedef struct SavedState {
    unsigned magic;
    void *inner;
    int state;
    double start_time, t_end;
    int t_end_known;
    Instance *owner;                /* freed with it if the host did not free it */
    struct SavedState *next;
} SavedState;

/* a serialized FMU state is the layout of fmu_support/saved_state.py, written by the Python
   side; its header is checked here first (native/src/saved_layout.h) */

/* ---- loading (the core's constructor runs first) ------------------------------------------ */
extern char core_load_error[2048];     /* why the original cannot run; empty when fine */
extern char core_load_warning[2048];   /* to log at each instantiation */
void *core_symbol(const char *name);   /* a function of the original, or NULL */

/* ---- instances ---------------------------------------------------------------------------- */
Instance *core_new(const char *name, core_emit_fn emit, void *logger, void *env, int logging_on);
void core_register(Instance *w);
Instance *core_find(void *c, const char *fn);     /* a live instance, or NULL (line on stderr) */
Instance *core_by_inner(void *inner);
/* unregister, take the FMU states the host did not free (returned as a list), so the layer can
   free them and the original instance; then core_delete */
SavedState *core_unregister(Instance *w);
void core_delete(Instance *w);
extern __thread Instance *core_calling;   /* the instance whose call is forwarded right now */

/* ---- messages ----------------------------------------------------------------------------- */
void core_say(Instance *w, int status, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
void core_inner_message(Instance *w, int status, const char *category, const char *message);
int core_set_logging(Instance *w, int on, size_t n, const char *const categories[], const char *fn);
const char *core_category(int status);
const char *core_shortest(char buf[32], double x);

/* ---- the state machine -------------------------------------------------------------------- */
int core_allowed(Instance *w, int call);          /* 1, or 0 after logging the refusal */
int core_finish(Instance *w, int call, int status);
int core_check_refs(Instance *w, const char *fn, const unsigned vr[], size_t n, const void *values,
                    int type, int writing);
int core_no_variables(Instance *w, const char *fn, const char *type, const unsigned vr[], size_t n);
int core_step_refused(Instance *w, const char *fn, double t, double h);
int core_experiment_refused(Instance *w, const char *fn, double start, int stop_defined, double stop);
int core_missing(Instance *w, const char *fn);

/* ---- FMU states --------------------------------------------------------------------------- */
SavedState *core_saved(Instance *w, const char *fn, void *s);
void core_keep_state(SavedState *st);
void core_drop_state(SavedState *st);
void core_fill_state(SavedState *st, Instance *w, void *inner, int state);
/* the header of a serialized state, checked before the original sees the bytes: 1, or 0 after the line */
int core_state_header(Instance *w, const char *fn, const void *bytes, size_t n, SavedStateHeader *h);
/* the state machine's fields of a serialized state (state word, flags, times) are this layer's,
   which may know more than the Python side (a call this layer refused, FMI 3's start time) */
void core_patch_machine(const SavedState *st, unsigned char *b, size_t n);
/* 1 after the line if `bytes` (a deserialized state serialized again) is the Python side's refusal */
int core_python_refusal(Instance *w, const char *fn, const char *bytes, size_t n);

/* ---- instantiation ------------------------------------------------------------------------ */
int core_check_name(Instance *w, const char *fn, const char *name);   /* 1 ok, else logged */
char *core_resources_folder(const char *location, char **why);

#endif
