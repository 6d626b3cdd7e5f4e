/* PID on e = z1: the C port of controller_fmu/laws/pid.py (same operations, same order). */
#include "esocontroller.h"

double pid_output(SampledController *c, double y, double z1, double mu, double gf, const Reference *ref,
                  int first)
{
    const Gains *g = &c->g;
    const double Ts = c->Ts;
    (void)y; (void)mu; (void)gf; (void)ref;
    c->beta_hat = 0.0;
    c->integral += Ts * z1;
    if (!first) {
        double difference = (z1 - c->z1) / Ts;
        /* first-order filter, backward Euler; Tf = 0 gives the plain difference */
        c->derivative = (g->Tf * c->derivative + Ts * difference) / (g->Tf + Ts);
    }
    return g->kp * z1 + g->ki * c->integral + g->kd * c->derivative;
}
