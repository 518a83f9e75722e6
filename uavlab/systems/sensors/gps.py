"""GPS receiver at 5 Hz with an urban-canyon error model (Fig. 3-1).

The thesis added to the simulated position the error of a u-blox receiver
logged while static among buildings (Fig. 3-1): a slow, non-Gaussian drift
with multipath jumps, "measurement errors of until 20 meters" (3.3.2).
Three error sources are offered:

- ``synthetic`` (default), per axis:

  - a second-order Gauss-Markov drift core g (a Gauss-Markov velocity,
    ``drift_velocity_tau_s``, integrated with mean reversion
    ``drift_tau_s``; stationary std ``drift_std``), so it wanders smoothly
    over about a minute;
  - multipath jumps j (Poisson arrivals, Laplace amplitudes, exponential
    relaxation);
  - a soft bound: the slow error is ``B tanh((g + j) / B)``, linear for
    small errors and never beyond B = ``error_bound`` (8.5 m horizontal,
    18.7 m vertical), so the worst case stays near the thesis's ~20 m
    whatever the seed instead of growing with a Gaussian tail;
  - white receiver noise; every term on z is scaled by ``vertical_scale``.

  With the defaults (measured on 2 x 4000 s, seeds 4 and 11): stationary
  std 3.6 m east/north and 7.6 m up (declared 3.63/3.63/7.98 m), vertical
  std 1.4-1.6x the horizontal 2D RMS (VDOP ~ 1.5-2 HDOP); 1/e
  autocorrelation time 57-62 s (``drift_tau_s`` = 60 s, declared as the
  bias time); increments heavy tailed (kurtosis 5-35 over 300 s). Over
  300 s, seeds 0-9 and the gps-fusion run seeds 0-9 (GPS seed 1000 N + 2):
  max 3D error 13.6-21.2 m (median 18.2), 3D RMS 7.0-13.1 m, horizontal
  RMS 3.3-6.4 m. The previous unbounded model (std 5 m, tau 120 s) gave
  13.7-40.0 m maxima on the same seeds.

  Against the real captures in ``gps_data/`` (open sky, 30-60 s, DGPS):
  their errors are 10-30x smaller (std 0.04-0.99 m, max 3D 0.2-2.2 m), so
  they do not calibrate the urban-canyon magnitude; their 1/e correlation
  time, measured by :func:`correlation_time` on the capture's own window
  (mean removed, which shortens it), is 6.8 s (Quectel L76K, 30 s at
  5 Hz), 9.0 s (SiRFstarV, 58 s at 1 Hz) and 13.0 s (u-blox NEO-M9N, 60 s
  at 1 Hz); the model measured the same way gives 4.2 s (30 s at 5 Hz,
  IQR 3.2-5.4) and 9.0 s (60 s at 1 Hz, IQR 7-10). Their vertical/
  horizontal-2D std ratio (0 for the Quectel's constant altitude, 0.8
  SiRF, 0.5 u-blox) is below the model's 1.5: one open-sky minute does not
  measure the long-run ratio (a 300 s model window scatters 0.8-2.6).
- ``csv``: a recorded error, columns ``t, east, north, up`` (s, m).
- ``nmea``: a real receiver log; GGA fixes are converted to ENU about a
  geodetic origin (``nmea_origin`` = lat deg, lon deg, ellipsoidal height m,
  or the capture's mean when unset) and the static receiver's displacement is
  the error. Captures from the GPSD project ship in ``gps_data/``.

Recorded errors are interpolated at the GPS ticks and looped. The model
declares its noise (``declared_noise``) so that estimators can size their
covariances from the sensor, not from the truth.

Fix quality (outputs ``hdop``, ``satellites``, ``reported_accuracy``):

- Satellites in view n(t): ``satellites_mean`` plus a first-order
  Gauss-Markov wander (``satellites_std``, ``satellites_tau_s``: buildings
  masking and unmasking satellites as the constellation moves), rounded and
  kept in [4, ``satellites_max``]. HDOP = ``hdop_geometry`` / sqrt(n - 3),
  which blows up towards the 4 satellites of a 3D fix and gives 0.98 at 8,
  0.73 at 12 (the captures below: 14-15 satellites at HDOP 0.9, 8-11 GPS at
  0.6-0.9, 12 at 0.54-0.61; the captures' receivers use more than one
  constellation, so their HDOP is lower than this GPS-only figure).
  The defaults keep n constant (8), so HDOP is constant.
- ``hdop_scales_error``: the synthetic error is multiplied by
  HDOP(t) / HDOP(``satellites_mean``) (error = UERE x DOP), so its
  magnitude follows the geometry and equals the thesis's calibration at
  the mean satellite count; poor-geometry spells raise its RMS (factor
  1.18 with the realistic 7 +- 2, counted in ``declared_noise``). Off by
  default (the position is then bit for bit the thesis-faithful one).
- ``reported_accuracy`` (3, per-axis 1-sigma east/north/up [m], as the
  NMEA GST sentence's lon/lat/alt std and u-blox's hAcc/vAcc): with
  ``reported_uere`` = 0 (default) the declared total std (constant);
  otherwise what a receiver computes from its assumed range error,
  ``reported_uere`` x HDOP / sqrt(2) per horizontal axis and x
  ``vdop_ratio`` HDOP vertically. A receiver's UERE does not include the
  urban canyon's multipath, so it reports less than its real error: with
  the realistic profile (UERE 2.5 m, 7 +- 2 satellites) it reports
  ~2.2 m per axis for a real ~4.1 m (numbers below). u-blox datasheets:
  NEO-6 (GPS.G6-HW-09005) 2.5 m CEP horizontal (2.0 m with SBAS), NEO-M8
  (UBX-13003366) 2.5 m CEP GPS, 2.0 m GPS+GLONASS, both "24 h static,
  -130 dBm, > 6 SVs" -- open sky: 2.5 m CEP is 2.1 m per axis (CEP =
  1.1774 sigma), UERE ~3 m at HDOP 1.
- With ``error_source = "nmea"`` the outputs replay the capture's own GGA
  satellites and HDOP and, when it has them, its GST std (else the rule
  above).

Glitches (``glitch_rate_hz`` > 0; off by default): a fix jumps by metres
for a few fixes and comes back -- a wrong solution after a satellite is
reacquired or a non-line-of-sight signal enters the solution, the event
flight stacks gate against (PX4 EKF2's GPS innovation gate, ArduPilot's
"GPS glitch" check). Arrivals are a Poisson process of rate
``glitch_rate_hz`` (per fix: p = 1 - exp(-rate dt), only while no glitch
is on), the jump is a Gaussian offset per axis of std ``glitch_std``
(times ``vertical_scale`` on z), held for a geometric number of fixes of
mean ``glitch_mean_fixes``. Sources: NLOS/multipath errors of "tens of
metres" in urban canyons (P. D. Groves, Principles of GNSS, Inertial, and
Multisensor Integrated Navigation Systems, 2nd ed., Artech House 2013,
sec. 10.4); no receiver datasheet states a glitch rate, so the realistic
profile's 1 per 60 s, 5 m per axis and 3 fixes (0.6 s at 5 Hz) are
stated assumptions, not measurements. The receiver counts them: outputs
``glitch`` (1 while a glitch is on) and ``glitch_count`` (glitches so far),
logged in the ``gps`` group when glitches are on
(``gps/glitch``, ``gps/glitch_count``) so a metric compares what an
estimator rejected with what was injected.

The real captures on fix quality (measured with :func:`parse_nmea_quality`
and :func:`parse_nmea_gst`; real error = fix minus the capture's mean, so
a lower bound: a minute cannot show the slow bias):

- Quectel L76K (5 Hz, 30 s): 14-15 satellites, HDOP 0.9; real std
  E/N/U 0.04 / 0.12 / 0.00 m (2D DRMS 0.13 m); no GST.
- SiRFstarV (1 Hz, 58 s): 8-11 GPS satellites, HDOP 0.6-0.9; real std
  0.08 / 0.30 / 0.25 m (DRMS 0.31 m); no GST.
- u-blox NEO-M9N (DGPS, 1 Hz, 60 s): 12 satellites, HDOP 0.54-0.61; real
  std 0.99 / 0.36 / 0.50 m (DRMS 1.05 m); reported (GST lon/lat/alt std,
  mean) 0.97 / 0.98 / 2.98 m.

The u-blox's reported accuracy matches its east error and is 2.7x / 6x its
north / up std on the minute; its GST horizontal std over HDOP (1.38 m 2D
/ 0.566) is an assumed UERE of 2.4 m, the figure the realistic profile
uses (2.5 m). Real 2D DRMS over HDOP is 0.14, 0.46 and 1.86 m for the
three: open sky, one minute, so well under the assumed UERE -- the
receivers are conservative in the open, as they are optimistic in an
urban canyon.

The SiRFstarV's count flickers between 8 and 11 GPS satellites (24
changes in 58 s; 1/e time 1-2 s: a satellite at the mask edge, not the
minutes-long masking by buildings the model's 60 s stands for -- no
capture is long or obstructed enough to measure that). Its HDOP by count
(0.85, 0.73, 0.65, 0.60 at 8, 9, 10, 11) follows HDOP = k / sqrt(n - 3)
with k = 1.70-1.90 by count (per fix 1.59-2.20, HDOP being given to
0.1; mean 1.73): the law's shape holds; the model's 2.2 is
a worse, urban geometry.

With the realistic profile (measured on 4000 s, seed 4): real per-axis
std 4.2 / 4.0 / 8.7 m E/N/U (the HDOP scaling raises the thesis's 3.6 /
3.6 / 8.0 m), HDOP 0.73-2.2 (mean 1.24), reported accuracy 2.2 / 2.2 /
5.0 m on average: mean (error / reported)^2 = 2.9-3.4 per axis, a receiver
overconfident by ~1.8x, as consumer receivers are among buildings.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from pydrake.systems.framework import LeafSystem

from uavlab.systems.geodesy import GeoOrigin, geodetic_to_enu
from uavlab.systems.sensors.noise import (
    CounterNoise,
    gauss_markov_coefficients,
    nonnegative,
    positive,
)
from uavlab.systems.validation import ConfigError, require

DATA_DIR = Path(__file__).with_name("gps_data")


@dataclass(frozen=True)
class GpsParams:
    """GPS receiver and its error model (section 3.2.2, Fig. 3-1)."""

    rate_hz: float = 5.0  # "low measurement rate of about 5Hz", 3.1
    error_source: Literal["synthetic", "csv", "nmea"] = "synthetic"
    path: str = ""  # csv/nmea file; relative names also looked up in gps_data
    nmea_origin: tuple[float, ...] = ()  # (lat deg, lon deg, h m); () = mean
    # synthetic urban-canyon error, per horizontal axis (z scaled below);
    # the resulting statistics are in the module docstring
    drift_std: float = 4.0  # stationary std of the Gaussian drift core [m]
    error_bound: float = 8.5  # soft bound of drift + multipath [m]
    drift_tau_s: float = 60.0  # mean-reversion time of the drift
    drift_velocity_tau_s: float = 10.0  # smoothness of the wander
    multipath_rate_hz: float = 1.0 / 30.0  # jump arrivals, per axis
    multipath_scale: float = 3.0  # Laplace scale of a jump [m]
    multipath_tau_s: float = 10.0  # relaxation of a jump
    white_std: float = 0.4  # receiver white noise [m]
    # vertical / per-axis horizontal error; 2.2 puts the vertical std at
    # ~1.55x the horizontal (2D) RMS, as VDOP ~ 1.5-2 HDOP
    vertical_scale: float = 2.2
    seed: int = 2
    # fix quality (module docstring); the defaults keep HDOP constant and
    # the position bit for bit the thesis-faithful one
    satellites_mean: float = 8.0
    satellites_std: float = 0.0  # Gauss-Markov wander of the count
    satellites_tau_s: float = 60.0
    satellites_max: int = 20
    hdop_geometry: float = 2.2  # HDOP = hdop_geometry / sqrt(n - 3)
    hdop_scales_error: bool = False  # error x HDOP(t) / HDOP(mean)
    reported_uere: float = 0.0  # receiver's assumed UERE [m]; 0: declared
    vdop_ratio: float = 1.6  # VDOP / HDOP of the reported vertical
    # glitches (module docstring): Poisson arrivals, metres, a few fixes
    glitch_rate_hz: float = 0.0  # 0: none
    glitch_std: float = 5.0  # per-axis std of a jump [m] (z x vertical_scale)
    glitch_mean_fixes: float = 3.0  # mean length, fixes (geometric)

    def __post_init__(self):
        positive("rate_hz", self.rate_hz)
        for name in ("drift_std", "multipath_rate_hz", "multipath_scale",
                     "white_std", "vertical_scale"):
            nonnegative(name, getattr(self, name))
        for name in ("error_bound", "drift_tau_s", "drift_velocity_tau_s",
                     "multipath_tau_s"):
            positive(name, getattr(self, name))
        require(
            self.error_source == "synthetic" or bool(self.path),
            "path",
            f"a file is required when error_source is {self.error_source}",
        )
        require(self.satellites_max >= 4, "satellites_max", "must be >= 4")
        require(4.0 <= self.satellites_mean <= self.satellites_max,
                "satellites_mean", "must be in [4, satellites_max]")
        for name in ("satellites_tau_s", "hdop_geometry", "vdop_ratio"):
            positive(name, getattr(self, name))
        nonnegative("satellites_std", self.satellites_std)
        nonnegative("reported_uere", self.reported_uere)
        nonnegative("glitch_rate_hz", self.glitch_rate_hz)
        nonnegative("glitch_std", self.glitch_std)
        require(self.glitch_mean_fixes >= 1.0
                and math.isfinite(self.glitch_mean_fixes),
                "glitch_mean_fixes", "must be >= 1 fix")
        require(
            len(self.nmea_origin) in (0, 3),
            "nmea_origin",
            "must be empty (capture mean) or [lat_deg, lon_deg, height_m]",
        )
        if self.error_source != "synthetic":
            load_recorded_error(self)  # validated when the config is loaded

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    def hdop_at(self, satellites: float) -> float:
        """HDOP with ``satellites`` in view (>= 4)."""
        return self.hdop_geometry / math.sqrt(max(satellites, 4.0) - 3.0)

    @property
    def reference_hdop(self) -> float:
        """HDOP at ``satellites_mean`` (rounded): the error's unit scale."""
        return self.hdop_at(round(self.satellites_mean))


@dataclass(frozen=True)
class GpsNoise:
    """What the receiver's datasheet/characterisation says about its error.

    ``total_std``: per-axis std of the whole error (what a filter assuming a
    white GPS error should use); ``white_std``: the fast part; ``bias_std``
    and ``bias_tau_s``: the slowly varying part as a first-order
    Gauss-Markov process (for the bias EKF).
    """

    total_std: tuple[float, float, float]
    white_std: tuple[float, float, float]
    bias_std: tuple[float, float, float]
    bias_tau_s: float


# --- recorded errors ------------------------------------------------------


def resolve_data_path(path: str) -> Path:
    """``path`` as given, else the same name inside ``gps_data/``."""
    p = Path(path)
    if p.exists():
        return p
    q = DATA_DIR / p.name
    if q.exists():
        return q
    raise ConfigError("path", f"file not found: {path}")


def _nmea_checksum_ok(line: str) -> bool:
    if "*" not in line:
        return True
    body, _, check = line[1:].partition("*")
    value = 0
    for ch in body:
        value ^= ord(ch)
    try:
        return value == int(check[:2], 16)
    except ValueError:
        return False


def parse_nmea_gga(text: str):
    """GGA fixes of an NMEA log -> (t_s, lat_deg, lon_deg, h_m) arrays.

    Times are seconds of day, unwrapped past midnight; fixes without a fix
    (quality 0), with bad checksums or repeated times (GPGGA + GLGGA) are
    skipped. ``h`` is the ellipsoidal height (MSL altitude + geoid).
    """
    rows = []
    last_t = None
    day = 0.0
    for raw in text.splitlines():
        line = raw.strip()
        if not line.startswith("$") or line[3:6] != "GGA":
            continue
        if not _nmea_checksum_ok(line):
            continue
        f = line.split("*")[0].split(",")
        try:
            if len(f) < 12 or f[6] in ("", "0") or not f[2] or not f[4]:
                continue
            hh, mm, ss = int(f[1][0:2]), int(f[1][2:4]), float(f[1][4:])
            t = hh * 3600 + mm * 60 + ss + day
            if last_t is not None and t < last_t - 43200:
                day += 86400.0
                t += 86400.0
            if last_t is not None and abs(t - last_t) < 1e-6:
                continue
            lat = int(f[2][:2]) + float(f[2][2:]) / 60.0
            lon = int(f[4][:3]) + float(f[4][3:]) / 60.0
            if f[3] == "S":
                lat = -lat
            if f[5] == "W":
                lon = -lon
            h = float(f[9]) + (float(f[11]) if f[11] else 0.0)
        except (ValueError, IndexError):
            continue
        rows.append((t, lat, lon, h))
        last_t = t
    if not rows:
        raise ConfigError("path", "no valid GGA fix in the NMEA log")
    a = np.array(rows)
    order = np.argsort(a[:, 0], kind="stable")
    return a[order, 0], a[order, 1], a[order, 2], a[order, 3]


def _gga_or_gst_fields(text: str, kind: str):
    """(seconds of day, fields) of the checksum-valid ``kind`` sentences,
    times unwrapped past midnight, repeated times skipped."""
    out = []
    last_t = None
    day = 0.0
    for raw in text.splitlines():
        line = raw.strip()
        if not line.startswith("$") or line[3:6] != kind:
            continue
        if not _nmea_checksum_ok(line):
            continue
        f = line.split("*")[0].split(",")
        try:
            hh, mm, ss = int(f[1][0:2]), int(f[1][2:4]), float(f[1][4:])
        except (ValueError, IndexError):
            continue
        t = hh * 3600 + mm * 60 + ss + day
        if last_t is not None and t < last_t - 43200:
            day += 86400.0
            t += 86400.0
        if last_t is not None and abs(t - last_t) < 1e-6:
            continue
        out.append((t, f))
        last_t = t
    return out


def parse_nmea_quality(text: str):
    """GGA fix quality -> (t_s, satellites, hdop) arrays (fixes only)."""
    rows = []
    for t, f in _gga_or_gst_fields(text, "GGA"):
        try:
            if len(f) < 12 or f[6] in ("", "0"):
                continue
            rows.append((t, int(f[7]), float(f[8])))
        except ValueError:
            continue
    if not rows:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    a = np.array(rows, dtype=float)
    return a[:, 0], a[:, 1], a[:, 2]


def parse_nmea_gst(text: str):
    """GST pseudorange-error statistics -> (t_s, std E/N/U (n, 3)) [m];
    empty arrays when the log has none (NMEA 0183: fields 6, 7, 8 are the
    latitude, longitude and altitude error std)."""
    rows = []
    for t, f in _gga_or_gst_fields(text, "GST"):
        try:
            rows.append((t, float(f[7]), float(f[6]), float(f[8])))
        except (ValueError, IndexError):
            continue
    if not rows:
        return np.zeros(0), np.zeros((0, 3))
    a = np.array(rows)
    return a[:, 0], a[:, 1:4]


MIN_REPLAY_FIXES = 10  # fewer fixes than this are not a recording
CONSTANT_STD = 1e-6  # [m]: an error this steady on every axis is constant


def _replay_text(path: Path) -> str:
    """The replay file's text; a folder or an unreadable file is a one-line
    ConfigError on ``path``."""
    if path.is_dir():
        raise ConfigError("path", f"{path} is a folder; expected a csv or "
                          "nmea file")
    try:
        return path.read_text(errors="replace")
    except OSError as e:
        raise ConfigError("path", f"cannot read {path}: "
                          f"{e.strerror or e}") from None


def parse_error_csv(text: str, name: str = "csv"):
    """``t,east,north,up`` rows (one header line allowed, ``#`` comments)
    -> (t, error (n, 3)); a bad row is a ConfigError on ``path`` naming
    the row (its line number): ragged, non-numeric, not finite, or a time
    that does not increase."""
    rows: list[list[float]] = []
    header_allowed = True
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = [f.strip() for f in line.split(",")]
        try:
            values = [float(f) for f in fields]
        except ValueError:
            if header_allowed:  # a header line: t,east,north,up
                header_allowed = False
                continue
            raise ConfigError("path", f"{name} row {lineno}: not a number "
                              f"in {line[:60]!r}; expected t,east,north,up"
                              ) from None
        header_allowed = False
        if len(values) != 4:
            raise ConfigError("path", f"{name} row {lineno}: {len(values)} "
                              "values; expected 4 (t,east,north,up)")
        if not all(math.isfinite(v) for v in values):
            raise ConfigError("path", f"{name} row {lineno}: a value is not "
                              "finite")
        if rows and values[0] <= rows[-1][0]:
            raise ConfigError("path", f"{name} row {lineno}: time "
                              f"{values[0]:g} does not increase (previous "
                              f"{rows[-1][0]:g})")
        rows.append(values)
    if not rows:
        return np.zeros(0), np.zeros((0, 3))
    a = np.array(rows)
    return a[:, 0], a[:, 1:4]


def _check_recording(t: np.ndarray, err: np.ndarray, name: str) -> None:
    if len(t) < MIN_REPLAY_FIXES:
        raise ConfigError("path", f"{name} has {len(t)} fixes; a replay needs "
                          f"at least {MIN_REPLAY_FIXES}")
    if np.all(err.std(axis=0) < CONSTANT_STD):
        raise ConfigError("path", f"{name}: the error has zero variance on "
                          "every axis (a constant error is not a recording)")


@functools.lru_cache(maxsize=16)
def _load_recorded_error(path: str, stamp, source: str, origin: tuple):
    p = Path(path)
    text = _replay_text(p)
    if source == "nmea":
        t, lat, lon, h = parse_nmea_gga(text)
        if origin:
            o = tuple(float(v) for v in origin)
        else:
            o = (float(lat.mean()), float(lon.mean()), float(h.mean()))
        err = geodetic_to_enu(lat, lon, h, GeoOrigin(*o))
    else:
        t, err = parse_error_csv(text, p.name)
    _check_recording(t, err, p.name)
    t = t - t[0]
    t.setflags(write=False)
    err.setflags(write=False)
    return t, err


def load_recorded_error(params: GpsParams):
    """(t, error) of a csv or nmea error source; t starts at 0. The file
    is validated (`parse_error_csv`, at least `MIN_REPLAY_FIXES` fixes, not
    constant): a bad one is a ConfigError on ``path`` naming the row."""
    path = resolve_data_path(params.path)
    try:
        st = path.stat()
        stamp = (st.st_mtime_ns, st.st_size)
    except OSError:
        stamp = None
    t, err = _load_recorded_error(str(path), stamp, params.error_source,
                                  tuple(params.nmea_origin))
    return t.copy(), err.copy()


def correlation_time(err: np.ndarray, dt: float) -> float:
    """1/e time of the mean autocorrelation of the error's axes [s]."""
    x = err - err.mean(axis=0)
    n = len(x)
    if n < 4:
        return dt
    acf = np.zeros(n)
    for j in range(x.shape[1]):
        f = np.fft.rfft(x[:, j], 2 * n)
        acf += np.fft.irfft(f * np.conj(f))[:n]
    if acf[0] <= 0:
        return dt
    acf /= acf[0]
    below = np.nonzero(acf < math.exp(-1.0))[0]
    return float(below[0] * dt) if len(below) else float(n * dt)


def _floats(v):
    return tuple(float(a) for a in v)


@functools.lru_cache(maxsize=1)
def _gauss_hermite() -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Hermite (probabilists') nodes and weights (summing to 1) for
    expectations over N(0, 1); computed on first use (numpy.polynomial is
    not imported at start-up)."""
    x, w = np.polynomial.hermite_e.hermegauss(64)
    return x, w / w.sum()


def squashed_std(std: float, bound: float) -> float:
    """Std of ``bound * tanh(x / bound)`` for x ~ N(0, std^2)."""
    if std <= 0.0:
        return 0.0
    x, w = _gauss_hermite()
    return bound * math.sqrt(float(np.dot(w, np.tanh((std / bound) * x) ** 2)))


# --- the error model ------------------------------------------------------


class GpsErrorModel:
    """Numerical core of the error; ``step(state, k, t)`` -> (error, state).

    ``state`` (9) is [drift core g (3), its velocity (3), multipath (3)]
    for the synthetic source and unused for the recorded ones. Per axis the
    slow error is ``B tanh((g + j) / B)`` (B = ``error_bound``, times
    ``vertical_scale`` on z), so it never exceeds B whatever the seed.
    """

    STATE_SIZE = 9

    def __init__(self, params: GpsParams):
        self.params = params
        dt = params.period
        self.dt = dt
        axis_scale = np.array([1.0, 1.0, params.vertical_scale])
        self.axis_scale = axis_scale
        self.recorded = None
        if params.error_source != "synthetic":
            t, err = load_recorded_error(params)
            self.recorded = (t, err)
            # Loop length: one sample period past the last sample.
            gap = float(np.median(np.diff(t))) if len(t) > 1 else dt
            self.loop_s = float(t[-1] + gap)
        self.v_a, self.v_s = gauss_markov_coefficients(
            dt, params.drift_velocity_tau_s, self._core_velocity_std()
        )
        self.d_a = math.exp(-dt / params.drift_tau_s)
        self.bound = params.error_bound * axis_scale
        self.inv_bound = 1.0 / params.error_bound
        self.j_a = math.exp(-dt / params.multipath_tau_s)
        self.j_p = 1.0 - math.exp(-params.multipath_rate_hz * dt)
        self.normals = CounterNoise(params.seed, 201, 6)
        self.uniforms = CounterNoise(params.seed, 202, 6, kind="uniform")
        # fix quality: own streams (the thesis's draws are untouched)
        self.sat_a, self.sat_s = gauss_markov_coefficients(
            dt, params.satellites_tau_s, params.satellites_std)
        self.sat_noise = CounterNoise(params.seed, 204, 1)
        self.recorded_quality = None
        if params.error_source == "nmea":
            self.recorded_quality = self._load_recorded_quality()

    def _load_recorded_quality(self):
        text = resolve_data_path(self.params.path).read_text(
            errors="replace")
        tq, sats, hdop = parse_nmea_quality(text)
        tg, gst = parse_nmea_gst(text)
        t0 = tq[0] if len(tq) else 0.0
        return (tq - t0, sats, hdop, tg - t0, gst)

    def initial_quality(self) -> np.ndarray:
        """The satellites' latent wander at t = 0 (stationary law)."""
        rng = np.random.default_rng([self.params.seed, 205])
        return np.array([self.params.satellites_std * rng.standard_normal()])

    def quality(self, latent: float, t: float):
        """(satellites, hdop, reported accuracy (3)) at time ``t``."""
        p = self.params
        if self.recorded_quality is not None:
            tq, sats, hdop, tg, gst = self.recorded_quality
            if len(tq):
                i = max(0, int(np.searchsorted(
                    tq, math.fmod(t, self.loop_s), side="right")) - 1)
                n, h = float(sats[i]), float(hdop[i])
                if len(tg):
                    j = max(0, int(np.searchsorted(
                        tg, math.fmod(t, self.loop_s), side="right")) - 1)
                    return n, h, gst[j].copy()
                return n, h, self.reported_accuracy(h)
        n = float(min(max(round(p.satellites_mean + latent), 4),
                      p.satellites_max))
        h = p.hdop_at(n)
        return n, h, self.reported_accuracy(h)

    def reported_accuracy(self, hdop: float) -> np.ndarray:
        """The receiver's per-axis 1-sigma E/N/U at ``hdop``."""
        p = self.params
        if p.reported_uere <= 0.0:
            return np.array(self.declared_noise().total_std)
        h = p.reported_uere * hdop / math.sqrt(2.0)
        return np.array([h, h, p.reported_uere * p.vdop_ratio * hdop])

    def quality_step(self, latent: float, k: int) -> float:
        """The satellites' latent wander after tick ``k``."""
        if self.sat_s == 0.0 and self.sat_a == 1.0:
            return latent
        return self.sat_a * latent + self.sat_s * float(
            self.sat_noise.row(k)[0])

    def error_scale(self, hdop: float) -> float:
        """Multiplier of the synthetic error at ``hdop`` (1 when off)."""
        if not self.params.hdop_scales_error:
            return 1.0
        return hdop / self.params.reference_hdop

    def _core_velocity_std(self) -> float:
        """Velocity std giving the core g its stationary std.

        For g' = -a g + v, v' = -b v + w: var g = var v / (a (a + b)).
        """
        a = 1.0 / self.params.drift_tau_s
        b = 1.0 / self.params.drift_velocity_tau_s
        return self.params.drift_std * math.sqrt(a * (a + b))

    def initial_state(self) -> np.ndarray:
        """Drift drawn from its stationary law (the error at t = 0)."""
        p = self.params
        rng = np.random.default_rng([p.seed, 203])
        s = np.zeros(self.STATE_SIZE)
        s[0:3] = p.drift_std * rng.standard_normal(3)
        s[3:6] = self._core_velocity_std() * rng.standard_normal(3)
        return s

    def declared_noise(self) -> GpsNoise:
        if getattr(self, "_declared", None) is None:
            self._declared = self._declared_noise()
        return self._declared

    def _declared_noise(self) -> GpsNoise:
        p = self.params
        if self.recorded is not None:
            t, err = self.recorded
            std = err.std(axis=0)
            dt = float(np.median(np.diff(t))) if len(t) > 1 else p.period
            diffs = np.diff(err, axis=0)
            white = diffs.std(axis=0) / math.sqrt(2.0) if len(err) > 2 \
                else std
            white = np.minimum(white, std)
            bias = np.sqrt(np.maximum(std**2 - white**2, 1e-6))
            tau = max(correlation_time(err, dt), 1.0)
            white = np.maximum(white, 0.05)  # the receiver's resolution
            return GpsNoise(_floats(std), _floats(white), _floats(bias), tau)
        # shot noise: rate x E[amplitude^2] x tau / 2
        jump_var = (
            p.multipath_rate_hz * 2.0 * p.multipath_scale**2
            * p.multipath_tau_s / 2.0
        )
        # the bound squashes drift + multipath; their sum taken Gaussian
        slow = squashed_std(math.sqrt(p.drift_std**2 + jump_var),
                            p.error_bound)
        # error x HDOP(t)/HDOP(mean): the RMS factor scales both parts
        factor = self.hdop_error_rms_factor()
        bias = slow * self.axis_scale * factor
        white = p.white_std * self.axis_scale * factor
        total = np.sqrt(bias**2 + white**2)
        return GpsNoise(_floats(total), _floats(white), _floats(bias),
                        p.drift_tau_s)

    def hdop_error_rms_factor(self) -> float:
        """sqrt(E[(HDOP / HDOP(mean))^2]) over the satellites' stationary
        law (1 when ``hdop_scales_error`` is off): what the HDOP scaling
        does to the error's std. With the realistic profile (7 +- 2) it is
        1.18: declared per-axis std 3.63 -> 4.26 m (the module docstring's
        4000 s run measured 4.2 / 4.0 m)."""
        p = self.params
        if not p.hdop_scales_error or p.satellites_std == 0:
            return 1.0
        x, w = _gauss_hermite()
        n = np.clip(np.round(p.satellites_mean + p.satellites_std * x),
                    4, p.satellites_max)
        m2 = (p.hdop_geometry**2 / (n - 3.0)) / p.reference_hdop**2
        return float(math.sqrt(np.dot(w, m2)))

    def recorded_error(self, t: float) -> np.ndarray:
        tr, err = self.recorded
        u = math.fmod(t, self.loop_s)
        # wrap the interpolation across the loop seam
        tt = np.append(tr, self.loop_s)
        e = np.vstack([err, err[:1]])
        return np.array([np.interp(u, tt, e[:, j]) for j in range(3)])

    def step(self, state, k, t):
        """The error at tick ``k`` (time ``t``) and the next model state."""
        if self.recorded is not None:
            return self.recorded_error(t), state
        n = self.normals.row(k)
        u = self.uniforms.row(k)
        p = self.params
        g, v, j = state[0:3], state[3:6], state[6:9]
        g_new = self.d_a * g + self.dt * v
        v_new = self.v_a * v + self.v_s * n[0:3]
        jump = u[0:3] < self.j_p
        centred = u[3:6] - 0.5
        amp = -p.multipath_scale * np.sign(centred) * np.log1p(
            -2.0 * np.abs(centred)
        )
        j_new = self.j_a * j + np.where(jump, amp, 0.0)
        slow = self.bound * np.tanh((g + j) * self.inv_bound)
        error = slow + p.white_std * self.axis_scale * n[3:6]
        return error, np.concatenate([g_new, v_new, j_new])


class GlitchModel:
    """Numerical core of the glitches; ``step(state, k)`` -> (offset, state).

    ``state`` (6) is [offset (3), fixes left, count, active]; at tick ``k``
    a glitch starts with probability ``p_start`` if none is on, drawing its
    offset and its length (geometric, mean ``glitch_mean_fixes``).
    """

    STATE_SIZE = 6

    def __init__(self, params: GpsParams):
        self.params = params
        self.on = params.glitch_rate_hz > 0.0
        self.p_start = 1.0 - math.exp(-params.glitch_rate_hz * params.period)
        self.scale = params.glitch_std * np.array(
            [1.0, 1.0, params.vertical_scale])
        m = params.glitch_mean_fixes
        self.log_stay = math.log(1.0 - 1.0 / m) if m > 1.0 else -math.inf
        # own streams: the error model's draws are untouched
        self.uniforms = CounterNoise(params.seed, 206, 2, kind="uniform")
        self.normals = CounterNoise(params.seed, 207, 3)

    def length(self, u: float) -> int:
        """Fixes of a glitch from a uniform ``u`` (geometric, >= 1)."""
        if self.log_stay == -math.inf:
            return 1
        return 1 + int(math.floor(math.log(1.0 - u) / self.log_stay))

    def step(self, state, k):
        offset, left, count = state[0:3], float(state[3]), float(state[4])
        if left <= 0.0:
            u = self.uniforms.row(k)
            if u[0] < self.p_start:
                offset = self.scale * self.normals.row(k)
                left, count = float(self.length(float(u[1]))), count + 1.0
            else:
                offset = np.zeros(3)
        active = left > 0.0
        out = offset if active else np.zeros(3)
        return out, np.array([*out, left - 1.0 if active else 0.0, count,
                              1.0 if active else 0.0])


class Gps(LeafSystem):
    """GPS receiver: position = true position + error, sampled at 5 Hz.

    .. pydrake_system::
        name: Gps
        input_ports:
        - state
        output_ports:
        - position
        - error

    ``position`` (3, world ENU m) holds the last fix (NaN before the first
    at t = 0); ``error`` (3) is that
    fix's error (for plots; an estimator must not read it). Fix quality:
    ``hdop`` (1), ``satellites`` (1) and ``reported_accuracy`` (3, the
    receiver's own per-axis 1-sigma E/N/U [m]; an estimator may read it).
    Glitches (`GlitchModel`): ``glitch`` (1, 1 while one is on; the fix
    and ``error`` include its jump) and ``glitch_count`` (1, so far).
    """

    def __init__(self, params: GpsParams = GpsParams()):
        super().__init__()
        self.params = params
        self.model = GpsErrorModel(params)
        self.noise = self.model.declared_noise()
        self._state = self.DeclareVectorInputPort("state", 12)
        # no fix before the first tick
        self._position = self.DeclareDiscreteState(np.full(3, np.nan))
        self._error = self.DeclareDiscreteState(np.full(3, np.nan))
        self._model_state = self.DeclareDiscreteState(
            self.model.initial_state()
        )
        self._tick = self.DeclareDiscreteState(1)
        n0, h0, acc0 = self.model.quality(
            float(self.model.initial_quality()[0]), 0.0)
        self._latent = self.DeclareDiscreteState(self.model.initial_quality())
        self._hdop = self.DeclareDiscreteState(np.array([h0]))
        self._satellites = self.DeclareDiscreteState(np.array([n0]))
        self._accuracy = self.DeclareDiscreteState(np.asarray(acc0, float))
        self._quality_varies = (params.satellites_std > 0
                                or params.error_source == "nmea")
        self.DeclareStateOutputPort("position", self._position)
        self.DeclareStateOutputPort("error", self._error)
        self.DeclareStateOutputPort("hdop", self._hdop)
        self.DeclareStateOutputPort("satellites", self._satellites)
        self.DeclareStateOutputPort("reported_accuracy", self._accuracy)
        self.glitches = GlitchModel(params)
        self._glitch = self.DeclareDiscreteState(GlitchModel.STATE_SIZE)
        self.DeclareVectorOutputPort(
            "glitch", 1, lambda c, o: o.SetAtIndex(
                0, c.get_discrete_state(self._glitch).GetAtIndex(5)),
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "glitch_count", 1, lambda c, o: o.SetAtIndex(
                0, c.get_discrete_state(self._glitch).GetAtIndex(4)),
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(
            params.period, 0.0, self._update
        )

    def _update(self, context, discrete_state):
        x = self._state.Eval(context)
        k = int(context.get_discrete_state(self._tick).GetAtIndex(0))
        s = context.get_discrete_state(self._model_state).value()
        error, s_new = self.model.step(s, k, context.get_time())
        if self._quality_varies:
            latent = float(context.get_discrete_state(self._latent)
                           .GetAtIndex(0))
            n, h, acc = self.model.quality(latent, context.get_time())
            discrete_state.set_value(self._hdop, [h])
            discrete_state.set_value(self._satellites, [n])
            discrete_state.set_value(self._accuracy, acc)
            discrete_state.set_value(
                self._latent, [self.model.quality_step(latent, k)])
            if self.model.recorded is None:
                error = error * self.model.error_scale(h)
        if self.glitches.on:
            jump, g = self.glitches.step(
                context.get_discrete_state(self._glitch).value(), k)
            discrete_state.set_value(self._glitch, g)
            error = error + jump
        discrete_state.set_value(self._position, x[0:3] + error)
        discrete_state.set_value(self._error, error)
        discrete_state.set_value(self._model_state, s_new)
        discrete_state.set_value(self._tick, [k + 1])
