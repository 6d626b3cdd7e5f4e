/* The Trajectory FMU's variables mapped onto the trajectories: the C port of
 * trajectory_fmu/interface.py (check, internal_steps, create, advance, outputs). */
#include <math.h>
#include <stdio.h>
#include "model.h"
#include "trajectory.h"

struct ModelState {
    TrajectorySettings settings;
    double t;     /* s, the time the outputs belong to */
};

size_t model_state_size(void) { return sizeof(struct ModelState); }

int model_check(const Values *v, char problems[][PROBLEM_LENGTH], int max_problems)
{
    char text[40];
    int n = 0;
    if (max_problems < 1) return 0;
    if (v->shape == SHAPE_POINT_TO_POINT && !(v->duration > 0.0)) {
        py_repr(v->duration, text, sizeof text);
        snprintf(problems[n++], PROBLEM_LENGTH, "duration = %s s must be > 0 s", text);
    }
    return n;
}

double model_internal_steps(const Values *v, double dt, unsigned *parameter_vr)
{
    (void)v; (void)dt;
    *parameter_vr = 0;
    return 1.0;   /* the outputs are analytic in t: one evaluation per step */
}

void model_create(ModelState *m, const Values *v, double start_time)
{
    TrajectorySettings s = {v->shape, v->amplitude, v->omega, v->x_start, v->x_end, v->t_start, v->duration};
    m->settings = s;
    m->t = start_time;
}

int model_advance(ModelState *m, const Values *v, double t, double dt, char *problem, size_t size)
{
    (void)v; (void)problem; (void)size;
    /* dt is finite and > 0: the layer's step rule (fmu_core.c step_refusal) refuses any other first */
    m->t = t + dt;
    return 0;
}

void model_outputs(ModelState *m, Values *v)
{
    double out[3];
    trajectory_at(&m->settings, m->t, out);
    v->x1d = out[0];
    v->dx1d = out[1];
    v->ddx1d = out[2];
}

/* interface.SAVED: t */
void model_saved_fields(ModelState *m, void *fields[])
{
    fields[0] = &m->t;
}

/* ---- Model Exchange: interface.py's me_*: no states, no events; the outputs are functions of
 * the time the host sets ---------------------------------------------------------------------- */
void model_me_get_states(const ModelState *m, double x[]) { (void)m; (void)x; }
void model_me_set_states(ModelState *m, const double x[]) { (void)m; (void)x; }

void model_me_evaluate(ModelState *m, Values *v, double t, double dx[])
{
    (void)dx;
    m->t = t;
    model_outputs(m, v);
}

int model_me_event(ModelState *m, Values *v, double t, double *next_event, char *problem, size_t size)
{
    (void)m; (void)v; (void)t; (void)problem; (void)size;
    *next_event = INFINITY;
    return 0;
}

int model_me_check(const Values *v, char problems[][PROBLEM_LENGTH], int max_problems)
{
    (void)v; (void)problems; (void)max_problems;
    return 0;
}
