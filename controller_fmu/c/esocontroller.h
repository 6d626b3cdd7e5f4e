/* The sampled controllers of Deng et al. 2015 (OFCESO, DOFC, PID) and the extended
 * state observer: the C port of controller_fmu/laws.py and eso.py, which stay the
 * specification (same operations in the same order). No FMI here. */
#ifndef ESOSERVO_ESOCONTROLLER_H
#define ESOSERVO_ESOCONTROLLER_H
#include "servo_model.h"

enum { LAW_PID = 0, LAW_DOFC = 1, LAW_OFCESO = 2 };   /* the FMU parameter `law` */

typedef struct {
    double w0;                   /* rad/s */
    MotorParameters nominal;
    double Ts;                   /* s */
    double xh1, xh2, xh3;        /* rad, rad/s, rad/s2 */
    /* the nominal friction's tanh at the velocity seen last: OFCESO's compensation at xh2
       and the next sample's phi(xh2) share them (values of a pure function: the results
       are the same without it) */
    FrictionMemo friction;
} ExtendedStateObserver;

typedef struct {
    double alpha, gamma, w0, beta_hat0, beta, kp, ki, kd, Tf;
    double beta_leakage, beta_dead_zone;   /* 1/s, rad: 0 = off, the paper's law */
} Gains;

typedef struct {
    double x1d, dx1d, ddx1d;     /* rad, rad/s, rad/s2 */
} Reference;

typedef struct {
    int law;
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

#endif
