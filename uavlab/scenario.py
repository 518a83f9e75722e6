"""What a scenario is: a config type, a diagram builder and its reports.

A scenario module (``uavlab/scenarios/<name>.py``, or any file or module that
``uavlab run FILE.py`` / ``package.module:ATTR`` names) defines one
`Scenario`:

- ``config_type``: a frozen dataclass with the thesis's defaults and the
  top-level fields ``duration`` and ``seed``;
- ``build(config, session) -> BuiltRun``: the diagram (made by the builder in
  ``uavlab/diagrams/``), its `SignalRecorder` and a divergence check;
- ``metrics(config, log) -> {name: {"value", "thesis", "unit"}}``;
- ``plots(config, log, folder) -> [paths]`` and ``replay(config, log,
  replay)``: the thesis's figures and the Meshcat scene.

`uavlab.runner` does the rest: configuration, simulation, files.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable


@dataclass
class Session:
    """What the runner tells a scenario about this run."""

    out_dir: Any = None  # pathlib.Path of the run folder
    live: bool = False  # paced at real time with a browser attached
    meshcat: Any = None  # pydrake.geometry.Meshcat in live mode, else None
    quiet: bool = False  # no progress bar


@dataclass
class BuiltRun:
    """A built diagram ready to simulate."""

    diagram: Any
    recorder: Any  # uavlab.recording.SignalRecorder
    check: Callable | None = None  # root_context -> reason | None
    # root_context -> None: set initial conditions after the context exists.
    initialize: Callable | None = None
    # root_context -> {"group/signal": array}: data no port logs (abstract).
    collect: Callable | None = None
    # t -> None, after every chunk of simulated time (live input polling).
    on_chunk: Callable | None = None
    handles: Any = None  # the builder's handles, for tests and notebooks


def live_capable(build):
    """Marks a scenario's ``build`` as wiring the ground station when
    ``session.live`` (`Scenario.live_refusal` refuses
    ``--live`` otherwise). Here, not in `uavlab.ground_station`, so that
    a scenario module does not import the station's HTTP server."""
    build.supports_live = True
    return build


def _no_plots(config, log, folder):
    return []


def _no_replay(config, log, replay):
    return None


@dataclass(frozen=True)
class Scenario:
    """One thesis experiment, runnable headless."""

    name: str
    description: str
    config_type: type
    build: Callable[[Any, Session], BuiltRun]
    metrics: Callable[[Any, dict], dict]
    plots: Callable = _no_plots
    replay: Callable = _no_replay
    thesis_reference: str = ""  # the thesis's section/figures (uavlab show)
    # The simulated seconds every phase the metrics look at needs: a number,
    # or config -> number (None: no phases). A shorter run gets one warning
    # line and null metrics (uavlab.metrics.not_reached) for what it missed.
    min_duration: Callable[[Any], float] | float | None = None
    # config -> whether the seed changes anything (noise, random draws);
    # None: not declared (taken as random). False makes `uavlab list` and
    # `uavlab sweep` say that every seed gives the same run.
    randomness: Callable[[Any], bool] | None = None
    # True when `plots` only computes and draws on figures made by
    # `uavlab.plotting.figure` and saved by `save`, reading nothing back
    # from them (no simulation inside): then two forked processes share
    # its figures, each making those it claims first (`uavlab.runner`).
    shared_plots: bool = False

    def phases_duration(self, config) -> float | None:
        """`min_duration` for `config` (None when not declared)."""
        if self.min_duration is None:
            return None
        if callable(self.min_duration):
            return float(self.min_duration(config))
        return float(self.min_duration)

    def has_randomness(self, config) -> bool | None:
        """Whether `config`'s seed matters; None when not declared."""
        if self.randomness is None:
            return None
        return bool(self.randomness(config))

    @property
    def supports_live(self) -> bool:
        """Whether `build` wires the ground station when ``session.live``
        (marked by `live_capable`)."""
        return bool(getattr(self.build, "supports_live", False))

    def live_refusal(self, able: Callable[[], list] | None = None
                     ) -> str | None:
        """One line saying why this scenario cannot run ``--live``, or
        None; `able()` names the scenarios that can (the line's hint,
        asked only on a refusal: `uavlab.discovery.live_scenarios`)."""
        if self.supports_live:
            return None
        try:
            names = list(able()) if able is not None else []
        except Exception:  # noqa: BLE001 - the hint is optional
            names = []
        hint = f"; live mode runs {', '.join(names)}" if names else ""
        return (f"{self.name} has no live ground station (its build wires "
                f"no live controls or plots){hint}")
