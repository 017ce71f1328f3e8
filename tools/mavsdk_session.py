"""Fly the vehicle from MAVSDK, as a PX4 user flies theirs: ``python -m tools.mavsdk_session [URL]``.

Start the pair first with a ground-station face that MAVSDK listens for::

    quadfl fly gcs_session --gcs udpout:127.0.0.1:14540
    python -m tools.mavsdk_session udpin://127.0.0.1:14540

It lists the parameters, arms, takes off to 1.5 m, flies a 1 m square by
offboard position setpoints, uploads a three-waypoint mission and flies it,
then lands (the vehicle disarms itself). ``session`` below is the whole
user-facing part; the rest waits on telemetry and prints. The ``mavsdk``
package (4.x, the native binding) is the only thing it needs.
"""
from __future__ import annotations

import argparse
import math
import sys
import time

ALT_M = 1.5
SQUARE = [(1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0)]           # north, east (m): a 1 m square
WAYPOINTS = [(0.5, 0.5), (1.0, 0.0), (0.0, 0.0)]                    # north, east (m) of the mission's three


def session(system, say=print) -> None:
    """The flight (MAVSDK's own calls; ``wait_*`` poll its telemetry)."""
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.mission import Mission, MissionPlan
    from mavsdk.plugins.offboard import Offboard, PositionNedYaw
    from mavsdk.plugins.param import Param
    from mavsdk.plugins.telemetry import Telemetry

    action, offboard, mission, tel = Action(system), Offboard(system), Mission(system), Telemetry(system)
    say(f"{len(Param(system).get_all_params().float_params)} float parameters")
    action.set_takeoff_altitude(ALT_M)
    action.arm()
    action.takeoff()
    wait_until(tel, lambda pv: -pv.position.down_m > ALT_M - 0.05 and speed(pv) < 0.05, "take-off")
    offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -ALT_M, 0.0))
    offboard.start()
    for n, e in SQUARE:
        offboard.set_position_ned(PositionNedYaw(n, e, -ALT_M, 0.0))
        wait_until(tel, lambda pv: near(pv, n, e, 0.03) and speed(pv) < 0.05, f"corner {n:g}, {e:g}")
    offboard.stop()
    mission.upload_mission(MissionPlan([mission_item(tel.home(), n, e) for n, e in WAYPOINTS]))
    mission.start_mission()
    wait_for(lambda: mission.is_mission_finished(), "the mission")
    action.land()
    wait_for(lambda: not tel.armed(), "landed and disarmed")


def mission_item(home, north_m: float, east_m: float):
    """A waypoint ``north_m``, ``east_m`` from home at ALT_M above it (pymap3d for the geodesy)."""
    import pymap3d
    from mavsdk.plugins.mission import MissionItem
    lat, lon, _ = pymap3d.enu2geodetic(east_m, north_m, 0.0, home.latitude_deg, home.longitude_deg,
                                       home.absolute_altitude_m)
    return MissionItem(lat, lon, ALT_M, 0.5, False, float("nan"), float("nan"), MissionItem.CameraAction.NONE,
                       0.0, float("nan"), 0.1, float("nan"), float("nan"), MissionItem.VehicleAction.NONE)


def speed(pv) -> float:
    v = pv.velocity
    return math.sqrt(v.north_m_s ** 2 + v.east_m_s ** 2 + v.down_m_s ** 2)


def near(pv, n: float, e: float, tol: float) -> bool:
    p = pv.position
    return math.hypot(p.north_m - n, p.east_m - e) < tol and abs(-p.down_m - ALT_M) < tol


STEP_TIMEOUT_S = [60.0]      # s of wall time one step may take (--timeout): a guard, the vehicle sets the pace


def wait_until(tel, ok, what: str, timeout_s: float | None = None) -> None:
    wait_for(lambda: ok(tel.position_velocity_ned()), what, timeout_s)


def wait_for(ok, what: str, timeout_s: float | None = None) -> None:
    """Poll ``ok()`` every 50 ms of wall time (telemetry comes at the vehicle's pace) up to
    ``timeout_s`` (default ``--timeout``: a loaded machine flies the lockstep pair slower)."""
    timeout_s = STEP_TIMEOUT_S[0] if timeout_s is None else timeout_s
    deadline = time.monotonic() + timeout_s
    while not ok():
        if time.monotonic() > deadline:
            raise SystemExit(f"mavsdk_session: {what}: not done within {timeout_s:g} s")
        time.sleep(0.05)
    print(f"mavsdk_session: {what}: done", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.mavsdk_session", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("url", nargs="?", default="udpin://127.0.0.1:14540", help="MAVSDK connection URL")
    ap.add_argument("--timeout", type=float, default=60.0,
                    help="s of wall time to wait for the vehicle, and for each step of the session")
    args = ap.parse_args(argv)
    STEP_TIMEOUT_S[0] = args.timeout
    from mavsdk import ComponentType, Configuration, Mavsdk
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    sdk.add_any_connection(args.url)
    system = sdk.first_autopilot(timeout_s=args.timeout)
    if system is None:
        print(f"mavsdk_session: no vehicle on {args.url} within {args.timeout:g} s", file=sys.stderr)
        return 1
    try:
        session(system, lambda s: print(f"mavsdk_session: {s}", flush=True))
    except Exception as e:                      # MAVSDK's ActionError, OffboardError ...: one line
        print(f"mavsdk_session: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    print("mavsdk_session: done", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
