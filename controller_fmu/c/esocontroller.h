/* The sampled controller (the states every law shares: the extended state observer, the
 * filters, the held sample) and its laws: the C port of controller_fmu/eso.py and laws/, which
 * stay the specification (same operations in the same order). The law enum, Gains, the gain
 * table and each law's entry points are generated from laws.LAWS (controller_laws.h); each law's
 * output is in its own file, <key>.c. No FMI here. */
#ifndef ESOSERVO_ESOCONTROLLER_H
#define ESOSERVO_ESOCONTROLLER_H
#include "servo_model.h"
#include "controller_laws.h"

typedef struct {
    double w0;                   /* rad/s */
    MotorParameters nominal;
    double Ts;                   /* s */
    double xh1, xh2, xh3;        /* rad, rad/s, rad/s2 */
    /* the nominal friction's tanh at the velocity seen last: the compensation at xh2 and the
       next sample's phi(xh2) share them (values of a pure function: the results are the same
       without it) */
    FrictionMemo friction;
} ExtendedStateObserver;

typedef struct Reference {
    double x1d, dx1d, ddx1d;     /* rad, rad/s, rad/s2 */
} Reference;

typedef struct SampledController {
    int law;                     /* an index of laws.LAWS: LAW_<NAME> */
    Gains g;
    MotorParameters nominal;
    double Ts;
    int saturate;
    double u_min, u_max;         /* V */
    ExtendedStateObserver eso;
    double zf, p, abs_mu0, int_abs_mu, integral, derivative;
    double y, z1, mu, g_filter, beta_hat, u;
} SampledController;

INTERNAL void eso_update(ExtendedStateObserver *eso, double y, double u);
INTERNAL void controller_init(SampledController *c, int law, const Gains *g,
                              const MotorParameters *nominal, double Ts,
                              int saturate, double u_min, double u_max);
INTERNAL double controller_start(SampledController *c, double y, const Reference *ref);
INTERNAL double controller_sample(SampledController *c, double y, const Reference *ref);

/* laws/law.py's helpers, for the laws' files */
INTERNAL double sgn(double x);
INTERNAL double model_compensation(double v, const MotorParameters *n, FrictionMemo *memo);

#endif
