"""The local frame on the globe: world ENU <-> geodetic about ``gcs.origin``, and the messages that carry it.

The conversions are pymap3d's (``enu2geodetic``, ``geodetic2enu``, WGS-84),
a maintained library tested against the standard references, not formulas
written here: a flat-earth shortcut is off by centimetres already a few
hundred metres out, and hand-written ellipsoid maths is easy to get subtly
wrong. The origin's altitude is taken as AMSL and the ellipsoid's height
above it as the altitude (the geoid's undulation is constant to well under a
millimetre across a room, so it cancels in everything relative).

GLOBAL_POSITION_INT and HOME_POSITION are built here from a position in
world ENU: lat/lon in degE7, altitudes in mm, velocities in cm/s NED,
heading in cdeg from north (NED only at this boundary, through
``mavlink_dialect/frames.py``).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import pymap3d

from mavlink_dialect.frames import enu_to_ned, q_enu_flu_to_ned_frd, yaw_enu_to_ned
from offboard.mav_common import Msg


@dataclass(frozen=True)
class Origin:
    """The local frame's origin: latitude, longitude (deg, WGS-84), altitude (m AMSL)."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    @classmethod
    def from_config(cls, gcs) -> Origin:
        return cls(*(float(v) for v in gcs.origin))


def enu_to_geodetic(p_w: Sequence[float], origin: Origin) -> tuple[float, float, float]:
    """World ENU position (m) to (lat deg, lon deg, alt m AMSL)."""
    lat, lon, alt = pymap3d.enu2geodetic(float(p_w[0]), float(p_w[1]), float(p_w[2]),
                                         origin.lat_deg, origin.lon_deg, origin.alt_m)
    return float(lat), float(lon), float(alt)


def geodetic_to_enu(lat_deg: float, lon_deg: float, alt_m: float, origin: Origin) -> tuple[float, float, float]:
    """(lat deg, lon deg, alt m AMSL) to world ENU (m) about ``origin``."""
    e, n, u = pymap3d.geodetic2enu(float(lat_deg), float(lon_deg), float(alt_m),
                                   origin.lat_deg, origin.lon_deg, origin.alt_m)
    return float(e), float(n), float(u)


def _i32(v: float) -> int:
    return int(max(-2 ** 31, min(2 ** 31 - 1, round(v))))


def _i16(v: float) -> int:
    return int(max(-2 ** 15, min(2 ** 15 - 1, round(v))))


def global_position_int(p_w: Sequence[float], v_w: Sequence[float], yaw_w: float, origin: Origin,
                        time_boot_ms: int, home_alt_m: float | None = None) -> Msg:
    """GLOBAL_POSITION_INT of a vehicle at ``p_w`` moving at ``v_w`` (world ENU) with yaw ``yaw_w`` (rad, ENU).

    ``relative_alt`` is above home (``home_alt_m``, AMSL; the origin's when None);
    ``hdg`` is the heading from north in cdeg, 0..35999."""
    lat, lon, alt = enu_to_geodetic(p_w, origin)
    vn, ve, vd = enu_to_ned(v_w)
    hdg = math.degrees(yaw_enu_to_ned(yaw_w)) % 360.0
    home = origin.alt_m if home_alt_m is None else home_alt_m
    return Msg("GLOBAL_POSITION_INT", {
        "time_boot_ms": int(time_boot_ms) & 0xFFFFFFFF, "lat": _i32(lat * 1e7), "lon": _i32(lon * 1e7),
        "alt": _i32(alt * 1e3), "relative_alt": _i32((alt - home) * 1e3), "vx": _i16(vn * 100.0),
        "vy": _i16(ve * 100.0), "vz": _i16(vd * 100.0), "hdg": round(hdg * 100.0) % 36000})


def home_position(p_home_w: Sequence[float], origin: Origin, yaw_w: float = 0.0) -> Msg:
    """HOME_POSITION of a home at ``p_home_w`` (world ENU, usually where it was armed).

    Position in degE7 / mm AMSL, and the local x, y, z in NED (m); ``q`` is the
    home heading (world NED from the FLU body at ``yaw_w``); the approach vector is zero (none)."""
    lat, lon, alt = enu_to_geodetic(p_home_w, origin)
    x, y, z = enu_to_ned(p_home_w)
    half = 0.5 * float(yaw_w)
    q = q_enu_flu_to_ned_frd((math.cos(half), 0.0, 0.0, math.sin(half)))
    return Msg("HOME_POSITION", {
        "latitude": _i32(lat * 1e7), "longitude": _i32(lon * 1e7), "altitude": _i32(alt * 1e3),
        "x": float(x), "y": float(y), "z": float(z), "q": [float(c) for c in q],
        "approach_x": 0.0, "approach_y": 0.0, "approach_z": 0.0, "time_usec": 0})
