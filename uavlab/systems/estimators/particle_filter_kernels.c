/* Native kernels of one tick of the particle filters (particle_filter.py):
 *
 * - mpf_step: the honest translational PF, MarginalParticleFilterCore
 *   .predict + .update: (3.16) with the IMU attitude, the per-particle
 *   Kalman filters on the linear states (position, GPS bias), the
 *   optic-flow likelihood (3.19)-(3.20), the NIS, the weights (3.21),
 *   N_eff (3.22), the estimate (3.23), systematic resampling and the
 *   Liu-West kernel;
 * - pf_step: the literal PF in the translational mode, ParticleFilterCore
 *   .predict + .update without GPS bias or roughening: position and
 *   velocity sampled, the likelihood of every block (Gaussian, or
 *   Student-t on the GPS), the NIS, weights, estimate, resampling.
 *
 * The random numbers are drawn in Python as in the references (windows of
 * the seeded pool at offsets that are a pure function of (seed, tick), the
 * resampling uniform): passed in, never drawn here. The loops run in a
 * fixed order (particles, then columns); sums are sequential, so the
 * results differ from numpy's (pairwise / BLAS) sums by round-off only:
 * the tests compare them to the Python references on random inputs.
 *
 * Layouts (doubles; Python fills them, see particle_filter.py):
 * mpf_step X (n, 24): 0:3 position means, 3:6 velocity, 6:12 attitude,
 *   12:15 bias means, 15:18 Pxx, 18:21 Pxb, 21:24 Pbb (the same in every
 *   row); p: dt, mass, gravity, vel_std[3], position_q[3], bias_decay,
 *   bias_q[3], threshold, bandwidth h, likelihood_inflation, gps_bias.
 * pf_step X (n, 12): the thesis's 12-state; p: dt, mass, gravity,
 *   process_std[6], threshold, likelihood_inflation, student_t (0/1),
 *   student_dof.
 * in: thrust, attitude[6], attitude_std[6], u (resampling uniform),
 *   z[7] (stacked: flow 2, range, baro, gps 3, present ones only),
 *   std[7].
 * out: mean[12], cov[144], n_eff, nis, dof, resampled (0/1).
 * work: at least n * 33 doubles.
 * flags: 1 flow, 2 range, 4 baro, 8 gps, 16 the gps block is the (3.15)
 *   pseudo-fix (left out of the NIS).
 */
#include <math.h>
#include <string.h>

#define NC 24
#define F_FLOW 1
#define F_RANGE 2
#define F_BARO 4
#define F_GPS 8
#define F_PSEUDO 16

/* y^T S^-1 y by Gaussian elimination with partial pivoting (S m x m,
 * overwritten); returns 0 when S is singular. */
static int solve_quadratic(double *S, double *y, int m, double *v)
{
    double b[7];
    int i, j, c;
    memcpy(b, y, sizeof(double) * m);
    for (c = 0; c < m; c++) {
        int piv = c;
        double best = fabs(S[c * m + c]);
        for (i = c + 1; i < m; i++)
            if (fabs(S[i * m + c]) > best) {
                best = fabs(S[i * m + c]);
                piv = i;
            }
        if (!(best > 0.0))
            return 0;
        if (piv != c) {
            double t;
            for (j = 0; j < m; j++) {
                t = S[c * m + j]; S[c * m + j] = S[piv * m + j];
                S[piv * m + j] = t;
            }
            t = b[c]; b[c] = b[piv]; b[piv] = t;
        }
        for (i = c + 1; i < m; i++) {
            double f = S[i * m + c] / S[c * m + c];
            for (j = c; j < m; j++)
                S[i * m + j] -= f * S[c * m + j];
            b[i] -= f * b[c];
        }
    }
    for (i = m - 1; i >= 0; i--) {
        double s = b[i];
        for (j = i + 1; j < m; j++)
            s -= S[i * m + j] * b[j];
        b[i] = s / S[i * m + i];
    }
    *v = 0.0;
    for (i = 0; i < m; i++)
        *v += y[i] * b[i];
    return isfinite(*v);
}

/* One scalar measurement z = h0 xi_axis + h1 b_axis + v through every
 * particle's Kalman filter (in place); adds its log-likelihood to ll. */
static void linear_update(double *X, int n, int axis, double h0, double h1,
                          double z, double r_var, double *ll)
{
    double pxx = X[15 + axis], pxb = X[18 + axis], pbb = X[21 + axis];
    double ph0 = h0 * pxx + h1 * pxb;
    double ph1 = h0 * pxb + h1 * pbb;
    double S = h0 * ph0 + h1 * ph1 + r_var;
    double k0 = ph0 / S, k1 = ph1 / S, logS = log(S);
    int i;
    for (i = 0; i < n; i++) {
        double *x = X + i * NC;
        double y = z - h0 * x[axis];
        if (h1 != 0.0)
            y -= h1 * x[12 + axis];
        x[axis] += k0 * y;
        if (k1 != 0.0)
            x[12 + axis] += k1 * y;
        x[15 + axis] = pxx - k0 * ph0;
        x[18 + axis] = pxb - k0 * ph1;
        x[21 + axis] = pbb - k1 * ph1;
        ll[i] += -0.5 * (y * y / S + logS);
    }
}

/* The entries of R(Phi) (1.5) the flow and range use, the range's gain
 * 1 / (cos phi cos theta) and the acceleration of (3.16)'s velocity row
 * (T / m R e3 - g e3) times dt. */
typedef struct {
    double r00, r10, r20, r01, r11, r21, r22, crange, acc[3];
} Attitude;

static Attitude attitude_terms(const double *att, const double *p,
                               double thrust)
{
    Attitude A;
    double cf = cos(att[0]), sf = sin(att[0]);
    double ct = cos(att[1]), st = sin(att[1]);
    double cp = cos(att[2]), sp = sin(att[2]);
    double k = p[0] * thrust / p[1];
    A.r00 = cp * ct; A.r10 = sp * ct; A.r20 = -st;
    A.r01 = cp * st * sf - sp * cf; A.r11 = cp * cf + sp * st * sf;
    A.r21 = ct * sf; A.r22 = ct * cf;
    A.crange = 1.0 / (cf * ct);
    A.acc[0] = k * (cp * st * cf + sp * sf);
    A.acc[1] = k * (sp * st * cf - cp * sf);
    A.acc[2] = k * ct * cf - p[0] * p[2];
    return A;
}

static int rows_of(int flags)
{
    return ((flags & F_FLOW) ? 2 : 0) + ((flags & F_RANGE) ? 1 : 0)
           + ((flags & F_BARO) ? 1 : 0) + ((flags & F_GPS) ? 3 : 0);
}

/* h (3.12) of the blocks in flags for every row of X (stride columns),
 * into zp (n, 7); bias: the GPS rows add columns 12:15. */
static void predict_rows(const double *X, int stride, int n, int flags,
                         int bias, const Attitude *A, double *zp)
{
    int i, c;
    for (i = 0; i < n; i++) {
        const double *x = X + i * stride;
        double *q = zp + i * 7;
        int row = 0;
        if (flags & F_FLOW) {
            q[row++] = x[3] * A->r00 + x[4] * A->r10 + x[5] * A->r20;
            q[row++] = x[3] * A->r01 + x[4] * A->r11 + x[5] * A->r21;
        }
        if (flags & F_RANGE) q[row++] = x[2] / A->r22;
        if (flags & F_BARO) q[row++] = x[2];
        if (flags & F_GPS)
            for (c = 0; c < 3; c++) {
                q[row] = x[c];
                if (bias) q[row] += x[12 + c];
                row++;
            }
    }
}

/* (NIS, dof) into out[0:2] of y = z - sum w h, S = weighted covariance of
 * h + diag(var); (nan, 0) when m = 0 or S is singular. */
static void nis(const double *zp, const double *w, int n, int m,
                const double *z, const double *var, double *out)
{
    double zbar[7], y[7], S[49], v;
    int i, j, c;
    out[0] = NAN;
    out[1] = 0.0;
    if (m == 0)
        return;
    for (j = 0; j < m; j++) {
        zbar[j] = 0.0;
        for (i = 0; i < n; i++)
            zbar[j] += w[i] * zp[i * 7 + j];
        y[j] = z[j] - zbar[j];
    }
    for (j = 0; j < m * m; j++)
        S[j] = 0.0;
    for (i = 0; i < n; i++) {
        double d[7];
        for (j = 0; j < m; j++)
            d[j] = zp[i * 7 + j] - zbar[j];
        for (j = 0; j < m; j++)
            for (c = 0; c < m; c++)
                S[j * m + c] += d[j] * w[i] * d[c];
    }
    for (j = 0; j < m; j++)
        S[j * m + j] += var[j];
    if (solve_quadratic(S, y, m, &v)) {
        out[0] = v;
        out[1] = m;
    }
}

/* w <- w exp(ll), normalised (3.21), in logs; returns N_eff (3.22).
 * ll is overwritten. */
static double normalise(double *w, double *ll, int n)
{
    double top = -INFINITY, sum = 0.0, sq = 0.0;
    int i;
    for (i = 0; i < n; i++) {
        double wi = w[i] < 1e-300 ? 1e-300 : w[i]; /* NaN stays NaN */
        ll[i] += log(wi);
        if (isnan(ll[i]) || ll[i] > top) /* max, NaN propagated */
            top = isnan(top) ? top : ll[i];
    }
    for (i = 0; i < n; i++) {
        w[i] = exp(ll[i] - top);
        sum += w[i];
    }
    for (i = 0; i < n; i++) {
        w[i] /= sum;
        sq += w[i] * w[i];
    }
    return 1.0 / sq;
}

/* The estimate (3.23) of the translational mode: weighted mean and
 * covariance of columns 0:6, the attitude and its variance given. */
static void moments(const double *X, int stride, const double *w, int n,
                    const double *att, const double *att_std, double *mean,
                    double *cov)
{
    int i, j, c;
    for (c = 0; c < 6; c++) {
        mean[c] = 0.0;
        for (i = 0; i < n; i++)
            mean[c] += w[i] * X[i * stride + c];
    }
    for (c = 0; c < 6; c++)
        mean[6 + c] = att[c];
    for (j = 0; j < 144; j++)
        cov[j] = 0.0;
    for (i = 0; i < n; i++) {
        double d[6];
        for (c = 0; c < 6; c++)
            d[c] = X[i * stride + c] - mean[c];
        for (j = 0; j < 6; j++)
            for (c = 0; c < 6; c++)
                cov[j * 12 + c] += d[j] * w[i] * d[c];
    }
    for (c = 0; c < 6; c++)
        cov[(6 + c) * 13] = att_std[c] * att_std[c];
}

/* Systematic (Kitagawa) resampling: pointers (j + u) / n on the
 * cumulative weights select the rows (searchsorted, right side); the
 * weights reset to 1/n. cum (n) and Xold (n * stride) are work space. */
static void systematic(double *X, int stride, double *w, int n, double u,
                       double *cum, double *Xold)
{
    double cdf = 0.0;
    int i, j, k = 0;
    for (i = 0; i < n; i++) {
        cdf += w[i];
        cum[i] = cdf;
    }
    cum[n - 1] = 1.0; /* the reference's round-off guard */
    memcpy(Xold, X, sizeof(double) * n * stride);
    for (j = 0; j < n; j++) {
        double ptr = (double)j / n + u / n;
        while (k < n - 1 && cum[k] <= ptr)
            k++;
        memcpy(X + j * stride, Xold + k * stride, sizeof(double) * stride);
    }
    for (i = 0; i < n; i++)
        w[i] = 1.0 / n;
}

void mpf_step(double *X, double *w, const double *pool, const double *p,
              const double *in, double *out, double *work, int n, int flags,
              long noise_off, long kernel_off)
{
    const double dt = p[0], a = p[9], h = p[14], infl = p[15];
    const int bias = p[16] != 0.0;
    const double *att = in + 1, *att_std = in + 7, *z = in + 14,
                 *zstd = in + 21;
    double *zp = work, *ll = work + 7 * n, *Xold = work + 8 * n;
    double vm[3] = {0, 0, 0}, vv[3] = {0, 0, 0};
    double pxx[3], pxb[3], pbb[3], var[7];
    const Attitude A = attitude_terms(att, p, in[0]);
    int i, c, j, row;
    /* the NIS's rows: the (3.15) pseudo-fix left out */
    const int real = (flags & F_PSEUDO) ? (flags & ~F_GPS) : flags;
    const int m = rows_of(real);

    /* ---- predict: Var_w of the velocity, (3.16), process noise ---- */
    for (i = 0; i < n; i++)
        for (c = 0; c < 3; c++)
            vm[c] += w[i] * X[i * NC + 3 + c];
    for (i = 0; i < n; i++)
        for (c = 0; c < 3; c++) {
            double d = X[i * NC + 3 + c] - vm[c];
            vv[c] += w[i] * (d * d);
        }
    for (c = 0; c < 3; c++) {
        pxx[c] = X[15 + c] + p[6 + c] + dt * dt * vv[c];
        pxb[c] = a * X[18 + c];
        pbb[c] = a * a * X[21 + c] + p[10 + c];
    }
    for (i = 0; i < n; i++) {
        double *x = X + i * NC;
        const double *nz = pool + noise_off + 3 * i;
        for (c = 0; c < 3; c++) {
            x[c] += dt * x[3 + c];
            x[3 + c] += A.acc[c];
            x[3 + c] += p[3 + c] * nz[c];
            x[12 + c] *= a;
            x[15 + c] = pxx[c];
            x[18 + c] = pxb[c];
            x[21 + c] = pbb[c];
        }
        for (c = 0; c < 6; c++)
            x[6 + c] = att[c];
    }

    /* ---- NIS of the real rows against the prior cloud, the linear rows'
     * Kalman variance added ---- */
    predict_rows(X, NC, n, real, bias, &A, zp);
    row = (real & F_FLOW) ? 2 : 0;
    for (j = 0; j < m; j++)
        var[j] = zstd[j] * zstd[j];
    if (real & F_RANGE)
        var[row++] += A.crange * A.crange * X[17];
    if (real & F_BARO)
        var[row++] += X[17];
    if (real & F_GPS)
        for (c = 0; c < 3; c++) {
            double h1 = bias ? 1.0 : 0.0;
            var[row++] += 1.0 * 1.0 * X[15 + c] + 2 * 1.0 * h1 * X[18 + c]
                          + h1 * h1 * X[21 + c];
        }
    nis(zp, w, n, m, z, var, out + 157);

    /* ---- the linear rows through the Kalman filters, then the flow ---- */
    for (i = 0; i < n; i++)
        ll[i] = 0.0;
    row = (flags & F_FLOW) ? 2 : 0;
    if (flags & F_RANGE) {
        linear_update(X, n, 2, A.crange, 0.0, z[row],
                      zstd[row] * zstd[row], ll);
        row++;
    }
    if (flags & F_BARO) {
        linear_update(X, n, 2, 1.0, 0.0, z[row], zstd[row] * zstd[row], ll);
        row++;
    }
    if (flags & F_GPS)
        for (c = 0; c < 3; c++, row++)
            linear_update(X, n, c, 1.0, bias ? 1.0 : 0.0, z[row],
                          zstd[row] * zstd[row], ll);
    if (flags & F_FLOW) {
        double s0 = zstd[0] * infl, s1 = zstd[1] * infl;
        predict_rows(X, NC, n, F_FLOW, 0, &A, zp);
        for (i = 0; i < n; i++) {
            double e0 = (z[0] - zp[i * 7]) / s0;
            double e1 = (z[1] - zp[i * 7 + 1]) / s1;
            ll[i] += -0.5 * (e0 * e0 + e1 * e1);
        }
    }

    /* ---- weights, estimate (the Kalman part on the position) ---- */
    out[156] = normalise(w, ll, n);
    moments(X, NC, w, n, att, att_std, out, out + 12);
    for (c = 0; c < 3; c++)
        out[12 + c * 13] += X[15 + c];

    out[159] = 0.0;
    if (!(out[156] < p[13]))
        return;

    /* ---- resampling: kernel moments, selection, Liu-West ---- */
    {
        int cols[9] = {0, 1, 2, 3, 4, 5, 12, 13, 14};
        int d = bias ? 9 : 6, r, ok = 1;
        double mu[9], C[81], L[81];
        if (h > 0.0) {
            for (r = 0; r < d; r++) {
                mu[r] = 0.0;
                for (i = 0; i < n; i++)
                    mu[r] += w[i] * X[i * NC + cols[r]];
            }
            for (j = 0; j < d * d; j++)
                C[j] = 0.0;
            for (i = 0; i < n; i++) {
                double e[9];
                for (r = 0; r < d; r++)
                    e[r] = X[i * NC + cols[r]] - mu[r];
                for (r = 0; r < d; r++)
                    for (c = 0; c < d; c++)
                        C[r * d + c] += e[r] * w[i] * e[c];
            }
            for (r = 0; r < d; r++)
                C[r * d + r] += 1e-12 + 1e-9 * C[r * d + r];
            /* Cholesky C = L L^T (lower); the diagonal's square root when
             * C is not positive definite (as the reference) */
            for (j = 0; j < d * d; j++)
                L[j] = 0.0;
            for (r = 0; r < d && ok; r++)
                for (c = 0; c <= r; c++) {
                    double s = C[r * d + c];
                    for (j = 0; j < c; j++)
                        s -= L[r * d + j] * L[c * d + j];
                    if (r == c) {
                        if (!(s > 0.0)) {
                            ok = 0;
                            break;
                        }
                        L[r * d + r] = sqrt(s);
                    } else {
                        L[r * d + c] = s / L[c * d + c];
                    }
                }
            if (!ok) {
                for (j = 0; j < d * d; j++)
                    L[j] = 0.0;
                for (r = 0; r < d; r++)
                    L[r * d + r] = sqrt(C[r * d + r] > 0.0 ? C[r * d + r]
                                                            : 0.0);
            }
        }
        systematic(X, NC, w, n, in[13], ll, Xold);
        if (h > 0.0) {
            double aa = sqrt(1.0 - h * h);
            for (i = 0; i < n; i++) {
                double *x = X + i * NC;
                const double *nz = pool + kernel_off + d * i;
                for (r = 0; r < d; r++) {
                    double s = 0.0;
                    for (c = 0; c <= r; c++)
                        s += nz[c] * L[r * d + c];
                    x[cols[r]] = mu[r] + aa * (x[cols[r]] - mu[r]) + h * s;
                }
            }
        }
        out[159] = 1.0;
    }
}

void pf_step(double *X, double *w, const double *pool, const double *p,
             const double *in, double *out, double *work, int n, int flags,
             long noise_off, long kernel_off)
{
    const double dt = p[0], infl = p[10], nu = p[12];
    const int student = p[11] != 0.0;
    const double *att = in + 1, *att_std = in + 7, *z = in + 14,
                 *zstd = in + 21;
    double *zp = work, *ll = work + 7 * n, *Xold = work + 8 * n;
    double var[7], scale[7];
    const Attitude A = attitude_terms(att, p, in[0]);
    const int real = (flags & F_PSEUDO) ? (flags & ~F_GPS) : flags;
    const int m = rows_of(real), mall = rows_of(flags);
    const int g0 = mall - ((flags & F_GPS) ? 3 : 0); /* GPS stacked last */
    int i, c, j;
    (void)kernel_off; /* the literal PF has no kernel */

    /* ---- predict: (3.16) with the IMU attitude, process noise ---- */
    for (i = 0; i < n; i++) {
        double *x = X + i * 12;
        const double *nz = pool + noise_off + 6 * i;
        for (c = 0; c < 3; c++) {
            x[c] += dt * x[3 + c];
            x[3 + c] += A.acc[c];
        }
        for (c = 0; c < 6; c++)
            x[6 + c] = att[c];
        for (c = 0; c < 6; c++)
            x[c] += p[3 + c] * nz[c];
    }

    /* ---- NIS of the real rows, likelihood (3.19)-(3.20) of all ---- */
    for (j = 0; j < mall; j++) {
        scale[j] = zstd[j] * infl;
        var[j] = scale[j] * scale[j];
    }
    predict_rows(X, 12, n, real, 0, &A, zp);
    nis(zp, w, n, m, z, var, out + 157);
    if (real != flags)
        predict_rows(X, 12, n, flags, 0, &A, zp);
    for (i = 0; i < n; i++) {
        double sq = 0.0, lg = 0.0;
        for (j = 0; j < mall; j++) {
            double r = (z[j] - zp[i * 7 + j]) / scale[j];
            if (student && j >= g0)
                lg += log1p(r * r / nu);
            else
                sq += r * r;
        }
        ll[i] = -0.5 * sq;
        if (student && (flags & F_GPS))
            ll[i] += -0.5 * (nu + 1.0) * lg;
    }

    /* ---- weights, estimate, resampling ---- */
    out[156] = normalise(w, ll, n);
    moments(X, 12, w, n, att, att_std, out, out + 12);
    out[159] = 0.0;
    if (out[156] < p[9]) {
        systematic(X, 12, w, n, in[13], ll, Xold);
        out[159] = 1.0;
    }
}
