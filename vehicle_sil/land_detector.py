"""The land detector, as PX4's multicopter one: pure, plain floats.

PX4 (``src/modules/land_detector``) passes through three stages, ground
contact, maybe landed and landed, each with its conditions, over a total
trigger time ``LNDMC_TRIG_TIME`` (1 s), and the commander disarms a landed
vehicle after ``COM_DISARM_LAND`` (2 s). This one keeps the stages and the
parameters it mirrors (``configs/defaults.yaml``, ``lifecycle:``):

- **ground contact**: the feet touch the floor (the plant's contact, a
  landing-gear switch) and the vertical speed is below ``land_vz_max``
  (``LNDMC_Z_VEL_MAX``, 0.25 m/s);
- **maybe landed**: ground contact, low thrust (below ``u_idle +
  land_low_thrust (g - u_idle)``, ``LNDMC_LOW_T_THR``, 0.3) and every body
  rate below ``land_rot_max_deg_s`` (``LNDMC_ROT_MAX``, 20 deg/s);
- **landed**: maybe landed, held without a break for ``land_trigger_s``
  (``LNDMC_TRIG_TIME``, 1 s).

A broken condition starts the wait again. The onboard stack (:mod:`vehicle_sil.onboard`)
lowers the thrust toward idle once there is ground contact while landing (as
PX4's position controller does), which is what lets maybe landed come.
"""
from __future__ import annotations

import math
from typing import NamedTuple

AIR, GROUND_CONTACT, MAYBE_LANDED, LANDED = 0, 1, 2, 3
STAGE_NAMES = {AIR: "air", GROUND_CONTACT: "ground contact", MAYBE_LANDED: "maybe landed", LANDED: "landed"}


class LandParams(NamedTuple):
    """The detector's thresholds (:func:`land_params`)."""

    vz_max: float          # m/s
    rot_max: float         # rad/s, per body axis
    u_low: float           # m/s^2, low thrust at or below this
    trigger_us: int        # us


def land_params(lifecycle, gravity: float) -> LandParams:
    """:class:`LandParams` from ``Config.lifecycle`` and ``|g|`` (m/s^2)."""
    u_idle = lifecycle.idle_thrust
    return LandParams(vz_max=float(lifecycle.land_vz_max),
                      rot_max=math.radians(lifecycle.land_rot_max_deg_s),
                      u_low=u_idle + lifecycle.land_low_thrust * (gravity - u_idle),
                      trigger_us=int(round(lifecycle.land_trigger_s * 1e6)))


def stage(contact: bool, vz_w: float, u: float, omega_b, L: LandParams) -> int:
    """The stage the conditions give now, without the wait (``LANDED`` is
    never returned: it takes the trigger time). ``vz_w``: vertical speed, m/s
    (world up); ``u``: the thrust, m/s^2; ``omega_b``: body rate, rad/s."""
    if not contact or not -L.vz_max < vz_w < L.vz_max:
        return AIR
    r = L.rot_max
    if u <= L.u_low and -r < omega_b[0] < r and -r < omega_b[1] < r and -r < omega_b[2] < r:
        return MAYBE_LANDED
    return GROUND_CONTACT


class LandDetector:
    """The stages over time: :meth:`update` once per law period.

    ``state``: the stage now (:data:`AIR` .. :data:`LANDED`); ``since_us``:
    when maybe landed began (None: it has not); ``detections``: how many
    times it reached landed."""

    __slots__ = ("L", "state", "since_us", "detections")

    def __init__(self, L: LandParams) -> None:
        self.L = L
        self.state = AIR
        self.since_us = None
        self.detections = 0

    def reset(self) -> None:
        """Forget the wait (a take-off, a disarm)."""
        self.state = AIR
        self.since_us = None

    def update(self, t_us: int, contact: bool, vz_w: float, u: float, omega_b) -> int:
        """The stage at vehicle time ``t_us`` (us) from this period's
        conditions (:func:`stage`); landed once maybe landed has held for the
        trigger time. Landed stays landed until :meth:`reset`."""
        if self.state == LANDED:
            return LANDED
        s = stage(contact, vz_w, u, omega_b, self.L)
        if s == MAYBE_LANDED:
            if self.since_us is None:
                self.since_us = t_us
            elif t_us - self.since_us >= self.L.trigger_us:
                s = LANDED
                self.detections += 1
        else:
            self.since_us = None
        self.state = s
        return s
