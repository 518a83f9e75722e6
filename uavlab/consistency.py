"""Filter consistency from a run's log: NEES, NIS and their chi-square bands.

Pure numpy/scipy on the log dict (``log.npz`` groups), so any run with a
``truth`` group and estimator groups of the estimator contract
(`uavlab.blocks.logs.log_estimate`: ``<est>/{position, velocity, position_std,
velocity_std, valid}``) is checked alike.

NEES (normalised estimation error squared), per sample k:

    eps_k = e_k^T P_k^-1 e_k,    e_k = x_hat_k - x_k  (d = 3: position or
                                                       velocity)

With the contract's signals P_k is the *diagonal* of the filter's
covariance (``<est>/<signal>_std``): the cross-covariances between axes are
ignored. A log may carry the full 3x3 block as ``<est>_cov/<signal>`` (N x 9,
row-major); it is used when present. For the chapter-3 filters the
position-axis correlations are small (the axes are coupled only through
the attitude), so the diagonal NEES differs little.

A consistent filter has eps_k ~ chi2(d). Two summaries per run:

- the **per-sample band**: the fraction of samples inside the two-sided 95 %
  interval [chi2_d(0.025), chi2_d(0.975)]; a consistent filter has ~95 %
  inside (and, as important, as many above as below: the fraction above
  the band is reported too, an over-confident filter has far more than
  2.5 % there);
- the **time-averaged NEES** eps_bar = mean_k eps_k against the band
  chi2(N d)/N. Successive samples of one run are strongly correlated (the
  error of a filter at 20 Hz logging changes over seconds), so taking N as
  the sample count would give a band far too narrow. We use N_eff, the
  effective sample size N / tau_int, tau_int the integrated autocorrelation
  time of eps_k (1 + 2 sum rho_j, summed until the first negative
  autocorrelation, Geyer's initial-positive-sequence rule, at least 1), and
  report the band chi2(N_eff d)/N_eff. This is an approximation (the
  chi-square shape of a correlated average is not exact) that is honest
  about the width; the per-sample fraction needs no such correction.

NIS (normalised innovation squared): estimators that output ``nis`` (the
fusion filters of `uavlab.systems.estimators.fusion_system`: value and its degrees
of freedom per tick, real measurements only) are logged as
``<est>_nis/{nis, dof}``; each sample is checked against chi2(dof) (the
dof varies from tick to tick with the sensors that delivered) by its
chi-square CDF: a consistent filter's CDF values are uniform on [0, 1]
(95 % of them in [0.025, 0.975]). The mean NIS / mean dof is also given
(1 for a consistent filter).

Monte-Carlo (Bar-Shalom, Li, Kirubarajan 2001, 5.4.2): over M independent
runs, the ensemble average NEES at time k, (1/M) sum_i eps_k^i, is
chi2(M d)/M: ``monte_carlo_band``. For a sweep ``monte_carlo_nees``
averages the M runs' time-averaged NEES and tests it against chi2(M d)/M
(conservative: a time average varies less than one sample), and also
against the strict chi2(M' d)/M' with M' the summed effective sample
sizes (independent runs; inside a run the N_eff correction applies).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from uavlab.metrics import metric

SIGNALS = ("position", "velocity")
DOF = 3
CONFIDENCE = 0.95


# --- bands -----------------------------------------------------------------


def chi2_ppf(q, dof):
    """Quantile of chi2(``dof``): 2 P^-1(dof/2, q), P the regularised
    lower incomplete gamma function (what ``scipy.stats.chi2.ppf``
    computes, value for value, without importing ``scipy.stats``: ~0.5 s
    of every run's start-up). NaN unless dof > 0 and 0 <= q <= 1."""
    from scipy.special import gammaincinv

    q = np.asarray(q, float)
    dof = np.asarray(dof, float)
    ok = (dof > 0) & (q >= 0) & (q <= 1)
    out = 2.0 * gammaincinv(np.where(ok, dof, 1.0) / 2, np.where(ok, q, 0.5))
    return np.where(ok, out, np.nan)[()]


def chi2_cdf(x, dof):
    """CDF of chi2(``dof``) at ``x`` (0 below 0; ``scipy.stats.chi2.cdf``
    value for value). NaN unless dof > 0."""
    from scipy.special import chdtr

    x = np.asarray(x, float)
    dof = np.asarray(dof, float)
    ok = dof > 0
    out = chdtr(np.where(ok, dof, 1.0), np.maximum(x, 0.0))
    return np.where(ok, out, np.nan)[()]


def chi2_band(dof: float, samples: float = 1.0,
              confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Two-sided ``confidence`` interval of the average of ``samples``
    independent chi2(``dof``) variables: chi2(samples dof)/samples."""
    a = 0.5 * (1.0 - confidence)
    k = float(samples) * float(dof)
    return (float(chi2_ppf(a, k)) / samples,
            float(chi2_ppf(1.0 - a, k)) / samples)


def monte_carlo_band(runs: int, dof: int = DOF,
                     confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Bar-Shalom's band of the M-run average NEES (or NIS) at one time:
    chi2(M d)/M, two-sided."""
    return chi2_band(dof, runs, confidence)


def integrated_autocorrelation_time(x) -> float:
    """tau_int = 1 + 2 sum_j rho_j of the series ``x``, the sum stopped at
    the first negative pair (Geyer's initial positive sequence); >= 1."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    n = len(x)
    if n < 4:
        return 1.0
    x = x - x.mean()
    var = float(x @ x)
    if var <= 0.0:
        return 1.0
    m = 1 << int(math.ceil(math.log2(2 * n)))
    f = np.fft.rfft(x, m)
    acf = np.fft.irfft(f * np.conj(f), m)[:n] / var
    tau = 1.0
    # pairs Gamma_j = rho_{2j} + rho_{2j+1} (j >= 1 adds 2 Gamma_j)
    for j in range(1, n // 2):
        g = acf[2 * j - 1] + acf[2 * j]
        if g < 0.0:
            break
        tau += 2.0 * g
    return max(1.0, float(tau))


def effective_sample_size(x) -> float:
    """N / tau_int of the finite samples of ``x``."""
    x = np.asarray(x, float)
    n = int(np.isfinite(x).sum())
    return n / integrated_autocorrelation_time(x) if n else 0.0


# --- NEES ------------------------------------------------------------------


def _interp(t_from, values, t_to):
    values = np.asarray(values, float)
    return np.column_stack([np.interp(t_to, t_from, values[:, i])
                            for i in range(values.shape[1])])


def has_estimate(log, group: str, signal: str = "position") -> bool:
    return (f"{group}/{signal}" in log and f"{group}/{signal}_std" in log
            and f"{group}/t" in log)


def estimator_groups(log, truth: str = "truth") -> list[str]:
    """Groups with ``position``/``position_std`` (and so a NEES), not the
    truth itself, in log order."""
    groups = []
    for key in log:
        g, _, name = key.rpartition("/")
        if name == "position_std" and g != truth and g not in groups \
                and has_estimate(log, g):
            groups.append(g)
    return groups


def nees(log, group: str, truth: str = "truth",
         signal: str = "position") -> tuple[np.ndarray, np.ndarray]:
    """Times of ``group`` and the NEES of its ``signal`` (d = 3) against
    ``truth``'s, interpolated at those times.

    P is ``<group>_cov/<signal>`` (N x 9) when logged, else the diagonal
    from ``<group>/<signal>_std``. Samples flagged invalid, or with a
    non-finite or zero std, are NaN.
    """
    t = np.asarray(log[f"{group}/t"], float)
    est = np.asarray(log[f"{group}/{signal}"], float)
    n = min(len(t), len(est))
    t, est = t[:n], est[:n]
    ref = _interp(log[f"{truth}/t"], log[f"{truth}/{signal}"], t)
    e = est - ref
    cov_key = f"{group}_cov/{signal}"
    if cov_key in log:
        P = np.asarray(log[cov_key], float)[:n].reshape(-1, 3, 3)
        out = np.full(n, np.nan)
        ok = np.all(np.isfinite(P.reshape(n, 9)), axis=1) & \
            np.all(np.isfinite(e), axis=1)
        if ok.any():
            sol = np.linalg.solve(P[ok], e[ok][:, :, None])[:, :, 0]
            out[ok] = np.einsum("ij,ij->i", e[ok], sol)
    else:
        std = np.asarray(log[f"{group}/{signal}_std"], float)[:n]
        with np.errstate(divide="ignore", invalid="ignore"):
            r = e / std
        out = np.einsum("ij,ij->i", r, r)
        out[~np.all(np.isfinite(r), axis=1)] = np.nan
    valid_key = f"{group}/valid"
    if valid_key in log:
        v = np.asarray(log[valid_key], float)[:n]
        out[~(v > 0.5)] = np.nan
    return t, out


def nees_summary(eps, dof: int = DOF, confidence: float = CONFIDENCE,
                 skip: int = 0) -> dict:
    """Per-run statistics of a NEES (or NIS of fixed dof) series.

    ``skip`` first samples are left out (the initial transient). Returns
    mean, median, the per-sample band and the fraction inside / above it,
    tau_int, N_eff, the N_eff-corrected band of the mean and whether the
    mean is inside it.
    """
    eps = np.asarray(eps, float)[skip:]
    eps = eps[np.isfinite(eps)]
    lo, hi = chi2_band(dof, 1, confidence)
    if len(eps) == 0:
        return {"samples": 0}
    tau = integrated_autocorrelation_time(eps)
    n_eff = len(eps) / tau
    mlo, mhi = chi2_band(dof, n_eff, confidence)
    mean = float(eps.mean())
    return {
        "samples": int(len(eps)),
        "dof": dof,
        "mean": mean,
        "median": float(np.median(eps)),
        "band": (lo, hi),
        "fraction_inside": float(np.mean((eps >= lo) & (eps <= hi))),
        "fraction_above": float(np.mean(eps > hi)),
        "tau_int": tau,
        "n_eff": n_eff,
        "mean_band": (mlo, mhi),
        "consistent": bool(mlo <= mean <= mhi),
    }


# --- NIS -------------------------------------------------------------------


def nis(log, group: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, nis, dof) of ``<group>_nis`` (samples with dof 0 dropped)."""
    g = f"{group}_nis"
    t = np.asarray(log[f"{g}/t"], float)
    v = np.asarray(log[f"{g}/nis"], float)
    d = np.asarray(log[f"{g}/dof"], float)
    n = min(len(t), len(v), len(d))
    ok = (d[:n] > 0) & np.isfinite(v[:n])
    return t[:n][ok], v[:n][ok], d[:n][ok]


def nis_summary(values, dofs, confidence: float = CONFIDENCE,
                skip: int = 0) -> dict:
    """NIS of varying dof: fraction of chi-square CDFs inside the two-sided
    band, above it, and mean NIS / mean dof (1 when consistent)."""
    v = np.asarray(values, float)[skip:]
    d = np.asarray(dofs, float)[skip:]
    if len(v) == 0:
        return {"samples": 0}
    u = chi2_cdf(v, d)
    a = 0.5 * (1.0 - confidence)
    ratio = float(v.sum() / d.sum())
    # band of the ratio: chi2(sum d)/sum d, N_eff-corrected as the NEES
    tau = integrated_autocorrelation_time(v / d)
    scale = len(v) / tau / len(v)
    lo, hi = chi2_band(1.0, float(d.sum()) * scale, confidence)
    return {"samples": int(len(v)), "mean_dof": float(d.mean()),
            "ratio": ratio, "ratio_band": (lo, hi),
            "fraction_inside": float(np.mean((u >= a) & (u <= 1 - a))),
            "fraction_above": float(np.mean(u > 1 - a)),
            "tau_int": tau, "consistent": bool(lo <= ratio <= hi)}


# --- per run: metrics and plot ---------------------------------------------


def _skip_samples(t, settle_s: float) -> int:
    return int(np.searchsorted(t, t[0] + settle_s)) if len(t) else 0


def consistency_summary(log, truth: str = "truth", settle_s: float = 5.0,
                        confidence: float = CONFIDENCE) -> dict:
    """{estimator: {"position": nees_summary, "velocity": ..., "nis": ...}}
    for every estimator group of ``log`` (empty without a truth group)."""
    if f"{truth}/t" not in log:
        return {}
    out = {}
    for g in estimator_groups(log, truth):
        entry = {}
        for s in SIGNALS:
            if not has_estimate(log, g, s) or f"{truth}/{s}" not in log:
                continue
            t, eps = nees(log, g, truth, s)
            entry[s] = nees_summary(eps, DOF, confidence,
                                    _skip_samples(t, settle_s))
        if f"{g}_nis/nis" in log:
            t, v, d = nis(log, g)
            entry["nis"] = nis_summary(v, d, confidence,
                                       _skip_samples(t, settle_s))
        out[g] = entry
    return out


def consistency_metrics(log, truth: str = "truth", settle_s: float = 5.0,
                        confidence: float = CONFIDENCE) -> dict:
    """metrics.json entries (`uavlab.metrics.metric`) per estimator:
    ``<est>_nees_<signal>`` (time-averaged NEES, with its N_eff band and
    the fraction of samples inside the per-sample band in the note),
    ``<est>_nees_<signal>_inside`` (that fraction; 0.95 when consistent),
    ``<est>_nees_<signal>_consistent`` (1/0: the mean inside its band) and,
    where logged, ``<est>_nis`` (mean NIS / mean dof) and
    ``<est>_nis_inside``."""
    out = {}
    for g, entry in consistency_summary(log, truth, settle_s,
                                        confidence).items():
        for s in SIGNALS:
            r = entry.get(s)
            if not r or not r.get("samples"):
                continue
            lo, hi = r["mean_band"]
            plo, phi = r["band"]
            out[f"{g}_nees_{s}"] = metric(
                r["mean"], "", thesis=None,
                note=(f"time-averaged {s} NEES (d=3, diagonal std); 95 % "
                      f"band of the mean [{lo:.2f}, {hi:.2f}] with N_eff "
                      f"{r['n_eff']:.0f} of {r['samples']} samples; "
                      f"{100 * r['fraction_inside']:.0f} % of samples in "
                      f"[{plo:.2f}, {phi:.2f}], "
                      f"{100 * r['fraction_above']:.0f} % above"))
            out[f"{g}_nees_{s}_inside"] = metric(
                r["fraction_inside"], "",
                note="fraction of samples in the per-sample 95 % band "
                     "(0.95 when consistent)")
            out[f"{g}_nees_{s}_consistent"] = metric(
                1.0 if r["consistent"] else 0.0, "",
                note="1: time-averaged NEES inside its N_eff band")
        r = entry.get("nis")
        if r and r.get("samples"):
            lo, hi = r["ratio_band"]
            out[f"{g}_nis"] = metric(
                r["ratio"], "",
                note=(f"sum NIS / sum dof (1 when consistent; band "
                      f"[{lo:.2f}, {hi:.2f}]), mean dof "
                      f"{r['mean_dof']:.1f}, "
                      f"{100 * r['fraction_inside']:.0f} % of ticks inside "
                      f"their chi2(dof) 95 % band"))
            out[f"{g}_nis_inside"] = metric(r["fraction_inside"], "")
    return out


NEES_FLOOR = 1e-3  # plotted floor: a near-zero error (the known take-off
#                    point) would stretch the log axis over decades


def plot_consistency(log, folder, truth: str = "truth",
                     confidence: float = CONFIDENCE):
    """``plots/consistency.png`` under ``folder`` (a run folder; ``folder``
    itself when it is named ``plots``): position and velocity NEES of every
    estimator against time, log scale, with the per-sample 95 % band;
    None when the log has no truth or no estimator."""
    from uavlab.plotting import figure, save

    if f"{truth}/t" not in log:
        return None
    groups = estimator_groups(log, truth)
    if not groups:
        return None
    folder = Path(folder)
    if folder.name != "plots":
        folder = folder / "plots"
    folder.mkdir(parents=True, exist_ok=True)
    lo, hi = chi2_band(DOF, 1, confidence)
    fig, axes = figure(2, 1, size=(8.0, 6.0), sharex=True)
    for i, s in enumerate(SIGNALS):
        ax = axes[i, 0]
        ax.axhspan(lo, hi, color="0.85", lw=0, zorder=0,
                   label=f"95 % band chi2({DOF})")
        for g in groups:
            if not has_estimate(log, g, s):
                continue
            t, eps = nees(log, g, truth, s)
            r = nees_summary(eps)
            ax.plot(t, np.maximum(eps, NEES_FLOOR), lw=0.7,
                    label=f"{g} (mean {r.get('mean', float('nan')):.3g}, "
                          f"{100 * r.get('fraction_inside', 0):.0f} % in)")
        ax.axhline(DOF, color="k", lw=0.6, ls="--")
        ax.set_yscale("log")
        ax.set_ylim(bottom=NEES_FLOOR)
        ax.set_ylabel(f"{s} NEES (floor {NEES_FLOOR:g})")
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="upper left", ncol=2)
    axes[0, 0].set_title("Filter consistency: NEES vs the 95 % chi-square "
                         "band (diagonal std)")
    axes[1, 0].set_xlabel("time [s]")
    return save(fig, folder, "consistency")


# --- sweeps ----------------------------------------------------------------


def run_nees_averages(log, truth: str = "truth",
                      settle_s: float = 5.0) -> dict:
    """What a sweep keeps of one run: {"<est>/<signal>": (mean NEES,
    N_eff)}; small enough for results.json."""
    out = {}
    for g, entry in consistency_summary(log, truth, settle_s).items():
        for s in SIGNALS:
            r = entry.get(s)
            if r and r.get("samples"):
                out[f"{g}/{s}"] = (r["mean"], r["n_eff"])
    return out


def _is_log(r) -> bool:
    return any(str(k).endswith("/t") for k in r)


def monte_carlo_nees(runs, dof: int = DOF,
                     confidence: float = CONFIDENCE) -> dict:
    """Bar-Shalom's Monte-Carlo test over a sweep.

    ``runs``: a list of logs (dicts with ``<group>/t`` keys), or of per-run
    averages as returned by `run_nees_averages` ({"<est>/<signal>": (mean,
    n_eff)}) or plain {key: mean}. For each key the M-run average of the
    runs' time-averaged NEES is compared with Bar-Shalom's band
    chi2(M d)/M (``band``, ``consistent``): each run counted as one
    chi2(d) sample, which is conservative for time averages (their spread
    is smaller than one sample's). ``band_n_eff``/``consistent_n_eff``:
    the strict band chi2(M' d)/M', M' the sum of the runs' effective
    sample sizes (when given).
    Returns {key: {"runs", "average", "band", "consistent", "band_n_eff",
    "consistent_n_eff", "per_run"}}.
    """
    per_run = [run_nees_averages(r) if _is_log(r) else r for r in runs]
    keys = []
    for r in per_run:
        for k in r:
            if k not in keys:
                keys.append(k)
    out = {}
    for k in keys:
        vals = [r[k] for r in per_run if k in r]
        means = np.array([v[0] if isinstance(v, (tuple, list)) else v
                          for v in vals], float)
        effs = np.array([v[1] if isinstance(v, (tuple, list)) else 1.0
                         for v in vals], float)
        ok = np.isfinite(means)
        means, effs = means[ok], effs[ok]
        m = len(means)
        if m == 0:
            continue
        avg = float(means.mean())
        lo, hi = monte_carlo_band(m, dof, confidence)
        elo, ehi = chi2_band(dof, float(effs.sum()), confidence)
        out[k] = {"runs": m, "average": avg, "band": (lo, hi),
                  "consistent": bool(lo <= avg <= hi),
                  "band_n_eff": (elo, ehi),
                  "consistent_n_eff": bool(elo <= avg <= ehi),
                  "per_run": means.tolist()}
    return out
