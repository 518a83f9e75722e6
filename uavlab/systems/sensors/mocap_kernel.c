/* Native kernel of one motion-capture tick (section 2.3): the operations
 * of uavlab.systems.sensors.mocap.MocapModel.step (and measure_pose) in the same
 * order, compiled with -ffp-contract=off -fno-builtin: the same bits
 * (tests/systems/sensors/test_mocap_kernel.py compares them). Loaded by
 * uavlab/systems/native.py from Mocap.
 *
 * pose (6): true x y z phi theta psi;
 * buf (7 delay, at least 6): the samples in flight, oldest first (delay 0:
 *   the output's pose, the sample held);
 * ctr (2): tick k, occluded (> 0.5); n (6): the tick's normals;
 * u (1): its uniform (read only when p_start > 0);
 * c (10): position std, rpy std, volume min (3), max (3), p_start, p_end.
 * out (7 + 7 delay + 2): the sample delivered, the next buffer, the next
 *   counters.
 */
#include <math.h>

#define SLOT 7

void mocap_step(const double *pose, const double *buf, const double *ctr,
                const double *n, const double *u, const double *c,
                double *out, int delay)
{
    int occluded = ctr[1] > 0.5, i;
    const double *newest = delay ? buf + SLOT * (delay - 1) : buf;
    double *m = delay ? out + SLOT + SLOT * (delay - 1) : out;
    double x = pose[0], y = pose[1], z = pose[2];
    double phi = pose[3], theta = pose[4], psi = pose[5];

    if (c[8] > 0.0)
        occluded = occluded ? u[0] >= c[9] : u[0] < c[8];
    /* the pose measured this tick (measure_pose) */
    if (!(!occluded && c[2] <= x && x <= c[5] && c[3] <= y && y <= c[6]
          && c[4] <= z && z <= c[7] && isfinite(phi) && isfinite(theta)
          && isfinite(psi))) {
        double hold[6];
        for (i = 0; i < 6; i++)
            hold[i] = newest[i]; /* newest and m may overlap (delay 0) */
        for (i = 0; i < 6; i++)
            m[i] = hold[i];
        m[6] = 0.0;
    } else {
        m[0] = x + c[0] * n[0];
        m[1] = y + c[0] * n[1];
        m[2] = z + c[0] * n[2];
        m[3] = phi + c[1] * n[3];
        m[4] = theta + c[1] * n[4];
        m[5] = psi + c[1] * n[5];
        m[6] = 1.0;
    }
    if (delay) {
        /* delivered: the oldest in flight; the others move up one slot */
        for (i = 0; i < SLOT; i++)
            out[i] = buf[i];
        for (i = 0; i < SLOT * (delay - 1); i++)
            out[SLOT + i] = buf[SLOT + i];
    }
    out[SLOT + SLOT * delay] = ctr[0] + 1.0;
    out[SLOT + SLOT * delay + 1] = occluded ? 1.0 : 0.0;
}
