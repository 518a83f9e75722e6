/* Native kernel of the sliding-mode tick (4.4)-(4.21): the operations of
 * uavlab.systems.controllers.sliding_mode.sliding_mode_step (twisting_control,
 * super_twisting_control, desired_attitude, sat_sign, Python's min/max and
 * math.remainder) in the same order, compiled with -ffp-contract=off
 * -fno-builtin: the same bits (tests/systems/controllers/
 * test_sliding_mode_kernel.py compares them). Loaded by uavlab/systems/native.py
 * from SlidingModeController.
 *
 * Parameters p: law (0 twisting, 1 super-twisting), vertical external
 *   (0/1), mass, gravity, dt, integral_limit, max_tilt, max_thrust, yaw_d,
 *   ardrone_vz_time_constant, yaw_rate_gain (0-10); twisting k1 (11-13),
 *   k2 (14-16), r1, r2, epsilon (17-19); super-twisting k1 (20-22),
 *   c (23-25), lam, alpha, k_s, epsilon (26-29).
 * opt: yaw_reference (2), angle_offset (2), read where flags bit 0 / bit 1.
 * out: int(e) and v (6), then attitude_command (4), attitude_setpoint (5),
 *   ardrone_command (4), virtual_control (3).
 */
#include <math.h>
#ifndef M_PI
#define M_PI 3.14159265358979323846 /* the double math.pi */
#endif

/* Python's max(a, b) and min(a, b): the first unless the second is
 * strictly greater (smaller). */
static double py_max(double a, double b) { return b > a ? b : a; }
static double py_min(double a, double b) { return b < a ? b : a; }

static double sat_sign(double s, double epsilon)
{
    double v = s / epsilon;
    return v > 1.0 ? 1.0 : (v < -1.0 ? -1.0 : v);
}

/* 0 (out untouched) on a non-finite error; else 1. */
int smc_step(const double *x, const double *ref, const double *internal,
             const double *opt, const double *p, double *out, int flags)
{
    double e[3], e_dot[3], u[3], v[3], e_int[3], v_dot[3];
    double mass = p[2], gravity = p[3], dt = p[4], lim = p[5];
    double psi_d, psi_d_dot, psi_extract, t_d, phi, theta;
    int i;

    for (i = 0; i < 3; i++) {
        e[i] = x[i] - ref[i];
        e_dot[i] = x[6 + i] - ref[3 + i];
    }
    /* Python: math.isfinite(sum(e) + sum(e_dot)) */
    if (!isfinite((((0.0 + e[0]) + e[1]) + e[2])
                  + (((0.0 + e_dot[0]) + e_dot[1]) + e_dot[2])))
        return 0;
    if (p[1] != 0.0)
        e[2] = e_dot[2] = 0.0;
    for (i = 0; i < 3; i++) {
        e_int[i] = internal[i];
        v[i] = internal[3 + i];
    }
    if (p[0] == 0.0) { /* twisting_control */
        double r1 = p[17], r2 = p[18], eps = p[19];
        for (i = 0; i < 3; i++) {
            double k1 = p[11 + i], k2 = p[14 + i];
            double sigma = e[i] + k1 * e_int[i];
            double sigma_dot = e_dot[i] + k1 * e[i];
            double a = (ref[6 + i] - k1 * e_dot[i]
                        - r1 * sat_sign(sigma, eps)
                        - r2 * sat_sign(sigma_dot, eps)
                        - k2 * sigma_dot);
            u[i] = mass * (a + (i == 2 ? gravity : 0.0));
        }
    } else { /* super_twisting_control, then v += dt v_dot */
        double lam = p[26], alpha = p[27], k_s = p[28], eps = p[29];
        for (i = 0; i < 3; i++) {
            double k1 = p[20 + i], c = p[23 + i];
            double sigma = e[i] + k1 * e_int[i];
            double sigma_dot = e_dot[i] + k1 * e[i];
            double s = sigma_dot + c * sigma;
            double sg = sat_sign(s, eps);
            double a = (ref[6 + i] - k1 * e_dot[i] - c * sigma_dot
                        - lam * sqrt(fabs(s)) * sg - k_s * s + v[i]);
            u[i] = mass * (a + (i == 2 ? gravity : 0.0));
            v_dot[i] = -alpha * sg;
        }
        for (i = 0; i < 3; i++)
            v[i] = v[i] + dt * v_dot[i];
    }
    for (i = 0; i < 3; i++) {
        out[i] = py_min(lim, py_max(-lim, e_int[i] + dt * e[i]));
        out[3 + i] = v[i];
    }
    psi_d = p[8];
    psi_d_dot = 0.0;
    psi_extract = p[8];
    if ((flags & 1) && isfinite(opt[0]) && isfinite(opt[1])) {
        psi_d = opt[0];
        psi_d_dot = opt[1];
        psi_extract = isfinite(x[5]) ? x[5] : psi_d;
    }
    { /* desired_attitude(u, psi_extract, max_tilt, max_thrust) */
        double ux = u[0], uy = u[1], uz = u[2];
        double max_tilt = p[6], max_thrust = p[7];
        t_d = sqrt(ux * ux + uy * uy + uz * uz);
        if (t_d < 1e-9) {
            t_d = phi = theta = 0.0;
        } else {
            double rx = ux / t_d, ry = uy / t_d;
            double sp = sin(psi_extract), cp = cos(psi_extract), arg;
            phi = asin(py_max(-1.0, py_min(1.0, rx * sp - ry * cp)));
            arg = (rx * cp + ry * sp) / py_max(cos(phi), 1e-9);
            theta = asin(py_max(-1.0, py_min(1.0, arg)));
            if (uz <= 0.0) {
                t_d = phi = theta = 0.0;
            } else {
                phi = py_max(-max_tilt, py_min(max_tilt, phi));
                theta = py_max(-max_tilt, py_min(max_tilt, theta));
                t_d = py_min(t_d, max_thrust);
            }
        }
    }
    if (flags & 2) {
        phi += opt[2];
        theta += opt[3];
    }
    out[6] = t_d;
    out[7] = phi;
    out[8] = theta;
    out[9] = psi_d;
    out[10] = phi;
    out[11] = theta;
    out[12] = psi_d;
    out[13] = ref[2];
    out[14] = ref[5];
    out[15] = phi;
    out[16] = theta;
    out[17] = x[8] + p[9] * (u[2] / mass - gravity); /* zdot_d */
    out[18] = psi_d_dot - p[10] * remainder(x[5] - psi_d, 2.0 * M_PI);
    out[19] = u[0];
    out[20] = u[1];
    out[21] = u[2];
    return 1;
}
