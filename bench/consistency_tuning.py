"""Offline consistency tuning of the chapter-3 filters on recorded inputs.

    python bench/consistency_tuning.py --seeds 0-9 [--duration 300] \
        [--kinds bias_ekf,pf_bias] [--set bias_ekf.position_noise_std=0.01]

The filters that do not close the loop (with ``estimator=ekf``: the bias
EKF, the PFs) do not change the flown path, so their inputs can be recorded
once per seed and the numpy cores replayed with other parameters in
seconds. ``record`` builds the gps-fusion diagram with the EKF alone (the
feedback filter; the others are not needed to fly) and a tap that reads,
at the filters' own tick (the same period and phase, a discrete update, so
it sees what the estimators see), every port of the estimator contract and
the true state; the rows are cached in ``--cache`` (``<seed>_<T>.npz``).
``replay`` runs the adapter's bookkeeping of
`uavlab.systems.estimators.fusion_system` (the (3.12) blocks, new samples, the
(3.15) pseudo-fix) and one filter core on them, and returns the errors,
covariances and innovations; the table gives, per filter, the position
RMSE (max over the seeds), the time-averaged position and velocity NEES
(also per axis; each run after the 5 s settle, then averaged over the
seeds, with Bar-Shalom's M-run band `uavlab.consistency.monte_carlo_band`)
and the NIS per dof, also per measurement block (``--blocks``).

Replaying the EKF with the defaults reproduces the in-loop EKF (``--check``
compares it with the recorded EKF estimate: 0 difference).

Measured (300 s, estimator=ekf, the defaults of this commit; band: the
20-run Monte-Carlo band chi2(60)/20 = [2.02, 4.16] of the seed-averaged
time-mean NEES):

    seeds 100-119 (held out)  max RMSE  position NEES  velocity  NIS/dof
    bias_ekf                  0.40 m    3.01 (in)      3.62 (in)  0.91
    pf_bias                   0.81 m    3.22 (in)      2.82 (in)  0.88

pf_bias per axis: position 1.65/0.62/0.96, velocity 0.94/0.80/1.08
(x/y/z). With its previous process noise (0.02 m/sqrt(s), 0.3
m/s^2/sqrt(Hz) on every velocity axis) pf_bias gave 0.59 m, 2.68, 1.78
(lo: 0.73/0.75/0.31 per axis), 0.82 on the same seeds; its own
horizontal/vertical acceleration noise (0.2 / 0.08) and 0.025 m/sqrt(s)
fix the velocity at the price of a larger worst-seed error. The same
change on the white-GPS ``pf`` (which wanders with the GPS by design:
position NEES ~1200, max RMSE 5.8 m) moves its velocity NEES on these
seeds from 1.78 (0.75/0.71/0.32) to 2.87 (0.94/0.81/1.12), NIS/dof 0.86.

On tuning seeds 0-9 the bias EKF gave 3.29 / 3.53 / 0.94 (max RMSE 0.54 m;
before: position 0.9-1.1 on seeds 0-2, 3.6 on seed 3, velocity 1.58,
NIS/dof 3.6 with the Euler-rate block at ~10); pf_bias 3.07 / 2.75 / 0.98
(max RMSE 0.73 m; velocity 0.92/0.80/1.04 per axis; with 0.02 m/sqrt(s)
the position NEES was 4.58; a horizontal 0.17 put seed 4 at 1.06 m;
0.15 / 0.04, the bias EKF's, made both over-confident, 17.7 / 13.2 with a
vertical-velocity NEES of 10.7 and a worst seed at 1.96 m).

Parameters are set with
``--set <part>.<field>=<value>``, part one of ``fusion`` (FusionParams,
all filters), ``bias_ekf`` (BiasEkfParams), ``pf`` (ParticleFilterParams).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import LeafSystem

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import uavlab.blocks.estimators as be  # noqa: E402
import uavlab.diagrams.gps_fusion as dg  # noqa: E402
from uavlab.consistency import monte_carlo_band  # noqa: E402
from uavlab.scenarios.gps_fusion import GpsFusionConfig  # noqa: E402
from uavlab.systems.estimators.fusion_model import (  # noqa: E402
    BLOCK_SIZE,
    PLANT_FROM_THESIS,
    yaw_rows,
)
from uavlab.systems.estimators.fusion_system import Measurements  # noqa: E402

PORTS = (("thrust_torque", 4), ("imu_rpy", 3), ("imu_euler_rates", 3),
         ("optic_flow", 2), ("altitude", 1), ("altitude_valid", 1),
         ("barometer", 1), ("position_fix", 3), ("position_fix_valid", 1))
COLS = {}
_c = 1
for _name, _n in PORTS:
    COLS[_name] = slice(_c, _c + _n)
    _c += _n
COLS["truth"] = slice(_c, _c + 12)
COLS["ekf"] = slice(_c + 12, _c + 24)  # the in-loop EKF's estimate
WIDTH = _c + 24
SETTLE_S = 5.0


class InputTap(LeafSystem):
    """Reads the contract's inputs, the truth and the feedback estimate at
    the filters' tick into ``rows`` (a bench probe, not a model)."""

    def __init__(self, period, phase):
        super().__init__()
        self.rows = []
        self._ports = [self.DeclareVectorInputPort(n, k) for n, k in PORTS]
        self._truth = self.DeclareVectorInputPort("truth", 12)
        self._ekf = self.DeclareVectorInputPort("ekf", 12)
        self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, phase, self._tap)

    def _tap(self, context, discrete_state):
        row = [context.get_time()]
        for p in self._ports:
            row += (p.Eval(context).tolist() if p.HasValue(context)
                    else [math.nan] * p.size())
        row += self._truth.Eval(context).tolist()
        row += self._ekf.Eval(context).tolist()
        self.rows.append(row)


def _ekf_only(c):
    """gps-fusion's diagram as `c` builds it with the feedback EKF alone
    (the other filters do not change the flown path)."""
    return dg.build_gps_fusion(c, estimators=("ekf",))


def record(seed: int, duration: float, cache: Path) -> np.ndarray:
    """The tap's rows (ticks x WIDTH) of gps-fusion seed ``seed``
    (estimator=ekf, the scenario's defaults), cached."""
    path = cache / f"{seed}_{duration:g}.npz"
    if path.exists():
        return np.load(path)["rows"]
    c = dataclasses.replace(GpsFusionConfig(), seed=seed, duration=duration)
    h = _ekf_only(c)
    b, s = h.builder, h.sensors
    tap = b.AddNamedSystem("tap", InputTap(c.fusion.period, c.fusion.phase_s))
    for name, _ in PORTS:
        if name in s.outputs:
            b.Connect(s.outputs[name], tap.GetInputPort(name))
    b.Connect(h.plant.GetOutputPort("state"), tap.GetInputPort("truth"))
    b.Connect(h.estimators["ekf"]["estimated_state"], tap.GetInputPort("ekf"))
    diagram = b.Build()
    sim = Simulator(diagram)
    sim.Initialize()
    sim.AdvanceTo(duration)
    rows = np.array(tap.rows)
    cache.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, rows=rows)
    return rows


def sensor_params(seed: int = 0):
    """The sensors' declared parameters (the estimators' noise models read
    them) and the initial state, as gps-fusion builds them."""
    c = dataclasses.replace(GpsFusionConfig(), seed=seed)
    h = _ekf_only(c)
    ekf = h.estimators["ekf"].system("estimator")
    x0 = ekf.chi0[PLANT_FROM_THESIS]
    return c, h.sensors.params, x0


# --- the adapter's bookkeeping, on rows ------------------------------------


def gather(system, row, memo, est):
    """`FusionEstimatorSystem.gather` on a recorded row: (meas, memo)."""
    std = system._std
    new = list(memo)
    blocks, z, s = [], [], []
    rpy = row[COLS["imu_rpy"]].tolist()
    if math.isfinite(sum(rpy)):
        blocks.append("rpy")
        z += rpy
        s += std["rpy"]
    rates = row[COLS["imu_euler_rates"]].tolist()
    if math.isfinite(sum(rates)):
        blocks.append("rates")
        z += rates
        s += std["rates"]
    t = float(row[0])
    idx = [math.floor(t / p + 1e-9) for p in system._periods]
    if idx[0] > memo[0]:
        new[0] = idx[0]
        flow = row[COLS["optic_flow"]].tolist()
        if math.isfinite(sum(flow)):
            f = system.noise.block_std("flow", float(est[2]))[0]
            blocks.append("flow")
            z += flow
            s += [f, f]
    if idx[1] > memo[1]:
        new[1] = idx[1]
        alt = float(row[COLS["altitude"]][0])
        v = float(row[COLS["altitude_valid"]][0])
        ok = (not math.isfinite(v)) or v > 0.5
        if ok and math.isfinite(alt):
            blocks.append("range")
            z.append(alt)
            s += std["range"]
    baro = float(row[COLS["barometer"]][0])
    if idx[2] > memo[2] and math.isfinite(baro):
        new[2] = idx[2]
        blocks.append("baro")
        z.append(baro)
        s += std["baro"]
    fresh = False
    if idx[3] > memo[3]:
        new[3] = idx[3]
        gps = row[COLS["position_fix"]].tolist()
        fresh = (math.isfinite(sum(gps))
                 and row[COLS["position_fix_valid"]][0] > 0.5)
    if fresh:
        new[4:7] = gps
        blocks.append("gps")
        z += gps
        s += std["gps"]
    elif system.params.gps_between_fixes == "dead_reckoning" and \
            math.isfinite(sum(memo[4:7])):
        dt = system.dt
        anchor = [memo[4] + dt * est[6], memo[5] + dt * est[7],
                  memo[6] + dt * est[8]]
        new[4:7] = anchor
        blocks.append("gps")
        z += anchor
        s += std["gps"]
    return Measurements(tuple(blocks), np.array(z), np.array(s),
                        pseudo_fix=("gps" in blocks and not fresh)), new


def _real(meas):
    if meas.pseudo_fix:
        return (tuple(b for b in meas.blocks if b != "gps"), meas.z[:-3],
                meas.std[:-3])
    return meas.blocks, meas.z, meas.std


def _block_nis(y, S, blocks, out):
    """Each block's own NIS (its rows of y against its block of S)."""
    row = 0
    for b in blocks:
        n = BLOCK_SIZE[b]
        sl = slice(row, row + n)
        v = float(y[sl] @ np.linalg.solve(S[sl, sl], y[sl]))
        acc = out.setdefault(b, [0.0, 0])
        acc[0] += v
        acc[1] += n
        row += n


def measurements(system, rows):
    """The tick's (3.12) blocks of a filter on real fixes only (no (3.15)
    pseudo-fix) and a flow noise that does not grow with height: they do
    not depend on the estimate, so they are gathered once for a seed."""
    assert system.params.gps_between_fixes == "skip"
    assert system.noise.flow_per_m == 0.0
    memo = [-1.0] * 4 + [math.nan] * 3
    out = []
    for row in rows:
        meas, memo = gather(system, row, memo, np.zeros(12))
        out.append(meas)
    return out


def replay(system, rows, block_stats=None, meas_list=None):
    """Runs ``system``'s filter (a fusion estimator built by
    `uavlab.blocks.estimators.make_fusion_estimator`) on ``rows``.

    Returns a dict of arrays at the ticks: ``t``, ``x`` (plant order 12),
    ``std`` (12), ``P`` (the 12x12 covariance, plant order, position and
    velocity blocks only: (n, 2, 3, 3)), ``nis``, ``dof``."""
    n = len(rows)
    model = system.model
    memo = [-1.0] * 4 + [math.nan] * 3
    est = system.chi0[PLANT_FROM_THESIS].copy()
    hover = (model.mass * model.gravity, np.zeros(3))
    is_pf = hasattr(system, "pf")
    if is_pf:
        core = system.core
        X = core.initial_particles(system.chi0, system.params.initial_std())
        w = np.full(system.pf.particles, 1.0 / system.pf.particles)
    else:
        core = system.core
        chi, P = system._initial_filter()
    xs = np.empty((n, 12))
    pv = np.empty((n, 2, 3, 3))
    nis = np.full(n, np.nan)
    dof = np.zeros(n)
    for k in range(n):
        row = rows[k]
        tt = row[COLS["thrust_torque"]]
        if math.isfinite(float(tt.sum())):
            thrust, gamma = model.inputs(tt)
        else:
            thrust, gamma = hover
        if meas_list is not None:
            meas = meas_list[k]
        else:
            meas, memo = gather(system, row, memo, est)
        if is_pf:
            X, w, mean, cov, _ = core.step(X.copy(), w, thrust, gamma, meas,
                                           k)
            v, d = core.last_nis
            nis[k], dof[k] = v, d
            chi12, P12 = mean, cov
        else:
            chi_p, P_p = core.predict(chi, P, thrust, gamma)
            blocks, z, s = _real(meas)
            if blocks:
                z_pred, H = model.h(chi_p, blocks)
                y = z - z_pred
                for r in yaw_rows(blocks):
                    y[r] = math.remainder(y[r], 2.0 * math.pi)
                S = H @ P_p @ H.T
                S.flat[::len(y) + 1] += s ** 2
                nis[k] = float(y @ np.linalg.solve(S, y))
                dof[k] = len(y)
                if block_stats is not None and row[0] >= SETTLE_S:
                    _block_nis(y, S, blocks, block_stats)
            chi_new, P_new = core.update(chi_p, P_p, meas)
            if math.isfinite(float(chi_new.sum()) + float(P_new.sum())):
                chi, P = chi_new, P_new
            chi12, P12 = chi[:12], P[:12, :12]
        est = chi12[PLANT_FROM_THESIS]
        xs[k] = est
        pv[k, 0] = P12[0:3, 0:3]
        pv[k, 1] = P12[3:6, 3:6]
    return {"t": rows[:, 0], "x": xs, "P": pv, "nis": nis, "dof": dof}


def run_stats(out, rows) -> dict:
    """RMSE (all ticks) and, after the settle time, the time-averaged
    diagonal NEES of position and velocity, the NIS ratio and the fraction
    of ticks inside their chi2(dof) 95 % band."""
    from scipy.stats import chi2
    truth = rows[:, COLS["truth"]]
    t = out["t"]
    keep = t >= SETTLE_S
    e_p = out["x"][:, 0:3] - truth[:, 0:3]
    e_v = out["x"][:, 6:9] - truth[:, 6:9]
    res = {"rmse": float(np.sqrt(np.mean(np.sum(e_p ** 2, axis=1))))}
    for name, e, i in (("pos", e_p, 0), ("vel", e_v, 1)):
        var = np.diagonal(out["P"][:, i], axis1=1, axis2=2)
        eps = np.sum(e * e / var, axis=1)
        res[f"nees_{name}"] = float(np.nanmean(eps[keep]))
        for j, ax in enumerate("xyz"):
            res[f"nees_{name}_{ax}"] = float(np.nanmean(
                (e[:, j] ** 2 / var[:, j])[keep]))
    v, d = out["nis"][keep], out["dof"][keep]
    ok = np.isfinite(v) & (d > 0)
    res["nis"] = float(v[ok].sum() / d[ok].sum())
    cdf = chi2.cdf(v[ok], d[ok])
    res["nis_inside"] = float(np.mean((cdf > 0.025) & (cdf < 0.975)))
    return res


# --- building the filters with candidate parameters ------------------------


def make(kind, config, params, x0, seed, overrides):
    """The estimator ``kind`` with ``overrides`` ({part: {field: value}})
    applied to the scenario's fusion / pf / bias_ekf parameters."""
    fusion = dataclasses.replace(config.fusion, **overrides.get("fusion", {}))
    pf = dataclasses.replace(config.pf, **overrides.get("pf", {}))
    kw = dict(body=be.RigidBody.of(config.quadrotor), sensor_params=params,
              fusion=fusion, pf=pf, initial_state=x0, run_seed=seed)
    if "bias_ekf" in overrides and hasattr(be, "BiasEkfParams"):
        kw["bias_ekf"] = dataclasses.replace(be.BiasEkfParams(),
                                             **overrides["bias_ekf"])
    if kind == "pf_literal":
        kw["pf"] = dataclasses.replace(pf, preset="literal")
        kind = "pf"
    return be.make_fusion_estimator(kind, **kw)


def parse_sets(items) -> dict:
    out = {}
    for item in items:
        key, _, value = item.partition("=")
        part, _, field = key.partition(".")
        try:
            v = float(value)
        except ValueError:
            v = None if value in ("null", "None") else value
        out.setdefault(part, {})[field] = v
    return out


def seeds_of(text: str):
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def evaluate(kinds, seeds, duration, cache, overrides, blocks=False,
             check=False, verbose=True):
    """{kind: [run_stats per seed]} (and the block NIS if ``blocks``)."""
    config, params, x0 = sensor_params()
    table = {k: [] for k in kinds}
    bstats = {k: {} for k in kinds}
    for seed in seeds:
        t0 = time.time()
        rows = record(seed, duration, cache)
        t_rec = time.time() - t0
        for kind in kinds:
            system = make(kind, config, params, x0, seed, overrides)
            out = replay(system, rows, bstats[kind] if blocks else None)
            r = run_stats(out, rows)
            if check and kind == "ekf":
                r["check"] = float(np.max(np.abs(
                    out["x"][:-1] - rows[1:, COLS["ekf"]])))
            table[kind].append(r)
        if verbose:
            print(f"seed {seed} ({t_rec:.0f} s record, "
                  f"{time.time() - t0 - t_rec:.0f} s replay): " + "; ".join(
                      f"{k} rmse {table[k][-1]['rmse']:.3f} nees "
                      f"{table[k][-1]['nees_pos']:.2f}/"
                      f"{table[k][-1]['nees_vel']:.2f} nis "
                      f"{table[k][-1]['nis']:.2f}" for k in kinds),
                  flush=True)
    return table, bstats


def print_table(table, bstats=None):
    lo, hi = monte_carlo_band(len(next(iter(table.values()))))
    print(f"{'filter':12s} {'max RMSE':>9s} {'pos NEES':>9s} "
          f"{'vel NEES':>9s} {'NIS/dof':>8s} {'NIS in':>7s}   "
          f"M-run band [{lo:.2f}, {hi:.2f}]")
    for kind, rs in table.items():
        m = {k: float(np.mean([r[k] for r in rs])) for k in rs[0]}
        mx = max(r["rmse"] for r in rs)

        def tag(v):
            return "in" if lo <= v <= hi else ("lo" if v < lo else "HI")
        print(f"{kind:12s} {mx:9.3f} {m['nees_pos']:7.2f}"
              f"{tag(m['nees_pos']):>2s} {m['nees_vel']:7.2f}"
              f"{tag(m['nees_vel']):>2s} {m['nis']:8.2f}"
              f" {m['nis_inside']:7.2f}"
              f"   pos x/y/z {m['nees_pos_x']:.2f}/{m['nees_pos_y']:.2f}/"
              f"{m['nees_pos_z']:.2f}"
              f"   vel x/y/z {m['nees_vel_x']:.2f}/{m['nees_vel_y']:.2f}/"
              f"{m['nees_vel_z']:.2f}"
              + (f"   ekf check {max(r['check'] for r in rs):.1e}"
                 if "check" in rs[0] else ""))
        if bstats and bstats.get(kind):
            print("    per block NIS/dof: " + ", ".join(
                f"{b} {v[0] / v[1]:.2f}" for b, v in bstats[kind].items()))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--kinds", default="ekf,bias_ekf,pf_bias")
    ap.add_argument("--set", action="append", default=[], dest="sets")
    ap.add_argument("--cache", default="/tmp/uavlab_consistency")
    ap.add_argument("--blocks", action="store_true",
                    help="NIS per measurement block (Gaussian filters)")
    ap.add_argument("--check", action="store_true",
                    help="compare the replayed EKF with the in-loop one")
    args = ap.parse_args(argv)
    table, bstats = evaluate(args.kinds.split(","), seeds_of(args.seeds),
                             args.duration, Path(args.cache),
                             parse_sets(args.sets), args.blocks, args.check)
    print_table(table, bstats)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
