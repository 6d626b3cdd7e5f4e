/* Test-only entry points over the physics C files, called from tests/test_native_physics.py
 * through ctypes with plain arrays, to compare them step by step with the Python modules. */
#include <stdio.h>
#include <string.h>
#include "dcmotor.h"
#include "esocontroller.h"
#include "trajectory.h"

#define PROBE __attribute__((visibility("default")))

PROBE size_t probe_motor_size(void) { return sizeof(DCMotor); }
PROBE size_t probe_controller_size(void) { return sizeof(SampledController); }

static MotorParameters parameters(const double *p)
{
    MotorParameters m = {.m = p[0], .kf = p[1], .B = p[2], .l1 = p[3], .l2 = p[4], .l3 = p[5],
                         .l4 = p[6], .l5 = p[7]};
    return m;
}

PROBE void probe_motor_init(DCMotor *motor, const double *p, const double *d, double noise_std,
                            int seed, int counts, double theta0, double omega0, double h_internal,
                            double h_smooth)
{
    MotorParameters mp = parameters(p);
    Disturbance dist = {d[0], d[1], d[2], d[3]};
    Sensor sensor;
    sensor_init(&sensor, noise_std, seed, counts);
    motor_init(motor, &mp, &dist, &sensor, theta0, omega0, h_internal, h_smooth);
}

/* the outputs as the FMU's model_outputs makes them: the friction through the motor's memo,
 * whose tanh the next step's first RK4 stage takes */
PROBE void probe_motor_read(DCMotor *motor, double *out)
{
    out[0] = motor->theta_meas;
    out[1] = motor->omega;
    out[2] = motor->theta;
    out[3] = friction_torque(motor->omega, &motor->p, &motor->friction);
}

/* tanh through a memo, for a sequence of arguments: out[k] = memo_tanh(x[k]) */
PROBE void probe_memo_tanh(const double *x, int n, double *out)
{
    TanhMemo memo;
    int k;
    memset(&memo, 0, sizeof memo);
    for (k = 0; k < n; k++) out[k] = memo_tanh(&memo, x[k]);
}

PROBE void probe_motor_advance(DCMotor *motor, double t, double dt, double u, double tau_ext,
                               double *out)
{
    motor_advance(motor, t, dt, u, tau_ext);
    probe_motor_read(motor, out);
}

PROBE void probe_controller_init(SampledController *c, int law, const double *g, const double *n,
                                 double Ts, int saturate, double u_min, double u_max)
{
    Gains gains;   /* g: laws.Gains' fields in order, which the generated table lists */
    MotorParameters nominal = parameters(n);
    int k;
    for (k = 0; k < N_GAINS; k++)
        *(double *)((char *)&gains + law_gains[k].offset) = g[k];
    controller_init(c, law, &gains, &nominal, Ts, saturate, u_min, u_max);
}

static void controller_state(const SampledController *c, double *out)
{
    out[0] = c->u; out[1] = c->eso.xh1; out[2] = c->eso.xh2; out[3] = c->eso.xh3;
    out[4] = c->beta_hat; out[5] = c->z1; out[6] = c->mu;
}

PROBE void probe_controller_start(SampledController *c, double y, const double *ref, double *out)
{
    Reference r = {ref[0], ref[1], ref[2]};
    controller_start(c, y, &r);
    controller_state(c, out);
}

PROBE void probe_controller_sample(SampledController *c, double y, const double *ref, double *out)
{
    Reference r = {ref[0], ref[1], ref[2]};
    controller_sample(c, y, &r);
    controller_state(c, out);
}

PROBE void probe_trajectory(int shape, const double *s, double t, double *out)
{
    TrajectorySettings settings = {shape, s[0], s[1], s[2], s[3], s[4], s[5]};
    trajectory_at(&settings, t, out);
}

PROBE void probe_gauss(int seed, int n, double *out)
{
    PyRandom r;
    int i;
    py_random_seed(&r, seed < 0 ? (uint32_t)0 - (uint32_t)seed : (uint32_t)seed);
    for (i = 0; i < n; i++)
        out[i] = py_random_gauss(&r, 0.0, 1.0);
}

PROBE void probe_repr(double x, char *out, size_t size) { py_repr(x, out, size); }

PROBE int probe_motor_check(const double *p, const char *suffix, char *out, size_t size)
{
    char problems[SERVO_N_PARAMETERS][SERVO_PROBLEM_LENGTH];
    MotorParameters mp = parameters(p);
    int n = motor_parameters_check(&mp, suffix, problems, SERVO_N_PARAMETERS), i;
    size_t pos = 0;
    out[0] = '\0';
    for (i = 0; i < n && pos < size; i++)
        pos += (size_t)snprintf(out + pos, size - pos, "%s%s", i ? "\n" : "", problems[i]);
    return n;
}
