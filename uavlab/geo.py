"""GPS map export (Fig. 2-5): tracks in geodetic WGS-84 coordinates.

The thesis's ground station showed the drone on Google Maps from its GPS
(Fig. 2-5). Here every run with a GPS writes its true, measured and
estimated tracks as GeoJSON (RFC 7946: ``[longitude, latitude, height]``)
and KML, so any map tool (QGIS, geojson.io, Google Earth) shows them, and a
map-style PNG that needs no tiles (no network).

The simulation's world frame is local ENU (x east, y north, z up),
anchored at a configurable `GeoOrigin`; the exact WGS-84 conversions live
in `uavlab.systems.geodesy` and are re-exported here.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from uavlab.systems.geodesy import (  # noqa: F401 - re-exported
    WGS84_A,
    WGS84_B,
    WGS84_E2,
    WGS84_EP2,
    WGS84_F,
    GeoOrigin,
    ecef_to_geodetic,
    enu_to_geodetic,
    geodetic_to_ecef,
    geodetic_to_enu,
)

MAX_POINTS_PER_TRACK = 5000  # map files stay small for hour-long runs


@dataclass(frozen=True)
class Track:
    """One named track in the world frame: times (N,) and ENU points (N, 3).

    Rows with a non-finite coordinate (a GPS dropout) are dropped on export.
    """

    name: str
    t: np.ndarray
    position: np.ndarray
    color: str = "#1f77b4"  # hex RGB, used by the KML and the PNG
    kind: str = "true"  # true | measured | estimated | reference

    def finite(self) -> tuple[np.ndarray, np.ndarray]:
        """Times and positions of the rows that are finite, decimated to at
        most `MAX_POINTS_PER_TRACK`."""
        p = np.asarray(self.position, float).reshape(-1, 3)
        t = np.asarray(self.t, float).reshape(-1)
        if t.size != len(p):
            t = np.arange(len(p), dtype=float)
        keep = np.all(np.isfinite(p), axis=1) & np.isfinite(t)
        t, p = t[keep], p[keep]
        if len(p) > MAX_POINTS_PER_TRACK:
            step = int(math.ceil(len(p) / MAX_POINTS_PER_TRACK))
            idx = np.unique(np.append(np.arange(0, len(p), step), len(p) - 1))
            t, p = t[idx], p[idx]
        return t, p


def _geodetic_rows(track: Track, origin: GeoOrigin):
    t, p = track.finite()
    lat, lon, h = enu_to_geodetic(p, origin)
    return t, np.atleast_1d(lat), np.atleast_1d(lon), np.atleast_1d(h)


def geojson(tracks, origin: GeoOrigin = GeoOrigin()) -> dict:
    """A FeatureCollection: one LineString Feature per track (a Point when it
    has a single sample), plus its start time, end time and kind."""
    features = []
    for track in tracks:
        t, lat, lon, h = _geodetic_rows(track, origin)
        coords = [[round(float(a), 9), round(float(b), 9), round(float(c), 3)]
                  for a, b, c in zip(lon, lat, h)]
        if not coords:
            continue
        geometry = ({"type": "LineString", "coordinates": coords}
                    if len(coords) >= 2
                    else {"type": "Point", "coordinates": coords[0]})
        features.append({
            "type": "Feature",
            "geometry": geometry,
            "properties": {
                "name": track.name, "kind": track.kind,
                "color": track.color, "points": len(coords),
                "t_start": float(t[0]), "t_end": float(t[-1]),
            },
        })
    return {
        "type": "FeatureCollection",
        "features": features,
        "properties": {"origin": dataclasses.asdict(origin),
                       "frame": "world x east, y north, z up (ENU)"},
    }


def write_geojson(path, tracks, origin: GeoOrigin = GeoOrigin()) -> Path:
    path = Path(path)
    path.write_text(json.dumps(geojson(tracks, origin)) + "\n")
    return path


def _kml_color(hex_rgb: str, alpha: int = 255) -> str:
    """KML's aabbggrr from '#rrggbb'."""
    h = hex_rgb.lstrip("#")
    r, g, b = h[0:2], h[2:4], h[4:6]
    return f"{alpha:02x}{b}{g}{r}"


def kml(tracks, origin: GeoOrigin = GeoOrigin()) -> str:
    """A KML document: one styled LineString Placemark per track.

    Heights are written relative to the ground at the origin
    (``relativeToGround``): the ellipsoidal height minus `origin.height`.
    """
    parts = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<kml xmlns="http://www.opengis.net/kml/2.2">',
             "<Document>", "<name>uavlab GPS map</name>"]
    for i, track in enumerate(tracks):
        t, lat, lon, h = _geodetic_rows(track, origin)
        if len(lat) == 0:
            continue
        style = f"track{i}"
        coords = " ".join(f"{b:.9f},{a:.9f},{c - origin.height:.3f}"
                          for a, b, c in zip(lat, lon, h))
        geometry = "LineString" if len(lat) >= 2 else "Point"
        parts += [
            f'<Style id="{style}"><LineStyle><color>'
            f"{_kml_color(track.color)}</color><width>3</width></LineStyle>"
            f"<IconStyle><color>{_kml_color(track.color)}</color>"
            "</IconStyle></Style>",
            "<Placemark>",
            f"<name>{escape(track.name)}</name>",
            f"<description>{escape(track.kind)} track, t = {t[0]:.2f} to "
            f"{t[-1]:.2f} s, {len(lat)} points</description>",
            f"<styleUrl>#{style}</styleUrl>",
            f"<{geometry}><altitudeMode>relativeToGround</altitudeMode>"
            f"<coordinates>{coords}</coordinates></{geometry}>",
            "</Placemark>",
        ]
    parts += ["</Document>", "</kml>"]
    return "\n".join(parts) + "\n"


def write_kml(path, tracks, origin: GeoOrigin = GeoOrigin()) -> Path:
    path = Path(path)
    path.write_text(kml(tracks, origin))
    return path


def plot_map(path, tracks, origin: GeoOrigin = GeoOrigin(),
             title: str = "GPS localization (Fig. 2-5)") -> Path:
    """A map-style PNG: longitude/latitude axes at true scale (a degree of
    longitude is cos(latitude) of a degree of latitude), a metre scale bar,
    a north arrow and the origin; the tracks drawn over a land-coloured
    background (no map tiles: nothing downloads)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 7.0))
    ax.set_facecolor("#eef2e6")
    lon_all, lat_all = [origin.longitude], [origin.latitude]
    for track in tracks:
        _, lat, lon, _ = _geodetic_rows(track, origin)
        if len(lat) == 0:
            continue
        lon_all += list(lon)
        lat_all += list(lat)
        style = {"measured": dict(ls="none", marker=".", ms=3, alpha=0.6),
                 "reference": dict(ls="--", lw=1.2)}.get(
                     track.kind, dict(ls="-", lw=1.8))
        ax.plot(lon, lat, color=track.color, label=track.name, **style)
        ax.plot(lon[0], lat[0], "o", color=track.color, ms=5)
    ax.plot(origin.longitude, origin.latitude, "k+", ms=12, mew=2,
            label=f"origin ({origin.latitude:.5f}, {origin.longitude:.5f})")
    ax.set_aspect(1.0 / math.cos(math.radians(origin.latitude)))
    pad_lat = max(1e-5, 0.08 * (max(lat_all) - min(lat_all)))
    pad_lon = max(1e-5, 0.08 * (max(lon_all) - min(lon_all)))
    ax.set_xlim(min(lon_all) - pad_lon, max(lon_all) + pad_lon)
    ax.set_ylim(min(lat_all) - pad_lat, max(lat_all) + pad_lat)
    ax.ticklabel_format(useOffset=False, style="plain")
    ax.set_xlabel("longitude [deg]")
    ax.set_ylabel("latitude [deg]")
    ax.grid(True, color="white", lw=1.0)
    _scale_bar(ax, origin)
    ax.annotate("N", xy=(0.95, 0.95), xytext=(0.95, 0.85),
                xycoords="axes fraction", ha="center", fontsize=12,
                fontweight="bold",
                arrowprops=dict(arrowstyle="-|>", color="k"))
    ax.set_title(title)
    ax.legend(loc="lower left", fontsize=8, framealpha=0.9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _scale_bar(ax, origin: GeoOrigin) -> None:
    """A round-length bar (1, 2, 5 x 10^k m) about a fifth of the width."""
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    metres_per_deg = (math.pi / 180.0) * WGS84_A * math.cos(
        math.radians(origin.latitude))
    target = 0.2 * (x1 - x0) * metres_per_deg
    k = 10 ** math.floor(math.log10(max(target, 1e-3)))
    length = max(m * k for m in (1, 2, 5) if m * k <= max(target, k))
    bx = x1 - 0.05 * (x1 - x0) - length / metres_per_deg
    by = y0 + 0.06 * (y1 - y0)
    ax.plot([bx, bx + length / metres_per_deg], [by, by], "k-", lw=4,
            solid_capstyle="butt")
    label = f"{length:g} m" if length >= 1 else f"{length * 100:g} cm"
    ax.text(bx + 0.5 * length / metres_per_deg, by + 0.02 * (y1 - y0), label,
            ha="center", va="bottom", fontsize=9)


# Which log groups are which track, for `tracks_from_log`.
TRUE_GROUPS = ("truth", "mocap")
MEASURED_GROUPS = ("gps",)
COLORS = {"true": "#1f1f1f", "measured": "#d62728",
          "reference": "#7f7f7f"}
ESTIMATE_COLORS = ("#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf")


def _validity(log: dict, group: str, t) -> np.ndarray | None:
    """The fixes' validity at times `t` from ``<group>/valid`` or a
    ``<group>_valid/valid`` group (nearest earlier sample), else None."""
    for key, t_key in ((f"{group}/valid", f"{group}/t"),
                       (f"{group}_valid/valid", f"{group}_valid/t")):
        if key not in log:
            continue
        valid = np.asarray(log[key], float).reshape(-1) > 0.5
        if valid.size == len(t):
            return valid
        tv = np.asarray(log.get(t_key, []), float).reshape(-1)
        if tv.size == valid.size and tv.size > 0:
            idx = np.clip(np.searchsorted(tv, t, side="right") - 1, 0,
                          tv.size - 1)
            return valid[idx]
    return None


def tracks_from_log(log: dict) -> list[Track]:
    """The true, measured and estimated tracks found in a run's log.

    ``truth/position`` is the true track, ``gps/position`` the measured one
    (samples with ``gps/valid`` or ``gps_valid/valid`` false, or NaN, are
    dropped), ``reference/position``
    the reference, and every other group with an N x 3 ``<group>/position``
    (``ekf``, ``pf``, ``estimate``...) an estimated track named after it.
    """
    tracks = []
    estimates = 0
    groups = sorted({k.split("/", 1)[0] for k in log
                     if k.endswith("/position")})
    order = ([g for g in TRUE_GROUPS if g in groups]
             + [g for g in MEASURED_GROUPS if g in groups]
             + [g for g in groups
                if g not in TRUE_GROUPS + MEASURED_GROUPS])
    for group in order:
        p = np.asarray(log[f"{group}/position"], float)
        if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
            continue
        t = np.asarray(log.get(f"{group}/t", np.arange(len(p))), float)
        if group in TRUE_GROUPS:
            kind, name = "true", f"true ({group})"
        elif group in MEASURED_GROUPS:
            kind, name = "measured", f"measured ({group})"
            valid = _validity(log, group, t)
            if valid is not None:
                p = np.where(valid[:, None], p, np.nan)
        elif group == "reference":
            kind, name = "reference", "reference"
        else:
            kind, name = "estimated", f"estimated ({group})"
        if kind == "estimated":
            color = ESTIMATE_COLORS[estimates % len(ESTIMATE_COLORS)]
            estimates += 1
        else:
            color = COLORS[kind]
        tracks.append(Track(name, t, p, color=color, kind=kind))
    return tracks


def find_origin(config) -> GeoOrigin:
    """The first `GeoOrigin` inside a (nested) config dataclass, else the
    default one."""
    found = _find_origin_or_none(config)
    return found if found is not None else GeoOrigin()


def _find_origin_or_none(value):
    if isinstance(value, GeoOrigin):
        return value
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            found = _find_origin_or_none(getattr(value, f.name))
            if found is not None:
                return found
    return None


def write_gps_map(config, log: dict, out_dir, *, png: bool = True
                  ) -> list[Path]:
    """Writes ``gps_map.geojson``, ``gps_map.kml`` and (with `png`)
    ``plots/gps_map.png`` for a run whose log has ``gps/position``.

    The origin is the first `GeoOrigin` field found in `config` (e.g.
    ``config.map_origin``), else `GeoOrigin()`. Returns the written paths;
    nothing (an empty list) when the log has no GPS.
    """
    if "gps/position" not in log:
        return []
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    origin = find_origin(config)
    tracks = tracks_from_log(log)
    paths = [write_geojson(out_dir / "gps_map.geojson", tracks, origin),
             write_kml(out_dir / "gps_map.kml", tracks, origin)]
    if png:
        plot_dir = out_dir / "plots"
        plot_dir.mkdir(parents=True, exist_ok=True)
        paths.append(plot_map(plot_dir / "gps_map.png", tracks, origin))
    return paths
