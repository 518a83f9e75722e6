/* Native kernel of one IMU tick of the thesis's model (no random walk, no
 * scale error): the operations of uavlab.systems.sensors.imu.ImuModel.step
 * (euler_rates_to_body_rates, body_rates_to_euler_rates, rotation_columns
 * of uavlab.systems.sensors.kinematics) in the same order, compiled with
 * -ffp-contract=off -fno-builtin: the same bits
 * (tests/systems/sensors/test_imu_kernel.py compares them). Loaded by
 * uavlab/systems/native.py from Imu.
 *
 * x: the true 12-state; internal: biases (9), previous true velocity (3),
 *   tick count (1); n: the tick's 18 standard normals (white 0-8, bias
 *   9-17); c: per bias entry (a, s, white std) x 9, then 1/dt, gravity.
 * out: rpy, gyro, euler_rates, acceleration (12), then the next internal
 *   (13).
 */
#include <math.h>

void imu_step(const double *x, const double *internal, const double *n,
              const double *c, double *out)
{
    double e[9], nb[9];
    double phi = x[3], theta = x[4], psi = x[5];
    const double *pv = internal[12] == 0.0 ? x + 6 : internal + 9;
    double cf, sf, ct, st, cp, sp, tt;
    double p, q, r, r0, r1, gx, gy, gz, ax, ay, az, inv_dt = c[27];
    int i;

    for (i = 0; i < 9; i++) {  /* b+ = a b + s n, e = b+ + white n */
        nb[i] = c[3 * i] * internal[i] + c[3 * i + 1] * n[9 + i];
        e[i] = nb[i] + c[3 * i + 2] * n[i];
    }
    cf = cos(phi); sf = sin(phi);
    ct = cos(theta); st = sin(theta);
    p = x[9] - st * x[11];
    q = cf * x[10] + ct * sf * x[11];
    r = -sf * x[10] + ct * cf * x[11];
    r0 = phi + e[0];
    r1 = theta + e[1];
    out[0] = r0;
    out[1] = r1;
    out[2] = psi + e[2];
    gx = p + e[3];
    gy = q + e[4];
    gz = r + e[5];
    out[3] = gx;
    out[4] = gy;
    out[5] = gz;
    {  /* body_rates_to_euler_rates at the measured attitude */
        double cf2 = cos(r0), sf2 = sin(r0);
        double ct2 = cos(r1);
        tt = tan(r1);
        out[6] = gx + sf2 * tt * gy + cf2 * tt * gz;
        out[7] = cf2 * gy - sf2 * gz;
        out[8] = (sf2 * gy + cf2 * gz) / ct2;
    }
    ax = (x[6] - pv[0]) * inv_dt;
    ay = (x[7] - pv[1]) * inv_dt;
    az = (x[8] - pv[2]) * inv_dt + c[28];
    cp = cos(psi); sp = sin(psi);
    /* f_B = R^T (a_W + g e3), the columns of R (1.5) */
    out[9] = cp * ct * ax + sp * ct * ay + -st * az + e[6];
    out[10] = (cp * st * sf - sp * cf) * ax + (cp * cf + sp * st * sf) * ay
              + ct * sf * az + e[7];
    out[11] = (sp * sf + cp * st * cf) * ax + (sp * st * cf - cp * sf) * ay
              + ct * cf * az + e[8];
    for (i = 0; i < 9; i++)
        out[12 + i] = nb[i];
    out[21] = x[6];
    out[22] = x[7];
    out[23] = x[8];
    out[24] = internal[12] + 1.0;
}
