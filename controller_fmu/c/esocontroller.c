/* Extended state observer (eqs. 5-6, forward Euler at Ts) and the sampled controller every law
 * runs in: the C port of controller_fmu/eso.py and laws/sampled.py, laws/law.py. Every
 * expression keeps the Python's operation order. */
#include <math.h>
#include <string.h>
#include "esocontroller.h"

/* ---- eso.py ---------------------------------------------------------------------------- */
/* eso.py's phi: (B/m)*v + (l1/m)*S(v) + (l3/m)*P(v) [rad/s2], the nominal model's loss */
static double phi(double v, const MotorParameters *n, FrictionMemo *memo)
{
    return (n->B * v + friction_torque(v, n, memo)) / n->m;
}

void eso_update(ExtendedStateObserver *eso, double y, double u)
{
    const double w0 = eso->w0;
    const MotorParameters *n = &eso->nominal;
    double e = y - eso->xh1;
    double d1 = eso->xh2 + 3.0 * w0 * e;
    double d2 = (n->kf / n->m) * u - phi(eso->xh2, n, &eso->friction) + eso->xh3 + 3.0 * w0 * w0 * e;
    double d3 = w0 * w0 * w0 * e;
    eso->xh1 += eso->Ts * d1;
    eso->xh2 += eso->Ts * d2;
    eso->xh3 += eso->Ts * d3;
}

/* ---- laws/law.py ----------------------------------------------------------------------- */
double sgn(double x)
{
    return (double)((x > 0.0) - (x < 0.0));
}

double model_compensation(double v, const MotorParameters *n, FrictionMemo *memo)
{
    return (n->B * v + friction_torque(v, n, memo)) / n->kf;
}

/* ---- laws/sampled.py ------------------------------------------------------------------- */
#include "controller_dispatch.h"   /* law_output, law_observe: generated from laws.LAWS */

void controller_init(SampledController *c, int law, const Gains *g, const MotorParameters *nominal,
                     double Ts, int saturate, double u_min, double u_max)
{
    c->law = law;
    c->g = *g;
    c->nominal = *nominal;
    c->Ts = Ts;
    c->saturate = saturate;
    c->u_min = u_min;
    c->u_max = u_max;
    c->eso.w0 = g->w0;
    c->eso.nominal = *nominal;
    c->eso.Ts = Ts;
    c->eso.xh1 = c->eso.xh2 = c->eso.xh3 = 0.0;
    memset(&c->eso.friction, 0, sizeof c->eso.friction);   /* valid: tanh(+0.0) = +0.0 */
    c->zf = c->p = 0.0;
    c->abs_mu0 = c->int_abs_mu = 0.0;
    c->integral = c->derivative = 0.0;
    c->y = c->z1 = c->mu = c->g_filter = 0.0;
    c->beta_hat = g->beta_hat0;
    c->u = 0.0;
}

static double output(SampledController *c, double y, double z1, const Reference *ref, int first)
{
    const double a = c->g.alpha;
    double gf = c->p - (a + 1.0) * z1;
    double mu = z1 + c->zf;
    double u = law_output(c, y, z1, mu, gf, ref, first);
    if (c->saturate) {   /* Python's min(max(u, lo), hi) */
        u = c->u_min > u ? c->u_min : u;
        u = c->u_max < u ? c->u_max : u;
    }
    c->y = y;
    c->z1 = z1;
    c->mu = mu;
    c->g_filter = gf;
    c->u = u;
    return u;
}

double controller_start(SampledController *c, double y, const Reference *ref)
{
    const double a = c->g.alpha;
    double z1 = ref->x1d - y;
    c->p = (a + 1.0) * z1;          /* so that g(0) = 0 */
    c->zf = 0.0;
    c->abs_mu0 = fabs(z1 + c->zf);
    c->int_abs_mu = 0.0;
    c->integral = 0.0;
    c->derivative = 0.0;
    return output(c, y, z1, ref, 1);
}

double controller_sample(SampledController *c, double y, const Reference *ref)
{
    const double Ts = c->Ts, a = c->g.alpha;
    double z1_prev = c->z1, zf_prev = c->zf, p_prev = c->p;
    law_observe(c);
    c->zf = zf_prev + Ts * (-zf_prev + c->g_filter);
    c->p = p_prev + Ts * (-(a + 2.0) * p_prev + ((a + 1.0) * (a + 2.0) - a) * z1_prev - zf_prev);
    return output(c, y, ref->x1d - y, ref, 0);
}
