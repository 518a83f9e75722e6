"""gps-fusion seeds -> RMSE and NEES of every fusion estimator, one JSON
line per seed (the measurements of the PF-consistency work).

    python bench/pf_consistency.py --seeds 0-9 --out /tmp/pf.jsonl \
        [--duration 300] [--set pf.kernel_bandwidth=0.3 ...]

Runs gps-fusion (no plots, no replay, one process) with the literal thesis
PF ``pf_literal`` registered beside the built-in estimators
(`uavlab.blocks.estimators.register`, in this process only): gps-fusion builds,
logs (``<est>_nis`` too) and scores every registered estimator. ``UAVLAB_NATIVE=0`` runs the PFs' numpy references instead
of their C kernels (compare the two ``--out`` files). Then prints Bar-Shalom's Monte-Carlo test
over the seeds (`uavlab.consistency.monte_carlo_nees`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import uavlab.blocks.estimators as be  # noqa: E402
import uavlab.scenarios.gps_fusion as sg  # noqa: E402
from uavlab import consistency as cons  # noqa: E402
from uavlab.metrics import position_errors, rmse  # noqa: E402
from uavlab.runner import run_scenario  # noqa: E402

KINDS = be.estimator_names() + ("pf_literal",)


def _pf_literal(request: be.EstimatorRequest):
    """The thesis PF (``pf.preset=literal``) on pf's stream."""
    return be.ESTIMATORS["pf"].make(dataclasses.replace(
        request, pf=dataclasses.replace(request.pf, preset="literal")))


def _register():
    """pf_literal joins the registered estimators gps-fusion builds."""
    if "pf_literal" not in be.ESTIMATORS:
        be.register("pf_literal", dataclasses.replace(
            be.ESTIMATORS["pf"], label="thesis PF", color="tab:olive",
            make=_pf_literal))


def seeds_of(text: str):
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def one_run(seed: int, duration: float, overrides) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        run_scenario(sg.SCENARIO, overrides=list(overrides), seed=seed,
                     duration=duration, out=tmp, plots=False, replay=False,
                     quiet=True)
        log = dict(np.load(Path(tmp) / "log.npz"))
        metrics = json.loads((Path(tmp) / "metrics.json").read_text())
    row = {"seed": seed,
           "realtime_factor": metrics.get("realtime_factor", {}).get(
               "value", float("nan"))}
    summary = cons.consistency_summary(log)
    for kind in KINDS:
        _, err = position_errors(log, kind)
        row[f"{kind}/rmse"] = rmse(err)
        for s in ("position", "velocity"):
            r = summary[kind][s]
            row[f"{kind}/{s}/nees"] = r["mean"]
            row[f"{kind}/{s}/n_eff"] = r["n_eff"]
            row[f"{kind}/{s}/inside"] = r["fraction_inside"]
            row[f"{kind}/{s}/above"] = r["fraction_above"]
        if "nis" in summary[kind]:
            row[f"{kind}/nis_ratio"] = summary[kind]["nis"]["ratio"]
            row[f"{kind}/nis_inside"] = summary[kind]["nis"][
                "fraction_inside"]
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    _register()
    rows = []
    for seed in seeds_of(args.seeds):
        row = one_run(seed, args.duration, args.overrides)
        rows.append(row)
        line = json.dumps(row)
        print(" ".join(f"{k.replace('/position/', '/p/')}="
                       f"{v:.3g}" for k, v in row.items()
                       if k == "seed" or k.endswith(("rmse", "p/nees"))
                       or "position/nees" in k), flush=True)
        if args.out:
            with open(args.out, "a") as f:
                f.write(line + "\n")
    runs = [{f"{k}/{s}": (r[f"{k}/{s}/nees"], r[f"{k}/{s}/n_eff"])
             for k in KINDS for s in ("position", "velocity")} for r in rows]
    for key, r in cons.monte_carlo_nees(runs).items():
        print(f"{key:24s} M={r['runs']} avg NEES {r['average']:.3g} "
              f"Bar-Shalom band {r['band'][0]:.2f}-{r['band'][1]:.2f} "
              f"{'IN' if r['consistent'] else 'OUT'}; N_eff band "
              f"{r['band_n_eff'][0]:.2f}-{r['band_n_eff'][1]:.2f} "
              f"{'IN' if r['consistent_n_eff'] else 'OUT'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
