/* The motor model's parameters and friction law, shared by the plant and the controller:
 * the C port of servo/model.py. MotorParameters and the parameter table (names, units,
 * which must be > 0) are generated from esoservo.servo.model.PARAMETERS (servo_parameters.h). */
#ifndef ESOSERVO_SERVO_MODEL_H
#define ESOSERVO_SERVO_MODEL_H
#include "pyfloat.h"
#include "servo_parameters.h"

#define SERVO_PROBLEM_LENGTH 160

/* MotorParameters.check(suffix): one line per refused value; returns the count */
INTERNAL int motor_parameters_check(const MotorParameters *p, const char *suffix,
                                    char problems[][SERVO_PROBLEM_LENGTH], int max_problems);
/* Ff(v) in N.m at velocity v [rad/s] */
INTERNAL double friction_torque(double v, const MotorParameters *p);

#endif
