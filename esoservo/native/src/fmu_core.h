/* The part of our FMI layers that does not depend on the FMI version: instances, the state
 * machine of fmu_support/rules.py (from the generated eso_tables.h), variable access by
 * value reference, initialization and stepping over the model, FMU states. fmi2.c and
 * fmi3.c map the FMI functions onto this. */
#ifndef ESOSERVO_FMU_CORE_H
#define ESOSERVO_FMU_CORE_H
#include <stdarg.h>
#include <stddef.h>
#include "model.h"

enum { CORE_OK = 0, CORE_WARNING = 1, CORE_DISCARD = 2, CORE_ERROR = 3, CORE_FATAL = 4 };

typedef struct Instance Instance;
typedef void (*EmitLog)(Instance *inst, int status, const char *category, const char *message);

/* the part of an instance an FMU state holds (memcpy'd): machine, values, physics */
typedef struct {
    int state;                 /* ESO_INSTANTIATED ... */
    int has_model;
    int t_end_known;
    double start_time, t_end;  /* s */
    char problem[512];         /* why the instance is in state error */
} Machine;

struct Instance {
    unsigned magic;
    char *name;
    int logging_on;
    int last_step;             /* the status the last doStep returned (OK before any) */
    EmitLog emit;
    void *host[4];             /* the version's callbacks and environment */
    unsigned char *data;       /* Machine, Values, ModelState: the FMU state */
    size_t data_size;
};

INTERNAL Instance *core_instantiate(const char *name, EmitLog emit, void *const host[4], int logging_on);
INTERNAL int core_live(const void *inst);    /* a pointer core_instantiate gave and not yet freed */
INTERNAL void core_free(Instance *inst);
INTERNAL Machine *core_machine(Instance *inst);
INTERNAL Values *core_values(Instance *inst);

INTERNAL void core_log(Instance *inst, int status, const char *format, ...);
INTERNAL char *core_format(const char *format, va_list args);   /* malloc'd, or NULL */
INTERNAL int core_allowed(Instance *inst, int call);     /* logs the refusal */

INTERNAL int core_get(Instance *inst, int call, int type, const unsigned *vrs, size_t n,
                      double *reals, int *ints);
INTERNAL int core_set(Instance *inst, int call, int type, const unsigned *vrs, size_t n,
                      const double *reals, const int *ints);
INTERNAL int core_setup(Instance *inst, int call, double start_time, int stop_defined, double stop_time);
INTERNAL int core_enter_initialization(Instance *inst, int call);
INTERNAL int core_exit_initialization(Instance *inst, int call);
INTERNAL int core_do_step(Instance *inst, int call, double t, double h);
INTERNAL int core_terminate(Instance *inst, int call);
INTERNAL int core_reset(Instance *inst, int call);

/* FMU states live in a registry: a freed or foreign pointer is refused (logged), never read */
INTERNAL void *core_get_state(Instance *inst, void *reuse, const char *function);   /* NULL: refused */
INTERNAL int core_set_state(Instance *inst, const void *state, const char *function);
INTERNAL int core_free_state(Instance *inst, void *state, const char *function);
INTERNAL size_t core_serialized_size(Instance *inst);
INTERNAL int core_serialize(Instance *inst, const void *state, unsigned char *out, size_t size,
                            const char *function);
INTERNAL void *core_deserialize(Instance *inst, const unsigned char *bytes, size_t size,
                                const char *function);  /* logs why not */

#endif
