/* Native kernels of the quadrotor rigid body (1.3)-(1.6), its RK4 step, the
 * AR.Drone autopilot and command period (uavlab/systems/plants/quadrotor.py,
 * uavlab/systems/plants/ardrone.py).
 *
 * The same operations in the same order as the plain-float Python
 * references, compiled with -ffp-contract=off -fno-builtin (no fused
 * multiply-add, no sincos merging): the same bits (the tests compare them
 * on random inputs). Loaded by uavlab/systems/native.py from QuadrotorPlant
 * (quadrotor.py: derivatives, rk4) and ArDrone (ardrone.py: ardrone_step,
 * ardrone_thrust_torque).
 *
 * Body parameters p: mass, ixx, iyy, izz, gravity, ground (0/1),
 *   ground_time_constant, ground_penalty_frequency.
 * thrust_torque tt: T, tau_phi, tau_theta, tau_psi (body).
 * Scalars come last (uavlab.systems.native.bind fixes the array arguments).
 * AR.Drone parameters a: euler_angle_max, control_vz_max, control_yaw,
 *   altitude_max, kp_phi, kp_theta, kd_phi, kd_theta, k_r, k_vz,
 *   thrust_max, mass, gravity, h, substeps.
 */
#include <math.h>

void derivatives(const double *s, const double *tt, const double *fe,
                 const double *te, const double *p, double *d, int penalty)
{
    double m = p[0], ixx = p[1], iyy = p[2], izz = p[3];
    double z = s[2], phi = s[3], theta = s[4], psi = s[5];
    double xd = s[6], yd = s[7], zd = s[8];
    double phid = s[9], thetad = s[10], psid = s[11];
    double cphi = cos(phi), sphi = sin(phi);
    double cth = cos(theta), sth = sin(theta);
    double cpsi = cos(psi), spsi = sin(psi);

    double t_m = tt[0] / m;
    double xdd = t_m * (cpsi * sth * cphi + spsi * sphi) + fe[0] / m;
    double ydd = t_m * (spsi * sth * cphi - cpsi * sphi) + fe[1] / m;
    double zdd = t_m * (cth * cphi) + fe[2] / m - p[4];

    double pr = phid - sth * psid;
    double q = cphi * thetad + cth * sphi * psid;
    double r = -sphi * thetad + cth * cphi * psid;
    double pd = (tt[1] + te[0] + (iyy - izz) * q * r) / ixx;
    double qd = (tt[2] + te[1] + (izz - ixx) * r * pr) / iyy;
    double rd = (tt[3] + te[2] + (ixx - iyy) * pr * q) / izz;
    double a = pd + cth * thetad * psid;
    double bq = qd + sphi * phid * thetad + sth * sphi * thetad * psid
                - cth * cphi * phid * psid;
    double cr = rd + cphi * phid * thetad + sth * cphi * thetad * psid
                + cth * sphi * phid * psid;
    double psidd = (sphi * bq + cphi * cr) / cth;
    double thetadd = cphi * bq - sphi * cr;
    double phidd = a + sth * psidd;

    if (p[5] != 0.0 && (z < 0.0 || (z == 0.0 && zd <= 0.0))) {
        if (zdd <= 0.0) {
            double k = 1.0 / p[6], kk;
            zdd = 0.0;
            xdd = -k * xd;
            ydd = -k * yd;
            kk = k * k;
            phidd = -kk * phi - 2.0 * k * phid;
            thetadd = -kk * theta - 2.0 * k * thetad;
            psidd = -k * psid;
        }
        if (penalty && z < 0.0) {
            double w = p[7];
            double push = -w * w * z - 2.0 * w * zd;
            zdd += push > 0.0 ? push : 0.0; /* max(0.0, push) */
        }
    }
    d[0] = xd; d[1] = yd; d[2] = zd;
    d[3] = phid; d[4] = thetad; d[5] = psid;
    d[6] = xdd; d[7] = ydd; d[8] = zdd;
    d[9] = phidd; d[10] = thetadd; d[11] = psidd;
}

/* One RK4 step with the floor projection; out may be s. */
void rk4(const double *s, const double *tt, const double *fe,
         const double *te, const double *p, double *out, double h)
{
    double k1[12], k2[12], k3[12], k4[12], x[12];
    double h2 = 0.5 * h, h6;
    int i;
    derivatives(s, tt, fe, te, p, k1, 0);
    for (i = 0; i < 12; i++) x[i] = s[i] + h2 * k1[i];
    derivatives(x, tt, fe, te, p, k2, 0);
    for (i = 0; i < 12; i++) x[i] = s[i] + h2 * k2[i];
    derivatives(x, tt, fe, te, p, k3, 0);
    for (i = 0; i < 12; i++) x[i] = s[i] + h * k3[i];
    derivatives(x, tt, fe, te, p, k4, 0);
    h6 = h / 6.0;
    for (i = 0; i < 12; i++)
        out[i] = s[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    if (p[5] != 0.0 && out[2] < 0.0) {
        out[2] = 0.0;
        if (out[8] < 0.0) out[8] = 0.0;
    }
}

static double clip(double v, double lim)
{
    if (isnan(v)) return 0.0;
    return v < -lim ? -lim : (v > lim ? lim : v);
}

static void clip_command(const double *command, const double *a, double *cmd)
{
    cmd[0] = clip(command[0], a[0]);
    cmd[1] = clip(command[1], a[0]);
    cmd[2] = clip(command[2], a[1]);
    cmd[3] = clip(command[3], a[2]);
}

static void autopilot(const double *s, const double *cmd, const double *a,
                      double *tt)
{
    double phi = s[3], theta = s[4], vz_d = cmd[2];
    double ceiling = 2.0 * (a[3] - s[2]);
    double tau_phi, tau_theta, tau_psi, tilt, thrust;
    if (vz_d > ceiling) vz_d = ceiling;
    tau_phi = a[4] * (cmd[0] - phi) - a[6] * s[9];
    tau_theta = a[5] * (cmd[1] - theta) - a[7] * s[10];
    tau_psi = a[8] * (cmd[3] - s[11]);
    tilt = cos(phi) * cos(theta);
    if (tilt < 0.2) tilt = 0.2;
    thrust = a[11] * (a[12] + a[9] * (vz_d - s[8])) / tilt;
    if (thrust < 0.0) thrust = 0.0;
    else if (thrust > a[10]) thrust = a[10];
    tt[0] = thrust; tt[1] = tau_phi; tt[2] = tau_theta; tt[3] = tau_psi;
}

/* The autopilot's thrust and torques at s for the raw command. */
void ardrone_thrust_torque(const double *s, const double *command,
                           const double *a, double *tt)
{
    double cmd[4];
    clip_command(command, a, cmd);
    autopilot(s, cmd, a, tt);
}

/* One command period: clip, then substeps x (autopilot + RK4); out may
 * be s. */
void ardrone_step(const double *s, const double *command, const double *fe,
                  const double *a, const double *p, double *out)
{
    double cmd[4], tt[4], te[3] = {0.0, 0.0, 0.0};
    const double *x = s;
    int n, substeps = (int)a[14];
    clip_command(command, a, cmd);
    for (n = 0; n < substeps; n++) {
        autopilot(x, cmd, a, tt);
        rk4(x, tt, fe, te, p, out, a[13]);
        x = out;
    }
}
