"""The outdoor quadrotor on a 3 m circle in gusty wind on the GPS-bias PF,
the bias EKF beside it (``--set estimators=[pf_bias,ekf]``): blocks only."""

from dataclasses import dataclass, field

from uavlab.blocks import block, control, fusion, logs, sensors, vehicles
from uavlab.blocks.estimators import RigidBody
from uavlab.blocks.wiring import Builder
from uavlab.metrics import metric, position_errors, rmse
from uavlab.recording import SignalRecorder
from uavlab.scenario import BuiltRun, Scenario
from uavlab.systems.controllers.sliding_mode import SlidingModeParams
from uavlab.systems.references import ReferenceConfig


@dataclass(frozen=True)
class Config(fusion.FusionConfig, sensors.GpsConfig,
             sensors.InertialSensorsConfig, vehicles.OutdoorQuadrotorConfig,
             block.RunConfig):
    estimators: tuple[str, ...] = ("pf_bias", "bias_ekf")  # the first flies
    reference: ReferenceConfig = field(default_factory=lambda: ReferenceConfig(
        shape="circle", radius=3.0, period=30.0, altitude=3.0))
    controller: SlidingModeParams = field(
        default_factory=vehicles.outdoor_sliding_mode)


def build(c: Config, session) -> BuiltRun:
    b = Builder()
    ref = control.add_reference(b, c.reference)
    x0 = ref.params["initial_state"]
    drone = vehicles.add_outdoor_quadrotor(b, c, initial_state=x0,
                                           run_seed=c.seed, sensors=c)
    gps = sensors.apply_gps(b, c, drone["state"], run_seed=c.seed)
    ests = fusion.apply_fusion_estimators(
        b, c, c.estimators, drone.merged(gps), initial_state=x0,
        body=RigidBody.of(c.quadrotor), run_seed=c.seed)
    feedback = ests[c.estimators[0]]["estimated_state"]
    smc = control.add_sliding_mode(b, c.controller, feedback=feedback,
                                   reference=ref["reference"])
    b.Connect(smc["attitude_setpoint"], drone.input("setpoint"))
    drone.fly_on(b, feedback)
    rec = SignalRecorder(b)
    logs.log_truth(rec, drone["state"], 0.05)
    logs.log_reference(rec, ref["reference"], 0.05)
    logs.log_gps(b, rec, gps, c.gps.period)
    logs.log_command(rec, smc["attitude_setpoint"], logs.ATTITUDE_SETPOINT,
                     c.controller.period)
    for name, est in ests.items():
        logs.log_estimate(b, rec, name, est, 0.05)
    return BuiltRun(b.Build(), rec)


def metrics(c: Config, log) -> dict:
    return {f"{n}_rmse": metric(rmse(position_errors(log, n)[1]), "m")
            for n in ("reference",) + c.estimators}


SCENARIO = Scenario("outdoor-pf-bias", __doc__.splitlines()[0], Config,
                    build, metrics, thesis_reference="ch. 3, 4.3")
