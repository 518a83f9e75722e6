/* Native kernel of one gusty-wind tick (Fig. 3-3): the operations of
 * uavlab.systems.plants.wind.GustyWindModel.step in the same order, compiled with
 * -ffp-contract=off -fno-builtin: the same bits
 * (tests/systems/plants/test_wind_kernel.py compares them). Loaded by
 * uavlab/systems/native.py from GustyWind.
 *
 * s (8): turbulence (3), gust start t0, duration, peak (x, y), tick k;
 * u (4): the tick's uniforms; n (3): its normals;
 * c: dt, p_gust, shortest and longest gust, gust_amplitude, mean (3),
 *   vertical_scale, max_force, Gauss-Markov a and s.
 * out: force (3), the next s (8).
 */
#include <math.h>
#ifndef M_PI
#define M_PI 3.14159265358979323846 /* the double math.pi */
#endif

void wind_step(const double *s, const double *u, const double *n,
               const double *c, double *out)
{
    double t = s[7] * c[0];
    double tx = s[0], ty = s[1], tz = s[2], t0 = s[3], dur = s[4];
    double gx = s[5], gy = s[6], fx, fy, fz, norm;

    if (!(t0 >= 0 && t < t0 + dur) && u[0] < c[1]) {
        double amp, ang;
        t0 = t;
        dur = c[2] + (c[3] - c[2]) * u[1];
        amp = c[4] * (0.5 + 0.5 * u[2]);
        ang = 2.0 * M_PI * u[3];
        gx = amp * cos(ang);
        gy = amp * sin(ang);
    }
    fx = c[5] + tx;
    fy = c[6] + ty;
    fz = c[7] + tz * c[8];
    if (t0 >= 0 && t < t0 + dur) {
        double shape = 0.5 * (1.0 - cos(2.0 * M_PI * (t - t0) / dur));
        fx += gx * shape;
        fy += gy * shape;
    }
    norm = sqrt(fx * fx + fy * fy + fz * fz);
    if (norm > c[9]) {
        double k = c[9] / norm;
        fx = fx * k;
        fy = fy * k;
        fz = fz * k;
    }
    out[0] = fx;
    out[1] = fy;
    out[2] = fz;
    out[3] = c[10] * tx + c[11] * n[0];
    out[4] = c[10] * ty + c[11] * n[1];
    out[5] = c[10] * tz + c[11] * n[2];
    out[6] = t0;
    out[7] = dur;
    out[8] = gx;
    out[9] = gy;
    out[10] = s[7] + 1.0;
}
