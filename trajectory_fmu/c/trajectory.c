/* Reference trajectories: the C port of trajectory_fmu/trajectory.py. `x ** n` is
 * py_pow (CPython's float power), so that results agree to the last bit. */
#include <math.h>
#include "trajectory.h"

static void paper(double t, double out[3])
{
    double s = sin(t), c = cos(t);
    double a = atan(s);
    double da = c / (1.0 + s * s);
    double dda = -s * (3.0 - s * s) / py_pow(1.0 + s * s, 2.0);
    double e = exp(-0.01 * py_pow(t, 3.0));
    double w = 1.0 - e;                       /* the smooth start-up window */
    double dw = 0.03 * t * t * e;
    double ddw = (0.06 * t - 0.0009 * py_pow(t, 4.0)) * e;
    out[0] = a * w;
    out[1] = da * w + a * dw;
    out[2] = dda * w + 2.0 * da * dw + a * ddw;
}

static void sine(double t, double amplitude, double omega, double out[3])
{
    double s = sin(omega * t), c = cos(omega * t);
    out[0] = amplitude * s;
    out[1] = amplitude * omega * c;
    out[2] = -amplitude * omega * omega * s;
}

static void point_to_point(double t, double x_start, double x_end, double t_start,
                           double duration, double out[3])
{
    double r, h, s, ds, dds;
    if (t <= t_start) {
        out[0] = x_start; out[1] = 0.0; out[2] = 0.0;
        return;
    }
    if (t >= t_start + duration) {
        out[0] = x_end; out[1] = 0.0; out[2] = 0.0;
        return;
    }
    r = (t - t_start) / duration;
    h = x_end - x_start;
    s = py_pow(r, 3.0) * (10.0 - 15.0 * r + 6.0 * r * r);
    ds = 30.0 * r * r * py_pow(1.0 - r, 2.0) / duration;
    dds = 60.0 * r * (1.0 - r) * (1.0 - 2.0 * r) / py_pow(duration, 2.0);
    out[0] = x_start + h * s;
    out[1] = h * ds;
    out[2] = h * dds;
}

void trajectory_at(const TrajectorySettings *s, double t, double out[3])
{
    if (s->shape == SHAPE_PAPER)
        paper(t, out);
    else if (s->shape == SHAPE_SINE)
        sine(t, s->amplitude, s->omega, out);
    else
        point_to_point(t, s->x_start, s->x_end, s->t_start, s->duration, out);
}
