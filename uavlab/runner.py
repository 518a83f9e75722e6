"""Running a scenario end to end and writing its run folder.

A run folder (``runs/<scenario>/<stamp>/`` or ``--out``) holds
``config.yaml``, ``log.npz``, ``log.mat``, ``metrics.json``, ``plots/*.png``
and ``replay.html`` (see DESIGN.md, "A run's outputs").
"""

from __future__ import annotations

import importlib
import json
import math
import pkgutil
import re
import sys
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np
import yaml

from uavlab.config import ConfigError, load_config, to_dict
from uavlab.scenario import Scenario, Session
from uavlab.simulate import SimulationDiverged, check_state, simulate


def module_name(scenario_name: str) -> str:
    """``gps-fusion`` lives in ``scenarios/gps_fusion.py``."""
    return "scenarios." + scenario_name.replace("-", "_")


def discover() -> dict[str, Scenario | Exception]:
    """Every scenario module's `SCENARIO`, or the error importing it."""
    import scenarios

    found: dict[str, Scenario | Exception] = {}
    for info in sorted(pkgutil.iter_modules(scenarios.__path__),
                       key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        try:
            module = importlib.import_module(f"scenarios.{info.name}")
        except Exception as e:  # a broken module must not hide the others
            found[info.name.replace("_", "-")] = e
            continue
        scenario = getattr(module, "SCENARIO", None)
        if isinstance(scenario, Scenario):
            found[scenario.name] = scenario
    return found


def get_scenario(name: str) -> Scenario:
    """The scenario called `name`; ConfigError listing the known ones."""
    try:
        module = importlib.import_module(module_name(name))
    except ModuleNotFoundError as e:
        if e.name and e.name.startswith("scenarios"):
            known = [n for n, s in discover().items()
                     if isinstance(s, Scenario)]
            raise ConfigError("scenario", f"unknown scenario '{name}'; "
                              f"allowed: {'|'.join(known)}") from None
        raise
    scenario = getattr(module, "SCENARIO", None)
    if not isinstance(scenario, Scenario):
        raise ConfigError("scenario", f"'{name}' defines no SCENARIO")
    return scenario


def default_config_path(scenario: Scenario) -> Path:
    """The scenario's documented defaults, ``scenarios/configs/<name>.yaml``."""
    import scenarios

    return Path(scenarios.__file__).parent / "configs" / f"{scenario.name}.yaml"


@dataclass
class RunResult:
    out_dir: Path
    config: object
    log: dict
    metrics: dict
    wall_time: float  # build + simulate + collect the log [s]
    diverged: str | None = None
    simulate_time: float = 0.0  # the simulation alone [s]


def resolve_config(scenario: Scenario, config_path=None, overrides=(),
                   seed=None, duration=None):
    """Defaults, then the file, then ``--set`` overrides, then flags."""
    config = load_config(scenario.config_type, config_path, overrides,
                         seed=seed, duration=duration)
    duration_value = getattr(config, "duration", None)
    if duration_value is not None and not duration_value > 0:
        raise ConfigError("duration", "must be > 0 seconds")
    return config


def _matlab_name(name: str) -> str:
    name = re.sub(r"\W", "_", name)
    return name if name[:1].isalpha() else "g_" + name


def write_log(out_dir: Path, log: dict) -> None:
    """``log.npz`` (flat keys) and ``log.mat`` (one struct per group)."""
    import scipy.io

    arrays = {k: np.asarray(v) for k, v in log.items()}
    np.savez_compressed(out_dir / "log.npz", **arrays)
    groups: dict[str, dict] = {}
    for key, value in arrays.items():
        group, _, signal = key.partition("/")
        groups.setdefault(_matlab_name(group), {})[
            _matlab_name(signal or "value")] = value
    scipy.io.savemat(out_dir / "log.mat", groups, do_compression=True)


def _json_ready(value):
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def first_divergence(log: dict, group: str = "truth") -> str | None:
    """The first logged sample of `group` that `check_state` rejects."""
    keys = [f"{group}/position", f"{group}/rpy", f"{group}/velocity",
            f"{group}/angular_velocity"]
    t = log.get(f"{group}/t")
    if t is None or any(k not in log for k in keys[:3]):
        return None
    parts = [np.asarray(log[k]) for k in keys if k in log]
    states = np.hstack(parts)
    for i in range(len(t)):
        reason = check_state(list(states[i]) + [0.0] * (12 - states.shape[1]),
                             name=group)
        if reason:
            return f"first at t = {t[i]:.3f} s: {reason}"
    return None


def format_metrics(metrics: dict) -> str:
    """A small table: metric, value, thesis's value, unit."""
    rows = []
    for name, m in metrics.items():
        if isinstance(m, dict):
            value, thesis = m.get("value"), m.get("thesis")
            unit = m.get("unit", "")
        else:
            value, thesis, unit = m, None, ""

        def fmt(v):
            if v is None:
                return "-"
            if isinstance(v, float):
                return f"{v:.4g}"
            return str(v)

        rows.append((name, fmt(value), fmt(thesis), unit))
    width = max([len(r[0]) for r in rows] + [6])
    lines = [f"{'metric':<{width}}  {'value':>10}  {'thesis':>10}  unit"]
    lines += [f"{n:<{width}}  {v:>10}  {t:>10}  {u}" for n, v, t, u in rows]
    return "\n".join(lines)


def run_scenario(scenario: Scenario | str, *, config=None, config_path=None,
                 overrides=(), seed=None, duration=None, out=None,
                 plots=True, replay=True, live=False, quiet=False,
                 meshcat=None) -> RunResult:
    """Runs one scenario and writes its folder; returns what it wrote.

    Raises ConfigError for a bad configuration (before anything runs).
    A diverging simulation is stopped; its partial log, config and the
    reason are still written and `RunResult.diverged` says why.
    """
    if isinstance(scenario, str):
        scenario = get_scenario(scenario)
    if config is None:
        config = resolve_config(scenario, config_path, overrides, seed,
                                duration)
    if out is None:
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S-%f")
        out = Path("runs") / scenario.name / stamp
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "config.yaml").write_text(
        yaml.safe_dump(to_dict(config), sort_keys=False))

    if live and meshcat is None:
        from pydrake.geometry import Meshcat

        meshcat = Meshcat()
        print(f"uavlab: live session at {meshcat.web_url()}", flush=True)
    session = Session(out_dir=out_dir, live=live, meshcat=meshcat,
                      quiet=quiet)
    start = time.perf_counter()
    built = scenario.build(config, session)
    diagram = built.diagram
    context = diagram.CreateDefaultContext()
    if built.initialize is not None:
        built.initialize(context)
    diverged = None
    sim_start = time.perf_counter()
    try:
        simulator = simulate(
            diagram, config.duration, context=context, check=built.check,
            progress_label=None if quiet else scenario.name,
            realtime_rate=1.0 if live else 0.0, on_chunk=built.on_chunk)
        root = simulator.get_context()
    except SimulationDiverged as e:
        diverged = str(e)
        root = context
    sim_wall = time.perf_counter() - sim_start
    log = built.recorder.collect(root)
    if built.collect is not None:
        log.update(built.collect(root))
    if diverged:
        precise = first_divergence(log)
        if precise:
            diverged = f"{diverged} ({precise})"
    wall = time.perf_counter() - start
    write_log(out_dir, log)
    if diverged:
        (out_dir / "diverged.txt").write_text(diverged + "\n")
        metrics = {"diverged": {"value": 1, "unit": ""}}
    else:
        metrics = scenario.metrics(config, log)
    sim_time = float(getattr(config, "duration", 0.0))
    metrics = dict(metrics)
    metrics.setdefault("wall_time", {"value": wall, "unit": "s",
                                     "note": "build + simulate + log"})
    if sim_wall > 0 and not diverged:
        metrics.setdefault("realtime_factor", {
            "value": sim_time / sim_wall, "unit": "x",
            "note": "simulated seconds per wall second of the simulation"})
    (out_dir / "metrics.json").write_text(
        json.dumps(_json_ready(metrics), indent=2) + "\n")
    if plots and not diverged:
        plot_dir = out_dir / "plots"
        plot_dir.mkdir(exist_ok=True)
        import matplotlib

        matplotlib.use("Agg")
        scenario.plots(config, log, plot_dir)
    if "gps/position" in log:  # Fig. 2-5: every GPS run's map files
        from uavlab.geo import write_gps_map

        write_gps_map(config, log, out_dir, png=plots and not diverged)
    if replay:
        from uavlab.replay import Replay

        rep = Replay()
        scenario.replay(config, log, rep)
        rep.save(out_dir / "replay.html")
    return RunResult(out_dir, config, log, metrics, wall, diverged, sim_wall)


def load_log(run_dir) -> dict:
    """A run folder's ``log.npz`` as a dict of arrays."""
    with np.load(Path(run_dir) / "log.npz") as data:
        return {k: data[k] for k in data.files}


def print_error(message: str) -> None:
    sys.stderr.write(f"uavlab: error: {message}\n")
