/* Native kernel of the PD position law (5.13)-(5.15): the operations of
 * uavlab.systems.controllers.pd.pd_position_command (and wrap_angle, Python's
 * float %) in the same order, compiled with -ffp-contract=off
 * -fno-builtin: the same bits (the tests compare them). Loaded by
 * uavlab/systems/native.py from uavlab/systems/controllers/pd.py (PDPositionController).
 *
 * Gains g: k_px, k_py, k_dx, k_dy, k_pz, k_dz, k_ppsi, k_dpsi, psi_d,
 *   gravity, max_tilt.
 */
#include <math.h>
#ifndef M_PI
#define M_PI 3.14159265358979323846 /* the double math.pi */
#endif

/* Python's float a % b (CPython's float_rem). */
static double py_mod(double a, double b)
{
    double mod = fmod(a, b);
    if (mod) {
        if ((b < 0) != (mod < 0)) mod += b;
    } else {
        mod = copysign(0.0, b);
    }
    return mod;
}

/* The PD command into out (4); 0 (out untouched) on a NaN input. */
int pd_command(const double *state, const double *reference,
               const double *g, double *out)
{
    int i;
    double x, y, z, psi, xd, yd, zd, psid, ux, uy, t_over_m, c, s;
    double phi_d, theta_d, lim, zdot_d, wrapped, psidot_d;
    for (i = 0; i < 12; i++) if (isnan(state[i])) return 0;
    for (i = 0; i < 9; i++) if (isnan(reference[i])) return 0;
    x = state[0]; y = state[1]; z = state[2]; psi = state[5];
    xd = state[6]; yd = state[7]; zd = state[8]; psid = state[11];
    ux = reference[6] - g[0] * (x - reference[0]) - g[2] * (xd - reference[3]);
    uy = reference[7] - g[1] * (y - reference[1]) - g[3] * (yd - reference[4]);
    t_over_m = g[9] + reference[8];
    if (t_over_m < 0.5 * g[9]) t_over_m = 0.5 * g[9];
    c = cos(psi); s = sin(psi);
    phi_d = (s * ux - c * uy) / t_over_m;
    theta_d = (c * ux + s * uy) / t_over_m;
    lim = g[10];
    phi_d = phi_d < -lim ? -lim : (phi_d > lim ? lim : phi_d);
    theta_d = theta_d < -lim ? -lim : (theta_d > lim ? lim : theta_d);
    zdot_d = reference[5] - g[4] * (z - reference[2])
             - g[5] * (zd - reference[5]);
    wrapped = py_mod(psi - g[8] + M_PI, 2.0 * M_PI) - M_PI;
    psidot_d = -g[6] * wrapped - g[7] * psid;
    out[0] = phi_d; out[1] = theta_d; out[2] = zdot_d; out[3] = psidot_d;
    return 1;
}
