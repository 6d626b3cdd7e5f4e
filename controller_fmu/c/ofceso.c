/* OFCESO (18)-(21): the C port of controller_fmu/laws/ofceso.py (same operations, same order). */
#include <math.h>
#include "esocontroller.h"

/* ofceso.py's adaptation_increment: the sample's increment of the integral in (21), with the
 * optional dead zone and leakage (both 0: the paper's trapezoid rule, bit for bit) */
static double adaptation_increment(const SampledController *c, double mu)
{
    const Gains *g = &c->g;
    const double Ts = c->Ts;
    double before = fabs(c->mu), now = fabs(mu), increment;
    if (g->beta_dead_zone > 0.0) {   /* Python's max(x - d, 0.0) */
        before = before - g->beta_dead_zone;
        before = 0.0 > before ? 0.0 : before;
        now = now - g->beta_dead_zone;
        now = 0.0 > now ? 0.0 : now;
    }
    increment = 0.5 * Ts * (before + now);      /* trapezoid rule */
    if (g->beta_leakage > 0.0 && g->gamma > 0.0)
        increment -= Ts * (g->beta_leakage / g->gamma) * (c->beta_hat - g->beta_hat0);
    return increment;
}

double ofceso_output(SampledController *c, double y, double z1, double mu, double gf, const Reference *ref,
                     int first)
{
    const Gains *g = &c->g;
    const MotorParameters *n = &c->nominal;
    const double a = g->alpha;
    double xh2;
    (void)y;
    if (!first)
        c->int_abs_mu += adaptation_increment(c, mu);
    c->beta_hat = g->beta_hat0 + g->gamma * (fabs(mu) - c->abs_mu0) + g->gamma * c->int_abs_mu;
    xh2 = c->eso.xh2;
    return (n->m / n->kf) * (ref->ddx1d - c->eso.xh3 + c->beta_hat * sgn(mu) + z1 - c->zf
                             - (a + 3.0) * gf) + model_compensation(xh2, n, &c->eso.friction);
}
