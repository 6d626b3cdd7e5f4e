/* Reference trajectories with analytic derivatives: the C port of
 * trajectory_fmu/trajectory.py (same operations in the same order). No FMI here. */
#ifndef ESOSERVO_TRAJECTORY_H
#define ESOSERVO_TRAJECTORY_H
#include "pyfloat.h"

enum { SHAPE_PAPER = 0, SHAPE_SINE = 1, SHAPE_POINT_TO_POINT = 2 };   /* the FMU parameter `shape` */

typedef struct {
    int shape;
    double amplitude, omega;                        /* rad, rad/s */
    double x_start, x_end, t_start, duration;       /* rad, rad, s, s */
} TrajectorySettings;

/* x1d [rad], dx1d [rad/s], ddx1d [rad/s2] at t [s] */
INTERNAL void trajectory_at(const TrajectorySettings *s, double t, double out[3]);

#endif
