/* DOFC (28): the C port of controller_fmu/laws/dofc.py (same operations, same order). */
#include "esocontroller.h"

double dofc_output(SampledController *c, double y, double z1, double mu, double gf, const Reference *ref,
                   int first)
{
    const Gains *g = &c->g;
    const MotorParameters *n = &c->nominal;
    const double a = g->alpha;
    (void)y; (void)first;
    c->beta_hat = g->beta;
    return (n->m / n->kf) * (ref->ddx1d + g->beta * sgn(mu) + z1 - c->zf - (a + 3.0) * gf)
           + model_compensation(ref->dx1d, n, &c->eso.friction);
}
