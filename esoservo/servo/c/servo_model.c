/* The motor model's parameter check and friction law: the C port of servo/model.py. */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "servo_model.h"

int motor_parameters_check(const MotorParameters *p, const char *suffix,
                           char problems[][SERVO_PROBLEM_LENGTH], int max_problems)
{
    int n = 0, i;
    char text[40];
    for (i = 0; i < SERVO_N_PARAMETERS && n < max_problems; i++) {
        const ServoParameter *par = &servo_parameters[i];
        double value = *(const double *)((const char *)p + par->offset);
        const char *why = NULL;
        if (!isfinite(value))
            why = "is not finite";
        else if (par->positive && !(value > 0.0))
            why = "must be > 0";
        else if (!(value >= 0.0))
            why = "must be >= 0";
        if (why) {
            py_repr(value, text, sizeof text);
            snprintf(problems[n++], SERVO_PROBLEM_LENGTH, "%s%s = %s %s %s", par->name, suffix, text,
                     par->unit, why);
        }
    }
    return n;
}

double memo_tanh(TanhMemo *m, double x)
{
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);   /* by bits: -0.0 is not +0.0, a NaN is itself */
    if (bits != m->x) {
        m->x = bits;
        m->value = tanh(x);
    }
    return m->value;
}

double friction_torque(double v, const MotorParameters *p, FrictionMemo *memo)
{
    return p->l1 * memo_tanh(&memo->coulomb, p->l2 * v)
           + p->l3 * (memo_tanh(&memo->stribeck_fast, p->l4 * v) - memo_tanh(&memo->stribeck_slow, p->l5 * v));
}
