/* Native bookkeeping of the chapter-3 fusion adapter
 * (uavlab/systems/estimators/fusion_system.py, FusionEstimatorSystem): the
 * measurement gathering of one tick and the outputs of the new estimate,
 * so that a filter tick is a few port reads, these calls and the filter's
 * own kernel (ekf_kernel.c, particle_filter_kernels.c).
 *
 * - fusion_gather: FusionEstimatorSystem.gather and the (3.14) inputs of
 *   _update, the same operations in the same order (Python's math.floor,
 *   max, the finite tests of sums): the same blocks, z, std, pseudo-fix
 *   flag and memo, bit for bit (tests/systems/estimators/
 *   test_fusion_kernel.py compares them on random inputs);
 * - fusion_outputs: the estimate and covariance in the plant's order,
 *   state_std and valid (_update, _std_of, _valid_of).
 * Compiled with -ffp-contract=off -fno-builtin (uavlab/systems/native.py).
 *
 * raw: t, thrust_torque (4, NaN when unconnected), imu_rpy (3),
 *   imu_euler_rates (3), optic_flow (2), altitude, altitude_valid,
 *   barometer (1:16: the adapter's ``sensor_readings`` layout),
 *   position_fix (3), position_fix_valid (read when the GPS's sample is
 *   new, see fusion_system.py), 1 if altitude_valid is connected, 1 if
 *   the barometer is.
 * memo (7): the sample index last used of flow, range, baro, GPS; the
 *   (3.15) anchor. est (12): the estimate held (plant order).
 * cfg: periods (flow, range, baro, GPS), the stds of rpy (3), rates (3),
 *   range, baro, GPS (3), flow base and per metre, dt, dead reckoning
 *   (0/1), mass * gravity, 1/J (3).
 * Writes: new_memo (7); thrust and Gamma_bar (4: T, gamma) into tg;
 *   mode 0 (the EKF kernel's layout): block codes (0 rpy, 1 rates, 2 flow,
 *   3 range, 4 baro, 5 gps) into codes, the stacked z and std;
 *   info: number of blocks, of rows, pseudo-fix (0/1).
 */
#include <math.h>

enum { RPY, RATES, FLOW, RANGE, BARO, GPS };

static void add(double *codes, double *z, double *std, int *nb, int *m,
                int code, const double *value, const double *sd, int size)
{
    int i;
    codes[(*nb)++] = code;
    for (i = 0; i < size; i++) {
        z[*m] = value[i];
        std[(*m)++] = sd[i];
    }
}

void fusion_gather(const double *raw, const double *memo, const double *est,
                   const double *cfg, double *new_memo, double *tg,
                   double *codes, double *z, double *std, double *info)
{
    const double t = raw[0], *tt = raw + 1, *rpy = raw + 5,
                 *rates = raw + 8, *flow = raw + 11, *gps = raw + 16;
    const double dt = cfg[17];
    int nb = 0, m = 0, fresh = 0, pseudo = 0, i;
    double idx;

    for (i = 0; i < 7; i++)
        new_memo[i] = memo[i];
    /* (3.14): T and Gamma_bar = tau / J; hover thrust when not finite */
    if (isfinite(tt[0] + tt[1] + tt[2] + tt[3])) {
        tg[0] = tt[0];
        for (i = 0; i < 3; i++)
            tg[1 + i] = tt[1 + i] * cfg[20 + i];
    } else {
        tg[0] = cfg[19];
        tg[1] = tg[2] = tg[3] = 0.0;
    }
    if (isfinite(rpy[0] + rpy[1] + rpy[2]))
        add(codes, z, std, &nb, &m, RPY, rpy, cfg + 4, 3);
    if (isfinite(rates[0] + rates[1] + rates[2]))
        add(codes, z, std, &nb, &m, RATES, rates, cfg + 7, 3);
    idx = floor(t / cfg[0] + 1e-9);
    if (idx > memo[0]) { /* a new optic-flow sample since the last tick */
        new_memo[0] = idx;
        if (isfinite(flow[0] + flow[1])) {
            double h = est[2], f[2];
            f[0] = f[1] = cfg[15] + cfg[16] * (0.0 > h ? 0.0 : h);
            add(codes, z, std, &nb, &m, FLOW, flow, f, 2);
        }
    }
    idx = floor(t / cfg[1] + 1e-9);
    if (idx > memo[1]) {
        int ok = raw[20] == 0.0 || raw[14] > 0.5;
        new_memo[1] = idx;
        if (ok && isfinite(raw[13]))
            add(codes, z, std, &nb, &m, RANGE, raw + 13, cfg + 10, 1);
    }
    idx = floor(t / cfg[2] + 1e-9);
    if (idx > memo[2] && raw[21] != 0.0) {
        new_memo[2] = idx;
        if (isfinite(raw[15]))
            add(codes, z, std, &nb, &m, BARO, raw + 15, cfg + 11, 1);
    }
    idx = floor(t / cfg[3] + 1e-9);
    if (idx > memo[3]) {
        new_memo[3] = idx;
        fresh = isfinite(gps[0] + gps[1] + gps[2]) && raw[19] > 0.5;
    }
    if (fresh) {
        for (i = 0; i < 3; i++)
            new_memo[4 + i] = gps[i];
        add(codes, z, std, &nb, &m, GPS, gps, cfg + 12, 3);
    } else if (cfg[18] != 0.0 && isfinite(memo[4] + memo[5] + memo[6])) {
        double anchor[3]; /* (3.15) */
        for (i = 0; i < 3; i++) {
            anchor[i] = memo[4 + i] + dt * est[6 + i];
            new_memo[4 + i] = anchor[i];
        }
        add(codes, z, std, &nb, &m, GPS, anchor, cfg + 12, 3);
        pseudo = 1;
    }
    info[0] = nb;
    info[1] = m;
    info[2] = pseudo;
}

/* plant order [xi Phi xi_dot Phi_dot] from the thesis's [xi xi_dot Phi
 * Phi_dot] (its own inverse) */
static const int PERM[12] = {0, 1, 2, 6, 7, 8, 3, 4, 5, 9, 10, 11};

/* chi (the first 12 of n) and P (n x n, its top-left 12 x 12), thesis
 * order, into est (12) and cov (144) in the plant's order, state_std (12:
 * sqrt of numpy's maximum(diag, 0)) and valid (1: 1 when est and cov are
 * finite). */
void fusion_outputs(const double *chi, const double *P, double *est,
                    double *cov, double *std, double *valid, int n)
{
    int i, j, ok = 1;

    for (i = 0; i < 12; i++) {
        est[i] = chi[PERM[i]];
        ok = ok && isfinite(est[i]);
        for (j = 0; j < 12; j++) {
            double c = P[PERM[i] * n + PERM[j]];
            cov[12 * i + j] = c;
            ok = ok && isfinite(c);
        }
    }
    for (i = 0; i < 12; i++) {
        double c = cov[13 * i];
        std[i] = sqrt((c >= 0.0 || isnan(c)) ? c : 0.0);
    }
    valid[0] = ok ? 1.0 : 0.0;
}

/* The particle-filter kernels' input (particle_filter_kernels.c, "in")
 * from fusion_gather's blocks: thrust, the IMU attitude and its std (the
 * rpy and rates blocks, first), then the other blocks' z and std; in[13]
 * (the resampling uniform) is the caller's. Returns the kernels' block
 * flags (1 flow, 2 range, 4 baro, 8 gps, 16 the gps block is the (3.15)
 * pseudo-fix), or -1 without the IMU attitude (the Python filter runs
 * then), as ParticleFilterCore._try_native after split_attitude. */
int fusion_pf_input(const double *codes, const double *z, const double *std,
                    const double *info, const double *tg, double *in)
{
    static const int FLAG[6] = {0, 0, 1, 2, 4, 8};
    int nb = (int)info[0], m = (int)info[1], flags = 0, i;

    if (nb < 2 || codes[0] != RPY || codes[1] != RATES)
        return -1;
    in[0] = tg[0];
    for (i = 0; i < 6; i++) {
        in[1 + i] = z[i];
        in[7 + i] = std[i];
    }
    for (i = 6; i < m; i++) {
        in[8 + i] = z[i];
        in[15 + i] = std[i];
    }
    for (i = 2; i < nb; i++)
        flags |= FLAG[(int)codes[i]];
    if (info[2] != 0.0 && (flags & 8))
        flags |= 16;
    return flags;
}
