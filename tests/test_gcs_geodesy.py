"""GLOBAL_POSITION_INT and HOME_POSITION from world ENU and gcs.origin via pymap3d (offboard/geodesy.py)."""
import math

import pytest
from pymavlink.dialects.v20 import common

from configs.schema import load_config
from offboard.geodesy import Origin, enu_to_geodetic, geodetic_to_enu, global_position_int, home_position

A = 6378137.0                      # WGS-84 semi-major axis, m
E2 = 6.69437999014e-3              # WGS-84 first eccentricity squared


def test_known_points_on_the_equator_match_the_radii_of_curvature():
    """Independent check: at (0, 0, 0) 100 m north moves the latitude by 100 / M, M = a (1 - e^2) (the
    meridian radius there), and 100 m east the longitude by 100 / a (the prime vertical's); good to well
    under a millimetre at 100 m."""
    o = Origin(0.0, 0.0, 0.0)
    lat, lon, alt = enu_to_geodetic((0.0, 100.0, 0.0), o)
    assert lat == pytest.approx(math.degrees(100.0 / (A * (1 - E2))), abs=1e-9) and abs(lon) < 1e-12
    lat, lon, alt = enu_to_geodetic((100.0, 0.0, 0.0), o)
    assert lon == pytest.approx(math.degrees(100.0 / A), abs=1e-9) and abs(lat) < 1e-12
    assert alt == pytest.approx(100.0 ** 2 / (2 * A), abs=1e-5)     # the tangent plane rises off the globe


def test_round_trip_about_the_configured_origin():
    o = Origin.from_config(load_config("hover").gcs)
    assert (o.lat_deg, o.lon_deg, o.alt_m) == (47.397742, 8.545594, 488.0)
    for p in [(0.0, 0.0, 0.0), (1.0, -2.0, 1.5), (2.5, 2.5, 3.0)]:
        assert geodetic_to_enu(*enu_to_geodetic(p, o), o) == pytest.approx(p, abs=1e-6)


def test_global_position_int_fields_and_packing():
    o = Origin(47.397742, 8.545594, 488.0)
    m = global_position_int((0.0, 0.0, 1.5), (1.0, 0.0, -0.5), math.pi / 2, o, time_boot_ms=1234)
    f = m.fields
    assert (f["lat"], f["lon"]) == (473977420, 85455940)
    assert f["alt"] == 489500 and f["relative_alt"] == 1500
    assert (f["vx"], f["vy"], f["vz"]) == (0, 100, 50)          # cm/s NED: east 1 m/s, down 0.5
    assert f["hdg"] == 0                                        # ENU yaw +90 deg faces north
    assert global_position_int((0, 0, 0), (0, 0, 0), 0.0, o, 0)["hdg"] == 9000
    mav = common.MAVLink(None, srcSystem=1, srcComponent=1)
    back = common.MAVLink(None).parse_char(mav.global_position_int_encode(**f).pack(mav))
    assert back.lat == 473977420 and back.relative_alt == 1500


def test_home_position_packs():
    o = Origin(47.397742, 8.545594, 488.0)
    m = home_position((1.0, 2.0, 0.0), o)
    assert (m["x"], m["y"], m["z"]) == (2.0, 1.0, -0.0)
    mav = common.MAVLink(None, srcSystem=1, srcComponent=1)
    back = common.MAVLink(None).parse_char(mav.home_position_encode(**m.fields).pack(mav))
    assert back.altitude == 488000 and abs(back.latitude - 473977420) < 300
