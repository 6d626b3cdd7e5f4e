/* The motor model's parameters and friction law, shared by the plant and the controller:
 * the C port of servo/model.py. MotorParameters and the parameter table (names, units,
 * which must be > 0) are generated from esoservo.servo.model.PARAMETERS (servo_parameters.h). */
#ifndef ESOSERVO_SERVO_MODEL_H
#define ESOSERVO_SERVO_MODEL_H
#include <stdint.h>
#include "pyfloat.h"
#include "servo_parameters.h"

#define SERVO_PROBLEM_LENGTH 160

/* MotorParameters.check(suffix): one line per refused value; returns the count */
INTERNAL int motor_parameters_check(const MotorParameters *p, const char *suffix,
                                    char problems[][SERVO_PROBLEM_LENGTH], int max_problems);
/* tanh of the argument seen last: tanh is a pure function, so an argument met again (the
 * same bits) needs no second call, and the result is the call's to the last bit. All zero
 * is a valid memo: tanh(+0.0) = +0.0. */
typedef struct { uint64_t x; double value; } TanhMemo;
typedef struct { TanhMemo coulomb, stribeck_fast, stribeck_slow; } FrictionMemo;   /* l2, l4, l5 */
INTERNAL double memo_tanh(TanhMemo *m, double x);

/* Ff(v) in N.m at velocity v [rad/s], its three tanh through `memo`: a velocity met again
 * costs no tanh */
INTERNAL double friction_torque(double v, const MotorParameters *p, FrictionMemo *memo);

#endif
