/* The DCMotor FMU's variables mapped onto the motor: the C port of plant_fmu/interface.py
 * (check, internal_steps, create, advance, outputs). Values comes from its variable table. */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "model.h"
#include "dcmotor.h"

struct ModelState { DCMotor motor; };

static const double MOST_STEPS = 9007199254740992.0;   /* 2**53: interface.MOST_STEPS */

size_t model_state_size(void) { return sizeof(struct ModelState); }

static MotorParameters parameters(const Values *v)
{
    MotorParameters p = {.m = v->m, .kf = v->kf, .B = v->B, .l1 = v->l1, .l2 = v->l2, .l3 = v->l3,
                         .l4 = v->l4, .l5 = v->l5};
    return p;
}

static Armature armature(const Values *v)
{
    Armature a = {.L = v->L, .R = v->R, .kt = v->kt};
    return a;
}

int model_check(const Values *v, char problems[][PROBLEM_LENGTH], int max_problems)
{
    char motor_problems[SERVO_N_PARAMETERS][SERVO_PROBLEM_LENGTH], text[40];
    MotorParameters p = parameters(v);
    int n = 0, k, count = motor_parameters_check(&p, "", motor_problems, SERVO_N_PARAMETERS);
    for (k = 0; k < count && n < max_problems; k++)
        snprintf(problems[n++], PROBLEM_LENGTH, "%s", motor_problems[k]);
    if (n < max_problems && !(v->h_internal > 0.0 && isfinite(v->h_internal))) {
        py_repr(v->h_internal, text, sizeof text);
        snprintf(problems[n++], PROBLEM_LENGTH, "h_internal = %s s must be a finite step > 0 s", text);
    }
    if (v->L > 0.0) {
        const char *names[2] = {"R", "kt"}, *units[2] = {"Ohm", "N.m/A"};
        double values[2] = {v->R, v->kt};
        for (k = 0; k < 2; k++) {
            if (n < max_problems && !(values[k] > 0.0)) {
                py_repr(values[k], text, sizeof text);
                snprintf(problems[n++], PROBLEM_LENGTH, "%s = %s %s must be > 0 when L > 0 (the armature circuit)",
                         names[k], text, units[k]);
            }
        }
        if (v->R > 0.0) {
            /* RK4 diverges on the electrical pole -R/L beyond this step */
            Armature a = armature(v);
            double bound = armature_step_bound(&a), steps[2] = {v->h_internal, v->h_smooth};
            const char *step_names[2] = {"h_internal", "h_smooth"};
            char bound_text[40], L_text[40], R_text[40];
            py_repr(bound, bound_text, sizeof bound_text);
            py_repr(v->L, L_text, sizeof L_text);
            py_repr(v->R, R_text, sizeof R_text);
            for (k = 0; k < 2; k++) {
                if (n < max_problems && steps[k] > bound) {
                    py_repr(steps[k], text, sizeof text);
                    snprintf(problems[n++], PROBLEM_LENGTH,
                             "%s = %s s is beyond RK4's stability bound 2.785*L/R = %s s of the armature "
                             "circuit's pole -R/L (L = %s H, R = %s Ohm); accepted: %s <= %s s",
                             step_names[k], text, bound_text, L_text, R_text, step_names[k], bound_text);
                }
            }
        }
    }
    return n;
}

double model_internal_steps(const Values *v, double dt, unsigned *parameter_vr)
{
    /* RK4 steps at most: h_internal, plus one pass of h_smooth steps when those are in use */
    double count = dt / v->h_internal;
    if (v->h_smooth > v->h_internal)
        count += dt / v->h_smooth;
    *parameter_vr = VR_h_internal;
    return count;
}

void model_create(ModelState *m, const Values *v, double start_time)
{
    MotorParameters p = parameters(v);
    Disturbance d = {v->f_const, v->f_amp, v->f_omega, v->f_phase};
    Sensor sensor;
    (void)start_time;
    sensor_init(&sensor, v->noise_std, v->noise_seed, v->encoder_counts);
    Armature a = armature(v);
    motor_init(&m->motor, &p, &d, &sensor, v->theta0, v->omega0, v->h_internal, v->h_smooth);
    motor_set_armature(&m->motor, &a, v->i0);
}

int model_advance(ModelState *m, const Values *v, double t, double dt, char *problem, size_t size)
{
    /* dt is finite and > 0: the layer's step rule (fmu_core.c step_refusal) refuses any other first */
    if (!(dt / m->motor.h_internal <= MOST_STEPS)) {   /* interface.MOST_STEPS: (long) of it is defined */
        char text[40], h_text[40];
        py_repr(dt, text, sizeof text);
        py_repr(m->motor.h_internal, h_text, sizeof h_text);
        snprintf(problem, size, "communication step %s s is more than 2**53 internal steps of h_internal = %s s",
                 text, h_text);
        return 1;
    }
    motor_advance(&m->motor, t, dt, v->u, v->tau_ext);
    return 0;
}

void model_outputs(ModelState *m, Values *v)
{
    v->theta = m->motor.theta_meas;
    v->omega = m->motor.omega;
    v->theta_true = m->motor.theta;
    /* the next step's first k1 takes these tanh from the memo */
    v->tau_friction = friction_torque(m->motor.omega, &m->motor.p, &m->motor.friction);
    v->i = m->motor.i;
    {   /* der(i) at the state with the inputs of the last step (held in v until the next) */
        double x[3] = {m->motor.theta, m->motor.omega, m->motor.i}, dx[3];
        motor_derivatives(&m->motor, m->motor.time, x, v->u, v->tau_ext, dx);
        v->di_dt = dx[2];
    }
}

/* interface.SAVED: time, theta, omega, i, theta_meas, noise */
void model_saved_fields(ModelState *m, void *fields[])
{
    fields[0] = &m->motor.time;
    fields[1] = &m->motor.theta;
    fields[2] = &m->motor.omega;
    fields[3] = &m->motor.i;
    fields[4] = &m->motor.theta_meas;
    fields[5] = &m->motor.sensor.rng;
}

void model_mt_get(const void *generator, uint32_t words[624], int *index, int *has_gauss, double *gauss)
{
    const PyRandom *r = (const PyRandom *)generator;
    memcpy(words, r->mt, sizeof r->mt);
    *index = r->index;
    *has_gauss = r->has_gauss_next;
    *gauss = r->has_gauss_next ? r->gauss_next : 0.0;
}

void model_mt_set(void *generator, const uint32_t words[624], int index, int has_gauss, double gauss)
{
    PyRandom *r = (PyRandom *)generator;
    memcpy(r->mt, words, sizeof r->mt);
    r->index = index;
    r->has_gauss_next = has_gauss;
    r->gauss_next = has_gauss ? gauss : 0.0;
}

/* ---- Model Exchange: interface.py's me_* (the same operations in the same order) -------------
 * States theta_true [rad], omega [rad/s], i [A] (interface.STATES; with L = 0 the current stays
 * 0: di = 0); the friction law is smooth (tanh), so there are no event indicators and no events;
 * theta is the quantized theta_true without noise (the noise is Co-Simulation only:
 * model_me_check). */
void model_me_get_states(const ModelState *m, double x[])
{
    x[0] = m->motor.theta;
    x[1] = m->motor.omega;
    x[2] = m->motor.i;
}

void model_me_set_states(ModelState *m, const double x[])
{
    m->motor.theta = x[0];
    m->motor.omega = x[1];
    m->motor.i = x[2];
}

void model_me_evaluate(ModelState *m, Values *v, double t, double dx[])
{
    DCMotor *motor = &m->motor;
    const double x[3] = {motor->theta, motor->omega, motor->i};
    motor_derivatives(motor, t, x, v->u, v->tau_ext, dx);   /* the RK4 stages' right-hand side */
    motor->time = t;
    motor->theta_meas = sensor_read(&motor->sensor, motor->theta);   /* noise_std is 0 here: no draw */
    v->theta = motor->theta_meas;   /* model_outputs' values, without its second derivative call */
    v->omega = motor->omega;
    v->theta_true = motor->theta;
    v->tau_friction = friction_torque(motor->omega, &motor->p, &motor->friction);
    v->i = motor->i;
    v->alpha = dx[1];
    v->di_dt = dx[2];
}

int model_me_event(ModelState *m, Values *v, double t, double *next_event, char *problem, size_t size)
{
    (void)m; (void)v; (void)t; (void)problem; (void)size;
    *next_event = INFINITY;   /* no time events */
    return 0;
}

int model_me_check(const Values *v, char problems[][PROBLEM_LENGTH], int max_problems)
{
    char text[40];
    if (max_problems < 1 || !(v->noise_std > 0.0)) return 0;
    py_repr(v->noise_std, text, sizeof text);
    snprintf(problems[0], PROBLEM_LENGTH, "noise_std = %s rad must be 0 in Model Exchange: the sensor noise is "
             "drawn once per communication step, which Model Exchange has no equivalent of (theta is the "
             "quantized theta_true there)", text);
    return 1;
}
