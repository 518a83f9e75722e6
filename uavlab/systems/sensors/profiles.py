"""Named sensor-error profiles: ``"thesis"`` (today's) and ``"realistic"``.

Every sensor's frozen params dataclass has its realistic error models as
fields whose defaults switch them off, so a scenario at its default config
is the thesis-faithful one bit for bit. A profile is a set of values for
those fields, applied over whatever params a scenario holds:

    from uavlab.systems.sensors.profiles import profile_params
    imu = profile_params(config.sensors.profile, "imu", config.imu)
    gps = profile_params("realistic", params=config.gps)   # kind inferred

    apply_profile("realistic", imu=ImuParams(), gps=GpsParams())
    # -> {"imu": ImuParams(gyro_bias_rw_std=2e-4, ...), "gps": ...}

Rules: ``"thesis"`` returns the params unchanged; ``"realistic"`` sets each
realistic field that still holds its class default, so a value the user set
explicitly (``--set imu.gyro_bias_rw_std=1e-3``) wins over the profile, and
the other fields (noise, rates, ``seed``) are never touched (seeding by
:func:`uavlab.blocks.seeding.seeded` may come before or after). A params type with
no realistic variant (GPS outages) is returned unchanged;
``None`` stays ``None``.

The realistic values and where they come from (the module docstrings of
``imu``, ``optic_flow``, ``altimeter`` and ``gps`` give the details):

- IMU (MPU-6050 of the AR.Drone 2.0, BMI088-class): gyro bias random walk
  2e-4 rad/s/sqrt(s) and accelerometer 1e-3 m/s^2/sqrt(s) (thermal drift
  from the MPU-6050's 0.16 deg/s/K zero-rate and 0.5 mg/K zero-g
  variation over a few kelvin of warming); scale error 1 % (MPU-6050
  sensitivity tolerance +-3 % as 3 sigma; BMI088 +-1 %); turn-on bias
  left after the start-up calibration 0.0058 rad/s and 0.065 m/s^2
  (BMI088 zero-rate offset +-1 deg/s, zero-g offset +-20 mg, as 3 sigma);
  axis misalignment 0.0067 rad per off-diagonal entry (MPU-6050
  cross-axis sensitivity +-2 %, as 3 sigma).
- Optic flow (AR.Drone downward camera, Bristeau et al. IFAC 2011): scale
  error 3 % per run plus a 3 cm (1-sigma) offset of the range it is scaled
  by; Gauss-Markov bias 0.05 m/s, 10 s; no flow above 5 m (the AR.Drone's
  ultrasound, which scales the flow, reads to ~6 m) nor over featureless
  ground, 5 % of 2 m cells; low-light spells, 2 % of 2 s spells (an
  assumption: no source gives a rate).
- Ultrasonic (MaxBotix LV-EZ4): 1 % spikes, 2 % of readings lost in
  bursts of 3 at level, up to half lost towards the 40 deg tilt limit;
  0.5 % second echoes (multipath, twice the range; assumed, MaxBotix
  states no rate).
- Barometer: random-walk drift 0.05 m/sqrt(s) (0.87 m after 300 s, 3 m
  after an hour; weather changes pressure by up to ~1 hPa/h = 8 m/h).
- GPS (u-blox NEO-6/M8 class in an urban canyon): 7 +- 2 satellites
  wandering over 60 s, error scaled by HDOP(t) / HDOP(7), receiver reporting
  UERE 2.5 m x DOP (NEO-6/M8: 2.5 m CEP open sky; the NEO-M9N capture's
  GST implies 2.4 m); glitches at 1 per 60 s (Poisson), 5 m per axis,
  3 fixes on average (NLOS jumps of metres, Groves 2013 sec. 10.4; the
  rate, size and length are assumptions: no datasheet gives them).
- Motion capture (OptiTrack Prime 13, 120 Hz VRPN): 2 samples of latency
  (16.7 ms: 4.2 ms camera latency from the Prime 13 spec sheet plus
  processing and the network hop, assumed) and 5 % of samples a tick
  late (jitter; assumed).
- Haptic device (Novint Falcon, ">400 dpi", thesis 2.2.3): encoder
  noise 0.5 count before the quantiser (assumed: Novint gives only the
  resolution).
"""

from __future__ import annotations

import dataclasses

from uavlab.systems.operators.haptic_device import FalconParams
from uavlab.systems.sensors.altimeter import BarometerParams, UltrasonicParams
from uavlab.systems.sensors.gps import GpsParams
from uavlab.systems.sensors.imu import ImuParams
from uavlab.systems.sensors.mocap import MocapParams
from uavlab.systems.sensors.optic_flow import OpticFlowParams
from uavlab.systems.validation import ConfigError

PROFILES = ("thesis", "realistic")

#: The params class of each sensor kind a profile knows.
KINDS = {
    "imu": ImuParams,
    "optic_flow": OpticFlowParams,
    "ultrasonic": UltrasonicParams,
    "barometer": BarometerParams,
    "gps": GpsParams,
    "mocap": MocapParams,
    "falcon": FalconParams,
}

#: The realistic profile's values, by sensor kind (cited in the docstring).
REALISTIC = {
    "imu": dict(gyro_bias_rw_std=2e-4, accel_bias_rw_std=1e-3,
                gyro_scale_std=0.01, accel_scale_std=0.01,
                gyro_turn_on_std=0.0058, accel_turn_on_std=0.065,
                gyro_misalignment_std=0.0067,
                accel_misalignment_std=0.0067),
    "optic_flow": dict(scale_error_std=0.03, height_offset_std=0.03,
                       bias_std=0.05, bias_tau_s=10.0, max_height=5.0,
                       low_texture_fraction=0.05, texture_cell_m=2.0,
                low_light_fraction=0.02, low_light_spell_s=2.0),
    "ultrasonic": dict(spike_prob=0.01, dropout_fraction=0.02,
                       dropout_mean_length=3.0, slant_dropout_gain=0.5,
                       multipath_prob=0.005),
    "barometer": dict(drift_rw_std=0.05),
    "gps": dict(satellites_mean=7.0, satellites_std=2.0,
                satellites_tau_s=60.0, hdop_scales_error=True,
                reported_uere=2.5, glitch_rate_hz=1.0 / 60.0,
                glitch_std=5.0, glitch_mean_fixes=3.0),
    "mocap": dict(latency_samples=2, jitter_prob=0.05),
    "falcon": dict(encoder_noise_counts=0.5),
}


def _check_profile(profile: str) -> str:
    if profile not in PROFILES:
        raise ConfigError("sensors.profile",
                          f"must be one of {', '.join(PROFILES)}, "
                          f"got {profile!r}")
    return profile


def kind_of(params) -> str | None:
    """The sensor kind of a params instance (None if no profile knows it)."""
    for kind, cls in KINDS.items():
        if type(params) is cls:
            return kind
    return None


def profile_overrides(profile: str, kind: str) -> dict:
    """The field values ``profile`` sets on sensor ``kind`` ({} if none)."""
    _check_profile(profile)
    if profile == "thesis":
        return {}
    return dict(REALISTIC.get(kind, {}))


def profile_params(profile: str, kind: str | None = None, params=None):
    """``params`` (or the class defaults of ``kind``) under ``profile``.

    Realistic fields the caller already changed from their class default
    are kept; see the module docstring.
    """
    _check_profile(profile)
    if params is None:
        if kind is None:
            return None
        if kind not in KINDS:
            raise ConfigError("sensors.profile",
                              f"unknown sensor kind {kind!r}; known: "
                              f"{', '.join(KINDS)}")
        params = KINDS[kind]()
    if kind is None or type(params) is not KINDS.get(kind):
        kind = kind_of(params)
        if kind is None:
            return params
    overrides = profile_overrides(profile, kind)
    if not overrides:
        return params
    defaults = {f.name: f.default for f in dataclasses.fields(KINDS[kind])}
    changes = {name: value for name, value in overrides.items()
               if getattr(params, name) == defaults[name]}
    return dataclasses.replace(params, **changes)


def apply_profile(profile: str, **params) -> dict:
    """``{kind: profile_params(profile, kind, p)}`` for each keyword; the
    keyword is the sensor kind (``imu``, ``optic_flow``, ``ultrasonic``,
    ``barometer``, ``gps``, ``mocap``, ``falcon``) or any name whose value's type says it."""
    _check_profile(profile)
    out = {}
    for name, p in params.items():
        kind = name if name in KINDS else None
        out[name] = profile_params(profile, kind, p) if p is not None \
            else None
    return out


def realistic(**params) -> dict:
    """``apply_profile("realistic", **params)``."""
    return apply_profile("realistic", **params)
