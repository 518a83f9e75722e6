"""Geodesy on the WGS-84 ellipsoid: the world frame's geodetic anchor.

The simulation's world frame is local ENU (x east, y north, z up) anchored
at a `GeoOrigin`. The conversions are exact on the ellipsoid (geodetic ->
ECEF -> ENU and back), not a flat-earth approximation. Used by the GPS
receiver (`uavlab.systems.sensors.gps`) and the map export (`uavlab.geo`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavlab.systems.validation import ConfigError

# WGS-84 ellipsoid.
WGS84_A = 6378137.0  # semi-major axis [m]
WGS84_F = 1.0 / 298.257223563  # flattening
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared
WGS84_B = WGS84_A * (1.0 - WGS84_F)  # semi-minor axis [m]
WGS84_EP2 = (WGS84_A**2 - WGS84_B**2) / WGS84_B**2  # second ecc. squared


@dataclass(frozen=True)
class GeoOrigin:
    """The geodetic point where the world frame's ENU origin sits.

    Default: the Heudiasyc laboratory, Université de Technologie de
    Compiègne (Royallieu research centre), where the thesis's outdoor
    quadrotor (section 2.1) was flown.
    """

    latitude: float = 49.40033  # [deg], north positive
    longitude: float = 2.80049  # [deg], east positive
    height: float = 41.0  # ellipsoidal height of the ground there [m]

    def __post_init__(self):
        if not (math.isfinite(self.latitude)
                and -90.0 <= self.latitude <= 90.0):
            raise ConfigError("latitude", "must be within [-90, 90] degrees")
        if not (math.isfinite(self.longitude)
                and -180.0 <= self.longitude <= 180.0):
            raise ConfigError("longitude",
                              "must be within [-180, 180] degrees")
        if not (math.isfinite(self.height)
                and -1000.0 <= self.height <= 10000.0):
            raise ConfigError("height", "must be within [-1000, 10000] m")


def geodetic_to_ecef(lat_deg, lon_deg, height):
    """Earth-centred, earth-fixed coordinates (N, 3) of geodetic points."""
    lat = np.radians(np.asarray(lat_deg, float))
    lon = np.radians(np.asarray(lon_deg, float))
    h = np.asarray(height, float)
    sin_lat = np.sin(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sin_lat**2)
    x = (n + h) * np.cos(lat) * np.cos(lon)
    y = (n + h) * np.cos(lat) * np.sin(lon)
    z = (n * (1.0 - WGS84_E2) + h) * sin_lat
    return np.stack([x, y, z], axis=-1)


def ecef_to_geodetic(ecef):
    """Geodetic (lat [deg], lon [deg], height [m]) of ECEF points (N, 3).

    Bowring's method with two refinements: sub-millimetre for any point
    near the Earth's surface.
    """
    ecef = np.asarray(ecef, float)
    x, y, z = ecef[..., 0], ecef[..., 1], ecef[..., 2]
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    beta = np.arctan2(z * WGS84_A, p * WGS84_B)  # parametric latitude
    for _ in range(3):
        lat = np.arctan2(z + WGS84_EP2 * WGS84_B * np.sin(beta)**3,
                         p - WGS84_E2 * WGS84_A * np.cos(beta)**3)
        beta = np.arctan2((1.0 - WGS84_F) * np.sin(lat), np.cos(lat))
    sin_lat = np.sin(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sin_lat**2)
    cos_lat = np.cos(lat)
    # Height from whichever of p, z is better conditioned at this latitude.
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(np.abs(cos_lat) > 1e-3,
                     p / cos_lat - n,
                     z / sin_lat - n * (1.0 - WGS84_E2))
    return np.degrees(lat), np.degrees(lon), h


def _enu_rotation(origin: GeoOrigin) -> np.ndarray:
    """R_EN (3x3): columns are the east, north, up unit vectors in ECEF."""
    lat = math.radians(origin.latitude)
    lon = math.radians(origin.longitude)
    sl, cl = math.sin(lat), math.cos(lat)
    so, co = math.sin(lon), math.cos(lon)
    east = [-so, co, 0.0]
    north = [-sl * co, -sl * so, cl]
    up = [cl * co, cl * so, sl]
    return np.array([east, north, up]).T


def enu_to_geodetic(enu, origin: GeoOrigin = GeoOrigin()):
    """(lat [deg], lon [deg], height [m]) of local ENU points (N, 3)."""
    enu = np.asarray(enu, float).reshape(-1, 3)
    p0 = geodetic_to_ecef(origin.latitude, origin.longitude, origin.height)
    ecef = p0 + enu @ _enu_rotation(origin).T
    return ecef_to_geodetic(ecef)


def geodetic_to_enu(lat_deg, lon_deg, height,
                    origin: GeoOrigin = GeoOrigin()) -> np.ndarray:
    """Local ENU (N, 3) [m] of geodetic points, the inverse of the above."""
    p0 = geodetic_to_ecef(origin.latitude, origin.longitude, origin.height)
    ecef = geodetic_to_ecef(lat_deg, lon_deg, height).reshape(-1, 3)
    return (ecef - p0) @ _enu_rotation(origin)
