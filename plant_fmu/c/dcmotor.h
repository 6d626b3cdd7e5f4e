/* DC motor with Coulomb + Stribeck friction: the C port of plant_fmu/motor.py,
 * which stays the specification (same operations in the same order). No FMI here. */
#ifndef ESOSERVO_DCMOTOR_H
#define ESOSERVO_DCMOTOR_H
#include <stdint.h>
#include "servo_model.h"

typedef struct {
    double f_const, f_amp, f_omega, f_phase;   /* N.m, N.m, rad/s, rad */
} Disturbance;

/* CPython's random.Random: MT19937 with its seeding and gauss() (Box-Muller with a cached pair) */
typedef struct {
    uint32_t mt[624];
    int index;
    int has_gauss_next;
    double gauss_next;
} PyRandom;

typedef struct {
    double noise_std;         /* rad, 0 = off */
    int32_t noise_seed;
    int32_t counts_per_rev;   /* 0 = off */
    PyRandom rng;
} Sensor;

/* f(t) at the time seen last (by bits): the end of one RK4 step is often the start of the next */
typedef struct { uint64_t t; double value; } DisturbanceMemo;

typedef struct {
    MotorParameters p;
    Disturbance disturbance;
    Sensor sensor;
    double h_internal, h_smooth;   /* s */
    double time, theta, omega, theta_meas;   /* s, rad, rad/s, rad */
    /* made again from the above whenever they change: values of pure functions only, so
       results are the same with or without them (not part of a saved state) */
    FrictionMemo friction;         /* the friction's tanh at the velocity seen last */
    DisturbanceMemo f_memo;
} DCMotor;

INTERNAL double disturbance_at(const Disturbance *d, double t);
INTERNAL void sensor_init(Sensor *s, double noise_std, int32_t seed, int32_t counts_per_rev);
INTERNAL double sensor_read(Sensor *s, double theta);
INTERNAL void motor_init(DCMotor *motor, const MotorParameters *p, const Disturbance *d,
                         const Sensor *sensor, double theta0, double omega0,
                         double h_internal, double h_smooth);
INTERNAL void motor_advance(DCMotor *motor, double t, double dt, double u, double tau_ext);
/* how many internal steps advance() takes for dt at most (to refuse huge steps up front) */
INTERNAL double motor_internal_steps(const DCMotor *motor, double dt);

INTERNAL void py_random_seed(PyRandom *r, uint32_t abs_seed);
INTERNAL double py_random_random(PyRandom *r);
INTERNAL double py_random_gauss(PyRandom *r, double mu, double sigma);

#endif
