/* LADRC (Gao 2003): the C port of controller_fmu/laws/ladrc.py (same operations, same order):
 * the linear extended state observer in the observer's states xh1..xh3, and the PD law on its
 * estimates. */
#include "esocontroller.h"

void ladrc_observe(SampledController *c)
{
    ExtendedStateObserver *eso = &c->eso;
    const Gains *g = &c->g;
    const double Ts = c->Ts, w0 = g->w0;
    double e = c->y - eso->xh1;
    double d1 = eso->xh2 + 3.0 * w0 * e;
    double d2 = eso->xh3 + g->b0 * c->u + 3.0 * w0 * w0 * e;
    double d3 = w0 * w0 * w0 * e;
    eso->xh1 += Ts * d1;
    eso->xh2 += Ts * d2;
    eso->xh3 += Ts * d3;
}

double ladrc_output(SampledController *c, double y, double z1, double mu, double gf, const Reference *ref,
                    int first)
{
    const Gains *g = &c->g;
    const ExtendedStateObserver *eso = &c->eso;
    double kp = g->wc * g->wc, kd = 2.0 * g->wc;
    (void)y; (void)z1; (void)mu; (void)gf; (void)first;
    c->beta_hat = 0.0;
    return (kp * (ref->x1d - eso->xh1) + kd * (ref->dx1d - eso->xh2) + ref->ddx1d - eso->xh3) / g->b0;
}
