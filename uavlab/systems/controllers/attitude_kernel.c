/* Native kernel of the embedded attitude/altitude PD (ch. 2.1): the
 * operations of uavlab.systems.controllers.attitude.attitude_altitude_pd (and
 * math.remainder, Python's conditional expressions) in the same order,
 * compiled with -ffp-contract=off -fno-builtin: the same bits
 * (tests/systems/controllers/test_attitude_kernel.py compares them).
 * Loaded by uavlab/systems/native.py from AttitudeAltitudeController.
 *
 * g: k_p_att, k_d_att, k_p_psi, k_d_psi, k_p_z, k_d_z,
 *   max_tilt_compensation, max_thrust_to_weight, mass, gravity.
 */
#include <math.h>
#ifndef M_PI
#define M_PI 3.14159265358979323846 /* the double math.pi */
#endif

/* (T, tau_phi, tau_theta, tau_psi) into out (4); 0 (out untouched) when
 * the state (12) or the set-point (5) holds a NaN. */
int attitude_pd(const double *x, const double *sp, const double *g,
                double *out)
{
    double comp, thrust, t_max, mass = g[8], gravity = g[9];
    int i;

    for (i = 0; i < 12; i++)
        if (isnan(x[i]))
            return 0;
    for (i = 0; i < 5; i++)
        if (isnan(sp[i]))
            return 0;
    out[1] = g[0] * (sp[0] - x[3]) - g[1] * x[9];
    out[2] = g[0] * (sp[1] - x[4]) - g[1] * x[10];
    out[3] = g[2] * remainder(sp[2] - x[5], 2.0 * M_PI) - g[3] * x[11];
    comp = cos(x[3]) * cos(x[4]);
    comp = comp > 1.0 / g[6] ? 1.0 / comp : g[6];
    thrust = mass * (gravity - g[4] * (x[2] - sp[3]) - g[5] * (x[8] - sp[4]))
             * comp;
    t_max = g[7] * mass * gravity;
    out[0] = thrust < 0.0 ? 0.0 : (thrust > t_max ? t_max : thrust);
    return 1;
}
