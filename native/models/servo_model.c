/* The motor model's parameter check and friction law: the C port of servo/model.py. */
#include <math.h>
#include <stdio.h>
#include "servo_model.h"

int motor_parameters_check(const MotorParameters *p, const char *suffix,
                           char problems[][SERVO_PROBLEM_LENGTH], int max_problems)
{
    int n = 0, i;
    char text[40];
    for (i = 0; i < SERVO_N_PARAMETERS && n < max_problems; i++) {
        const ServoParameter *par = &servo_parameters[i];
        double value = *(const double *)((const char *)p + par->offset);
        const char *bound = par->positive ? "> 0" : ">= 0";
        if (!(isfinite(value) && (par->positive ? value > 0.0 : value >= 0.0))) {
            py_repr(value, text, sizeof text);
            snprintf(problems[n++], SERVO_PROBLEM_LENGTH, "%s%s = %s %s is not accepted; a finite value %s %s is",
                     par->name, suffix, text, par->unit, bound, par->unit);
        }
    }
    return n;
}

double friction_torque(double v, const MotorParameters *p)
{
    return p->l1 * tanh(p->l2 * v) + p->l3 * (tanh(p->l4 * v) - tanh(p->l5 * v));
}
