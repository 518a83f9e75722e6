"""The fusion estimators' section: the config that `uavlab.blocks.estimators`
reads, and the estimators added from it, their inputs checked first.

``apply_fusion_estimators(builder, config, ("ekf", "pf"), sources, ...)``
adds one registered estimator per name (`uavlab.blocks.estimators.ESTIMATORS`,
the one place the names live; `add_fusion_estimator`), each wired by
signal name to ``sources`` (a vehicle `Block` merged with a position
source). A signal an estimator cannot run without that no block
provides is one line naming it and the block that provides it
(`uavlab.blocks.wiring.require_signals`), never a ``KeyError`` from deep inside.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from uavlab.systems.estimators.bias_ekf import BiasEkfParams
from uavlab.systems.estimators.fusion_system import FusionParams
from uavlab.systems.estimators.particle_filter import ParticleFilterParams

from uavlab.blocks import estimators as _estimators
from uavlab.blocks.block import Block, Section
from uavlab.blocks.estimators import RigidBody, add_fusion_estimator
from uavlab.blocks.sensors import SensorsConfig
from uavlab.blocks.wiring import CompositionError, require_signals


@dataclass(frozen=True)
class FusionConfig(Section):
    """The fusion estimators' section.

    fusion: filter rate, initial uncertainty and process noise shared by
        the estimators.
    pf: particle count N_p, threshold N_th, likelihood, process noise.
    bias_ekf: the bias EKF's own process noise.
    sensors: the error profile (``fusion.gps_gate=profile``: the GPS gate
        on with ``realistic``, off with ``thesis``).
    """

    fusion: FusionParams = field(default_factory=FusionParams)
    pf: ParticleFilterParams = field(default_factory=ParticleFilterParams)
    bias_ekf: BiasEkfParams = field(default_factory=BiasEkfParams)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)


def resolved_fusion(config: FusionConfig) -> FusionParams:
    """``config.fusion`` with ``gps_gate=profile`` resolved by
    ``config.sensors.profile`` (on with ``realistic``)."""
    f = config.fusion
    if f.gps_gate != "profile":
        return f
    on = config.sensors.profile == "realistic"
    return dataclasses.replace(f, gps_gate="always" if on else "never")


def apply_fusion_estimators(builder, config: FusionConfig, kinds, sources:
                            Block, *, body: RigidBody, initial_state,
                            run_seed: int, assume_hover_thrust: bool = False
                            ) -> dict[str, Block]:
    """One registered estimator per name in ``kinds`` (system and name
    the same), in that order; returns name -> estimator `Block`. An
    unregistered name is a `CompositionError` naming the registered ones.

    ``sources`` must provide the estimator's inputs (its entry's
    ``inputs``, the class's ``REQUIRED_INPUTS``) and ``thrust_torque`` (a
    vehicle block gives it): the prediction (3.13) integrates the applied
    thrust and torques. ``assume_hover_thrust=True`` leaves it out on
    purpose: the filter then predicts with hover thrust and no torque.
    """
    thrust = () if assume_hover_thrust else ("thrust_torque",)
    for kind in kinds:
        entry = _estimators.ESTIMATORS.get(kind)  # read now: benches add
        if entry is None:
            raise CompositionError(
                f"no estimator '{kind}'; the registered estimators are "
                f"{'|'.join(_estimators.estimator_names())}")
        require_signals(sources, entry.inputs + thrust, f"estimator '{kind}'")
    return {kind: add_fusion_estimator(
        builder, kind, sources, body=body, initial_state=initial_state,
        run_seed=run_seed, fusion=resolved_fusion(config), pf=config.pf,
        bias_ekf=config.bias_ekf) for kind in kinds}
