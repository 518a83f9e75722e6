"""CPU microseconds per predict + update step of the chapter-3 estimators.

    python bench/estimators.py [--repeat 300] [--scenarios]

EKF (3.5)-(3.15) and bias EKF on their numpy cores (``step``: predict +
update) and a whole filter tick as the Drake system runs it (``tick``:
predict, update and NIS) in numpy and in the native kernel
(``ekf_kernel.c``, when a C compiler is there), the particle filter
(3.16)-(3.23): the honest default (velocity sampled, position
Rao-Blackwellised, Liu-West kernel) and its GPS-bias variant (pf_bias) at
N = 100, 1 000, the literal thesis PF (translational) at N = 100, 1 000,
10 000 and the full 12-state mode at N = 100, 10 000, each with the
measurement set of one 100 Hz tick (IMU attitude and rates, optic flow,
ultrasonic, GPS). Also systematic resampling alone (vectorised cumsum +
searchsorted).

``--scenarios``: the EKF kernel's effect on whole runs, in one process:
CPU seconds of 20 s of gps-fusion and of tracking with ``estimator=ekf``
simulated with the EKFs' kernel and with their numpy reference (the other
native kernels on in both), alternately, three times each, beside Drake's
C++ quadrotor under LQR (`bench/realtime.py`'s yardstick).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from uavlab.systems.estimators.ekf import (  # noqa: E402
    EkfCore,
    ekf_process_noise,
)
from uavlab.systems.estimators.fusion_model import (  # noqa: E402
    FusionModel,
    systematic_resample,
)
from uavlab.systems.estimators.fusion_system import (  # noqa: E402
    FusionParams,
    Measurements,
)
from uavlab.systems.estimators.particle_filter import (  # noqa: E402
    ParticleFilterParams,
    make_core,
)
from uavlab.systems.plants.quadrotor import QuadrotorParams  # noqa: E402
from uavlab.systems.sensors.gps import GpsErrorModel, GpsParams  # noqa: E402
from uavlab.systems.sensors.noise import gauss_markov_coefficients  # noqa: E402


def tick_measurements(rng) -> Measurements:
    blocks = ("rpy", "rates", "flow", "range", "gps")
    z = np.r_[0.01, -0.02, 0.1, 0.0, 0.0, 0.0, 1.0, 0.2, 3.0, 1.0, 0.0, 3.0]
    z = z + 0.01 * rng.standard_normal(12)
    std = np.r_[[0.01] * 3, [0.011] * 3, 0.1, 0.1, 0.021, 5.3, 5.3, 8.4]
    return Measurements(blocks, z, std)


def bench(fn, repeat: int) -> float:
    fn()  # warm up
    t0 = time.process_time()  # CPU time: robust to a loaded machine
    for _ in range(repeat):
        fn()
    return (time.process_time() - t0) / repeat * 1e6


def tick_rows(name, core, state, thrust, gamma, meas, repeat):
    """`EkfCore.tick_reference` and `EkfCore.tick` (native) from ``state``
    (each run from the same start)."""
    rows = []
    start = [state[0].copy(), state[1].copy()]
    for label, fn in (("numpy", core.tick_reference), ("native", core.tick)):
        if label == "native" and not core.native:
            continue
        s = [start[0].copy(), start[1].copy()]

        def tick():
            chi, P, _ = fn(s[0], s[1], thrust, gamma, meas)
            s[0], s[1] = chi, P

        rows.append((f"  {name} tick, {label}", bench(tick, repeat)))
    return rows


def scenario_cpu(name, overrides, duration, kernel: bool) -> float:
    """CPU seconds of one simulation, the EKFs' kernel on or off."""
    from uavlab.systems import native
    from uavlab.systems.estimators import ekf
    from uavlab.discovery import resolve_scenario
    from uavlab.runner import resolve_config
    from uavlab.scenario import Session
    from uavlab.simulate import simulate

    if kernel:
        native._LOADED.pop(str(ekf.KERNEL), None)
    else:  # as if the kernel could not be built: the numpy reference
        native._LOADED[str(ekf.KERNEL)] = None
    scenario = resolve_scenario(name)
    config = resolve_config(scenario, None, list(overrides), 0, duration)
    built = scenario.build(config, Session(quiet=True))
    start = time.process_time()
    simulate(built.diagram, duration, check=built.check)
    return time.process_time() - start


def scenarios(duration: float = 20.0) -> None:
    from realtime import drake_lqr_hover

    for name, overrides in (("gps-fusion", ()),
                            ("tracking", ("estimator=ekf",))):
        for kernel in (False, True):
            scenario_cpu(name, overrides, 1.0, kernel)  # warm up
        best = {False: math.inf, True: math.inf}
        yard = math.inf
        for _ in range(3):
            for kernel in (False, True):
                yard = min(yard, drake_lqr_hover(100.0))
                best[kernel] = min(best[kernel], scenario_cpu(
                    name, overrides, duration, kernel))

        def share(cpu):  # real-time factor over the yardstick's, in %
            return 100 * (duration / cpu) / (100.0 / yard)

        print(f"{name:<10} {duration:.0f} s: CPU {best[False]:.2f} s numpy, "
              f"{best[True]:.2f} s kernel ({best[False] / best[True]:.2f}x);"
              f" C++ yardstick 100 s in {yard:.3f} s CPU (share "
              f"{share(best[False]):.2f} % -> {share(best[True]):.2f} %)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=300)
    ap.add_argument("--scenarios", action="store_true")
    args = ap.parse_args(argv)
    if args.scenarios:
        scenarios()
        return 0
    rng = np.random.default_rng(0)
    qp = QuadrotorParams()
    fusion = FusionParams()
    hover = qp.mass * qp.gravity
    gamma = np.zeros(3)
    meas = tick_measurements(rng)
    chi0 = np.zeros(12)
    chi0[2] = 3.0
    rows = []

    model = FusionModel(qp.mass, qp.gravity, qp.inertia, fusion.period)
    ekf = EkfCore(model, ekf_process_noise(fusion))
    state = [chi0.copy(), np.diag(fusion.initial_std() ** 2)]

    def ekf_step():
        state[0], state[1] = ekf.step(state[0], state[1], hover, gamma, meas)

    rows.append(("EKF (12 states)", bench(ekf_step, args.repeat)))
    rows += tick_rows("EKF", ekf, state, hover, gamma, meas, args.repeat)

    gps_noise = GpsErrorModel(GpsParams()).declared_noise()
    bmodel = FusionModel(qp.mass, qp.gravity, qp.inertia, fusion.period,
                         bias_tau_s=gps_noise.bias_tau_s)
    _, s = gauss_markov_coefficients(fusion.period, gps_noise.bias_tau_s, 1)
    q = np.r_[ekf_process_noise(fusion), (s * np.array(gps_noise.bias_std))**2]
    bekf = EkfCore(bmodel, q)
    bstate = [np.r_[chi0, 0, 0, 0], np.diag(np.r_[fusion.initial_std(),
                                                  gps_noise.bias_std]) ** 2]
    bmeas = Measurements(meas.blocks, meas.z,
                         np.r_[meas.std[:9], 0.7, 0.7, 1.1])

    def bekf_step():
        bstate[0], bstate[1] = bekf.step(bstate[0], bstate[1], hover, gamma,
                                         bmeas)

    rows.append(("bias EKF (15 states)", bench(bekf_step, args.repeat)))
    rows += tick_rows("bias EKF", bekf, bstate, hover, gamma, bmeas,
                      args.repeat)

    cases = [("honest", "translational", False, n) for n in (100, 1000)]
    cases += [("honest", "translational", True, n) for n in (100, 1000)]
    cases += [("literal", "translational", False, n)
              for n in (100, 1000, 10000)]
    cases += [("literal", "full", False, n) for n in (100, 10000)]
    for preset, state, bias, n in cases:
        pf = make_core(
            model, fusion.process_noise_std(),
            ParticleFilterParams(particles=n, resample_threshold=n / 10,
                                 state=state, preset=preset, gps_bias=bias),
            gps_noise)
        X = [pf.initial_particles(chi0, fusion.initial_std()),
             np.full(n, 1.0 / n), 0]
        m = bmeas if bias else meas

        def pf_step():
            X[0], X[1], *_ = pf.step(X[0], X[1], hover, gamma, m, X[2])
            X[2] += 1

        reps = max(20, args.repeat // (n // 100))
        name = "pf_bias" if bias else f"PF {preset} {state}"
        rows.append((f"{name} N={n}", bench(pf_step, reps)))
        if preset == "honest" or state == "full":
            continue
        w = rng.random(n)
        w /= w.sum()
        rows.append((f"  systematic resampling N={n}",
                     bench(lambda: systematic_resample(w, 0.3), reps)))

    width = max(len(r[0]) for r in rows)
    print(f"{'estimator':<{width}}  CPU us/step (predict + update)")
    for name, us in rows:
        print(f"{name:<{width}}  {us:10.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
