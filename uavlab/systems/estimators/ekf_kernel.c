/* Native kernel of one EKF tick of the chapter-3 fusion filters
 * (uavlab/systems/estimators/fusion_model.py, ekf.py: EkfCore.tick).
 *
 * The algorithm of the numpy reference, loops in a fixed order, no BLAS:
 *   predict (3.5), (3.7): chi- = f(chi), A = F(chi), P- = (A P) A^T + Q;
 *   the ultrasonic range left out where EkfCore.usable drops it;
 *   z-, H of the blocks present, (3.12);
 *   NIS y^T S^-1 y of the real blocks (the (3.15) pseudo-fix, appended
 *   last, left out; yaw residual wrapped with remainder);
 *   Joseph update (3.8)-(3.10): S = H (P H^T) + R, K^T = S^-1 (P H^T)^T by
 *   a Cholesky solve S = L L^T, chi+ = chi- + K y (yaw residual wrapped
 *   as Python's (y + pi) % 2pi - pi), P+ = (I-KH) P (I-KH)^T + K R K^T,
 *   symmetrised, yaw remainder(chi+[8], 2 pi).
 * numpy's BLAS sums in another order: the results agree to round-off
 * (the tests bound the relative difference), not bit for bit. The products
 * skip the exact zeros of A and H (their sparsity: the inputs are checked
 * finite first, so 0 * x adds nothing) and run row-wise (i, k, j) so that
 * the sums of different elements do not wait on each other; each element
 * still sums over k in ascending order.
 *
 * p: mass, gravity, dt, bias_decay, range_cos, range_reach, thrust,
 *    gamma[3], gps_gate (the GPS fix's innovation gate in sigma; 0: off),
 *    gps_accept (1: the fix is fused whatever its ratio, gating.py's
 *    rejections-in-a-row rule).
 * q: Q's diagonal (n). codes: block codes (0 rpy, 1 rates, 2 flow,
 *    3 range, 4 baro, 5 gps), nblocks of them, as doubles.
 * z, rstd: the stacked measurement and its 1-sigma (rows of the blocks).
 * chi (n), P (n*n, row-major): the posterior at the last tick, in;
 * chi_out, P_out: the new posterior (written only when 0 is returned).
 * out: NIS, its dof, 1 if the range block was left out, the GPS fix's
 *    test ratio (gps_test_ratio; NaN without a real fix or a gate) and
 *    1 if the gate rejected it (the block then left out, as the range).
 * Returns 0; 1 when the result is not finite (nothing written but out);
 * -1 when an input (chi, P, thrust, gamma) is not finite or S is not
 * numerically positive definite: nothing written, the caller runs the
 * Python reference (its NaN propagation, its LU fallback).
 */
#include <math.h>

#define NMAX 15
#define MMAX 16

enum { RPY, RATES, FLOW, RANGE, BARO, GPS };
static const int SIZE[6] = {3, 3, 2, 1, 1, 3};

/* Python's float x % y for y > 0 */
static double pymod(double x, double y)
{
    double mod = fmod(x, y);
    if (mod != 0.0) {
        if ((y < 0.0) != (mod < 0.0))
            mod += y;
    } else {
        mod = copysign(0.0, y);
    }
    return mod;
}

static void process(const double *p, const double *chi, double *x,
                    double A[NMAX][NMAX], int n)
{
    double m = p[0], g = p[1], dt = p[2], decay = p[3], thrust = p[6];
    double phi = chi[6], theta = chi[7], psi = chi[8];
    double cf = cos(phi), sf = sin(phi);
    double ct = cos(theta), st = sin(theta);
    double cp = cos(psi), sp = sin(psi);
    double tm = thrust / m, k = dt * thrust / m;
    int i, j;

    for (i = 0; i < n; i++)
        x[i] = chi[i];
    for (i = 0; i < 3; i++)
        x[i] += dt * chi[3 + i];
    x[3] += dt * tm * (cp * st * cf + sp * sf);
    x[4] += dt * tm * (sp * st * cf - cp * sf);
    x[5] += dt * (tm * ct * cf - g);
    for (i = 0; i < 3; i++) {
        x[6 + i] += dt * chi[9 + i];
        x[9 + i] += dt * p[7 + i];
    }
    for (i = 12; i < n; i++)
        x[i] *= decay;

    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++)
            A[i][j] = i == j ? 1.0 : 0.0;
    A[0][3] = A[1][4] = A[2][5] = dt;
    A[6][9] = A[7][10] = A[8][11] = dt;
    A[3][6] = k * (-cp * st * sf + sp * cf);
    A[4][6] = k * (-sp * st * sf - cp * cf);
    A[5][6] = k * (-ct * sf);
    A[3][7] = k * (cp * ct * cf);
    A[4][7] = k * (sp * ct * cf);
    A[5][7] = k * (-st * cf);
    A[3][8] = k * (-sp * st * cf + cp * sf);
    A[4][8] = k * (cp * st * cf + sp * sf);
    for (i = 12; i < n; i++)
        A[i][i] = decay;
}

/* z-, H of one block at x from row `row` (fusion_model.FusionModel.h) */
static void measure(int code, const double *x, int n, int row, double *zp,
                    double H[MMAX][NMAX])
{
    double phi = x[6], theta = x[7], psi = x[8];
    int i;
    for (i = 0; i < SIZE[code]; i++) {
        int j;
        for (j = 0; j < n; j++)
            H[row + i][j] = 0.0;
    }
    switch (code) {
    case RPY:
        for (i = 0; i < 3; i++) {
            zp[row + i] = x[6 + i];
            H[row + i][6 + i] = 1.0;
        }
        break;
    case RATES:
        for (i = 0; i < 3; i++) {
            zp[row + i] = x[9 + i];
            H[row + i][9 + i] = 1.0;
        }
        break;
    case FLOW: {
        double cf = cos(phi), sf = sin(phi);
        double ct = cos(theta), st = sin(theta);
        double cp = cos(psi), sp = sin(psi);
        double vx = x[3], vy = x[4], vz = x[5];
        double r0[3], r1[3];
        r0[0] = cp * ct;
        r0[1] = sp * ct;
        r0[2] = -st;
        r1[0] = cp * st * sf - sp * cf;
        r1[1] = sp * st * sf + cp * cf;
        r1[2] = ct * sf;
        zp[row] = r0[0] * vx + r0[1] * vy + r0[2] * vz;
        zp[row + 1] = r1[0] * vx + r1[1] * vy + r1[2] * vz;
        for (i = 0; i < 3; i++) {
            H[row][3 + i] = r0[i];
            H[row + 1][3 + i] = r1[i];
        }
        H[row][7] = -cp * st * vx - sp * st * vy - ct * vz;
        H[row][8] = -sp * ct * vx + cp * ct * vy;
        H[row + 1][6] = ((cp * st * cf + sp * sf) * vx
                         + (sp * st * cf - cp * sf) * vy + ct * cf * vz);
        H[row + 1][7] = cp * ct * sf * vx + sp * ct * sf * vy
                        - st * sf * vz;
        H[row + 1][8] = ((-sp * st * sf - cp * cf) * vx
                         + (cp * st * sf - sp * cf) * vy);
        break;
    }
    case RANGE: {
        double cf = cos(phi), sf = sin(phi);
        double ct = cos(theta), st = sin(theta);
        double c = cf * ct, zz = x[2];
        zp[row] = zz / c;
        H[row][2] = 1.0 / c;
        H[row][6] = zz * sf / (cf * c);
        H[row][7] = zz * st / (ct * c);
        break;
    }
    case BARO:
        zp[row] = x[2];
        H[row][2] = 1.0;
        break;
    default: /* GPS */
        for (i = 0; i < 3; i++) {
            zp[row + i] = x[i];
            H[row + i][i] = 1.0;
            if (n == 15) {
                zp[row + i] += x[12 + i];
                H[row + i][12 + i] = 1.0;
            }
        }
    }
}

/* lower Cholesky factor of S (m x m) in place; 0 or -1 if not PD */
static int cholesky(double S[MMAX][MMAX], int m)
{
    int i, j, k;
    for (j = 0; j < m; j++) {
        double d = S[j][j];
        for (k = 0; k < j; k++)
            d -= S[j][k] * S[j][k];
        if (!(d > 0.0))
            return -1;
        d = sqrt(d);
        S[j][j] = d;
        for (i = j + 1; i < m; i++) {
            double s = S[i][j];
            for (k = 0; k < j; k++)
                s -= S[i][k] * S[j][k];
            S[i][j] = s / d;
        }
    }
    return 0;
}

/* The innovation test of a GPS fix (its python twin: ekf.py's
 * gps_test_ratio): NIS = y^T S^-1 y of the GPS block alone at the
 * prior (x, Pp), S = H Pp H^T + R, over its gate: NIS / gate^2, as PX4
 * EKF2 reports a test ratio (reject when > 1). NaN when S is not
 * positive definite (the fix is then kept). */
static double gps_test_ratio(const double *x, double Pp[NMAX][NMAX], int n,
                             const double *z, const double *rstd,
                             double gate)
{
    double zp[MMAX], H[MMAX][NMAX], S[MMAX][MMAX], w[3], nis = 0.0;
    int i, j, k, l;
    for (i = 0; i < 3; i++)
        for (j = 0; j < n; j++)
            H[i][j] = 0.0;
    measure(GPS, x, n, 0, zp, H);
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) {
            double s = 0.0;
            for (k = 0; k < n; k++)
                if (H[i][k] != 0.0)
                    for (l = 0; l < n; l++)
                        if (H[j][l] != 0.0)
                            s += H[i][k] * Pp[k][l] * H[j][l];
            S[i][j] = s;
        }
        S[i][i] += rstd[i] * rstd[i];
    }
    if (cholesky(S, 3) != 0)
        return NAN;
    for (i = 0; i < 3; i++) {
        double s = z[i] - zp[i];
        for (k = 0; k < i; k++)
            s -= S[i][k] * w[k];
        w[i] = s / S[i][i];
        nis += w[i] * w[i];
    }
    return nis / (gate * gate);
}

/* the column indices of the nonzeros of each row of M (rows x cols) */
static void nonzeros(double M[][NMAX], int rows, int cols, int nnz[],
                     int idx[][NMAX])
{
    int i, j;
    for (i = 0; i < rows; i++) {
        nnz[i] = 0;
        for (j = 0; j < cols; j++)
            if (M[i][j] != 0.0)
                idx[i][nnz[i]++] = j;
    }
}

static int all_finite(const double *v, int len)
{
    int i;
    for (i = 0; i < len; i++)
        if (!isfinite(v[i]))
            return 0;
    return 1;
}

int ekf_tick(const double *p, const double *q, const double *codes,
             const double *z, const double *rstd, const double *chi,
             const double *P, double *chi_out, double *P_out, double *out,
             int n, int nblocks, int pseudo_fix)
{
    static const double PI = 3.14159265358979311600;
    static const double TWO_PI = 2.0 * 3.14159265358979311600;
    double x[NMAX], A[NMAX][NMAX], AP[NMAX][NMAX], Pp[NMAX][NMAX];
    double zp[MMAX], y[MMAX], R[MMAX], H[MMAX][NMAX];
    double PHt[NMAX][MMAX], S[MMAX][MMAX], Kt[MMAX][NMAX];
    double IKH[NMAX][NMAX], IKHt[NMAX][NMAX], T[NMAX][NMAX];
    double KR[NMAX][MMAX], Pn[NMAX][NMAX], Rn[NMAX][NMAX];
    int anz[NMAX], aidx[NMAX][NMAX], hnz[MMAX], hidx[MMAX][NMAX];
    int code[8], src[8], nb = 0, m, m_nis, yaw[2], nyaw = 0;
    int i, j, k, b, row, zrow;

    if (!all_finite(chi, n) || !all_finite(P, n * n)
        || !all_finite(p + 6, 4))
        return -1;

    /* predict: P- = (A P) A^T + Q over the nonzeros of A */
    process(p, chi, x, A, n);
    nonzeros(A, n, n, anz, aidx);
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++)
            AP[i][j] = 0.0;
        for (b = 0; b < anz[i]; b++) {
            double a = A[i][aidx[i][b]];
            const double *Pk = P + aidx[i][b] * n;
            for (j = 0; j < n; j++)
                AP[i][j] += a * Pk[j];
        }
    }
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {
            double s = 0.0;
            for (b = 0; b < anz[j]; b++)
                s += AP[i][aidx[j][b]] * A[j][aidx[j][b]];
            Pp[i][j] = s;
        }
    for (i = 0; i < n; i++)
        Pp[i][i] += q[i];

    /* the blocks the prior can use (EkfCore.usable), the GPS fix gated */
    out[2] = 0.0;
    out[3] = NAN;
    out[4] = 0.0;
    zrow = 0;
    for (b = 0; b < nblocks; b++) {
        int c = (int)codes[b];
        if (c == GPS && p[10] > 0.0 && !(pseudo_fix && b == nblocks - 1)) {
            double ratio = gps_test_ratio(x, Pp, n, z + zrow, rstd + zrow,
                                          p[10]);
            out[3] = ratio;
            if (ratio > 1.0 && p[11] == 0.0) {
                out[4] = 1.0;
                zrow += 3;
                continue;
            }
        }
        if (c == RANGE) {
            double cc = cos(x[6]) * cos(x[7]);
            if (!(0.0 < x[2] && x[2] <= p[5] * cc && cc >= p[4])) {
                out[2] = 1.0;
                zrow += 1;
                continue;
            }
        }
        code[nb] = c;
        src[nb] = zrow;
        nb++;
        zrow += SIZE[c];
    }

    /* z-, H, the residual and R */
    row = 0;
    for (b = 0; b < nb; b++) {
        measure(code[b], x, n, row, zp, H);
        for (i = 0; i < SIZE[code[b]]; i++) {
            y[row + i] = z[src[b] + i] - zp[row + i];
            R[row + i] = rstd[src[b] + i] * rstd[src[b] + i];
        }
        if (code[b] == RPY)
            yaw[nyaw++] = row + 2;
        row += SIZE[code[b]];
    }
    m = row;
    m_nis = (pseudo_fix && nb > 0 && code[nb - 1] == GPS) ? m - 3 : m;

    if (m == 0) {
        out[0] = NAN;
        out[1] = 0.0;
        if (!all_finite(x, n))
            return 1;
        for (i = 0; i < n; i++)
            if (!all_finite(Pp[i], n))
                return 1;
        for (i = 0; i < n; i++) {
            chi_out[i] = x[i];
            for (j = 0; j < n; j++)
                P_out[i * n + j] = Pp[i][j];
        }
        return 0;
    }

    /* S = H (P H^T) + R over the nonzeros of H, its Cholesky factor */
    nonzeros(H, m, n, hnz, hidx);
    for (i = 0; i < n; i++)
        for (j = 0; j < m; j++) {
            double s = 0.0;
            for (b = 0; b < hnz[j]; b++)
                s += Pp[i][hidx[j][b]] * H[j][hidx[j][b]];
            PHt[i][j] = s;
        }
    for (i = 0; i < m; i++) {
        for (j = 0; j < m; j++)
            S[i][j] = 0.0;
        for (b = 0; b < hnz[i]; b++) {
            double h = H[i][hidx[i][b]];
            const double *row_k = PHt[hidx[i][b]];
            for (j = 0; j < m; j++)
                S[i][j] += h * row_k[j];
        }
        S[i][i] += R[i];
    }
    if (cholesky(S, m) != 0)
        return -1;

    /* NIS of the real blocks: the leading m_nis rows of L are the factor
     * of their S */
    if (m_nis == 0) {
        out[0] = NAN;
        out[1] = 0.0;
    } else {
        double w[MMAX], nis = 0.0;
        for (i = 0; i < m_nis; i++)
            w[i] = y[i];
        for (k = 0; k < nyaw; k++)
            if (yaw[k] < m_nis)
                w[yaw[k]] = remainder(w[yaw[k]], TWO_PI);
        for (i = 0; i < m_nis; i++) {
            double s = w[i];
            for (k = 0; k < i; k++)
                s -= S[i][k] * w[k];
            w[i] = s / S[i][i];
            nis += w[i] * w[i];
        }
        out[0] = nis;
        out[1] = (double)m_nis;
    }

    /* K^T = S^-1 (P H^T)^T: forward (L) then back (L^T) substitution,
     * all n columns at once */
    for (i = 0; i < m; i++) {
        for (j = 0; j < n; j++)
            Kt[i][j] = PHt[j][i];
        for (k = 0; k < i; k++)
            for (j = 0; j < n; j++)
                Kt[i][j] -= S[i][k] * Kt[k][j];
        for (j = 0; j < n; j++)
            Kt[i][j] /= S[i][i];
    }
    for (i = m - 1; i >= 0; i--) {
        for (k = i + 1; k < m; k++)
            for (j = 0; j < n; j++)
                Kt[i][j] -= S[k][i] * Kt[k][j];
        for (j = 0; j < n; j++)
            Kt[i][j] /= S[i][i];
    }

    /* chi+ = chi- + K y */
    for (k = 0; k < nyaw; k++)
        y[yaw[k]] = pymod(y[yaw[k]] + PI, TWO_PI) - PI;
    for (i = 0; i < n; i++) {
        double s = 0.0;
        for (k = 0; k < m; k++)
            s += Kt[k][i] * y[k];
        x[i] = x[i] + s;
    }
    x[8] = remainder(x[8], TWO_PI);

    /* P+ = (I - K H) P (I - K H)^T + (K R) K^T, symmetrised */
    for (i = 0; i < n; i++) {
        double kh[NMAX];
        for (j = 0; j < n; j++)
            kh[j] = 0.0;
        for (k = 0; k < m; k++)
            for (b = 0; b < hnz[k]; b++)
                kh[hidx[k][b]] += Kt[k][i] * H[k][hidx[k][b]];
        for (j = 0; j < n; j++) {
            IKH[i][j] = (i == j ? 1.0 : 0.0) - kh[j];
            IKHt[j][i] = IKH[i][j];
        }
    }
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++)
            T[i][j] = Pn[i][j] = Rn[i][j] = 0.0;
        for (k = 0; k < n; k++) {
            double a = IKH[i][k];
            if (a != 0.0)
                for (j = 0; j < n; j++)
                    T[i][j] += a * Pp[k][j];
        }
        for (k = 0; k < m; k++)
            KR[i][k] = Kt[k][i] * R[k];
    }
    for (i = 0; i < n; i++) {
        for (k = 0; k < n; k++) {
            double a = T[i][k];
            for (j = 0; j < n; j++)
                Pn[i][j] += a * IKHt[k][j];
        }
        for (k = 0; k < m; k++) {
            double a = KR[i][k];
            for (j = 0; j < n; j++)
                Rn[i][j] += a * Kt[k][j];
        }
        for (j = 0; j < n; j++)
            Pn[i][j] += Rn[i][j];
    }

    if (!all_finite(x, n))
        return 1;
    for (i = 0; i < n; i++)
        if (!all_finite(Pn[i], n))
            return 1;
    for (i = 0; i < n; i++) {
        chi_out[i] = x[i];
        for (j = 0; j < n; j++)
            P_out[i * n + j] = (Pn[i][j] + Pn[j][i]) * 0.5;
    }
    return 0;
}
