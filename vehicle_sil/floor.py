"""The floor under both plants: a landing-gear contact model.

Pure maths, plain floats (it runs inside every RK4 stage of a plant near the
floor; above it the plants never call it). World ENU, z up; body FLU.

The model, per unit mass (both plants work in accelerations):

* **Normal**: a spring and damper between the floor and the feet, which sit
  ``gear_height`` below the centre of mass along world z. With the
  penetration ``pen = floor.height + gear_height - p_z`` (> 0: in contact),
  ``a_n = omega_n^2 pen - 2 zeta omega_n v_z``, and nothing when that is
  negative (the floor pushes, never pulls: a vehicle leaving it is not held).
  As forces: stiffness ``k = m omega_n^2`` and damping ``c = 2 zeta m omega_n``
  (defaults: 20 Hz, zeta 1.2; the 0.65 kg vehicle gets k = 10.3 kN/m,
  c = 196 N s/m). Why 20 Hz: a stiff strut (the static sag ``g / omega_n^2``
  is 0.62 mm: it rests on the floor, not in it) whose modes are still 6 times
  inside RK4's stability limit at the 500 Hz step. Why overdamped: a contact
  that can only push leaves the floor on the rebound unless the damper
  holds it; dropped from 0.5 m, zeta 0.7 hops 16 mm, 1.0 hops 2.7 mm, 1.2
  stays down (stroke 9 mm, at rest 0.06 s after the impact).
* **Tangential**: Coulomb friction ``mu a_n`` against the sliding velocity,
  regularised near rest as ``mu a_n v_t / (|v_t| + stick_speed)`` and its
  rate capped at ``friction_rate_max`` (1/s) so that the heavy loads of an
  impact cannot make it stiff for the step: above a few mm/s it is Coulomb's
  (a slide at speed v stops within ``v^2 / (2 mu g)``), at rest a viscous
  grip of ``friction_rate_max``.
* **Angular**: the feet are at the rotor arms' footprint ``d = L / sqrt(2)``,
  each a quarter of the strut. A tilt of the loaded gear then meets the
  rotational stiffness ``k d^2`` (roll, pitch: it is levelled) damped at the
  gear's damping ratio (``2 zeta sqrt(k d^2 / J)`` over the inertia), and
  the yaw a damping ``c d^2`` (the feet's grip); as angular
  accelerations, over the vehicle's inertia, and scaled by the load
  ``min(a_n / g, 1)`` so that they fade out with the contact and stay bounded
  in an impact. The normal force acts at the centre of mass (no tipping
  moment): a single strut below the centre would be an inverted pendulum.

:func:`rk4_margin` gives how far the stiffest of these is inside RK4's
stability region at a step: the loader refuses a floor with a margin below 2.
"""
from __future__ import annotations

import cmath
import math
from typing import NamedTuple


class FloorParams(NamedTuple):
    """The floor's constants, precomputed once (:func:`floor_params`)."""

    top: float            # m, world z of the centre of mass at first contact: height + gear_height
    w2: float             # 1/s^2, omega_n^2: normal stiffness over mass
    c2: float             # 1/s, 2 zeta omega_n: normal damping over mass
    mu: float             # Coulomb friction coefficient
    v_eps: float          # m/s, the regularisation of the friction near rest
    k_t_max: float        # 1/s, the cap on the friction's rate
    inv_g: float          # s^2/m, 1 / gravity (the load fraction a_n / g)
    kth_x: float          # 1/s^2, levelling stiffness over inertia, body x
    kth_y: float          # 1/s^2, body y
    cth_x: float          # 1/s, angular damping over inertia, body x
    cth_y: float          # 1/s, body y
    cth_z: float          # 1/s, body z (the feet's grip on yaw)


def floor_params(floor, vehicle, gravity: float) -> FloorParams:
    """:class:`FloorParams` from ``Config.floor``, ``Config.vehicle`` (mass,
    inertia, arm length: the footprint) and ``|g|`` (m/s^2)."""
    wn = 2.0 * math.pi * floor.natural_freq_hz
    w2 = wn * wn
    c2 = 2.0 * floor.damping_ratio * wn
    m = float(vehicle.mass)
    jx, jy, jz = (float(j) for j in vehicle.inertia)
    d2 = 0.5 * vehicle.arm_length ** 2                  # d^2, d = L / sqrt(2)
    k = m * w2                                           # N/m
    c = m * c2                                           # N s/m
    return FloorParams(
        top=float(floor.height) + float(floor.gear_height), w2=w2, c2=c2,
        mu=float(floor.friction), v_eps=float(floor.stick_speed),
        k_t_max=float(floor.friction_rate_max), inv_g=1.0 / gravity,
        kth_x=k * d2 / jx, kth_y=k * d2 / jy,
        cth_x=2.0 * floor.damping_ratio * math.sqrt(k * d2 / jx),
        cth_y=2.0 * floor.damping_ratio * math.sqrt(k * d2 / jy), cth_z=c * d2 / jz)


def rest_z(F: FloorParams, gravity: float) -> float:
    """World z of the centre of mass of a vehicle resting on the floor with no
    thrust: the top less the static sag ``g / omega_n^2``, m."""
    return F.top - gravity / F.w2


def contact_accel(F: FloorParams, x) -> tuple | None:
    """The floor's accelerations on a flat plant state ``x`` (p_w 0..2, v_w
    3..5, q_wb 6..9, omega_b 10..12): ``(a_x, a_y, a_z, alpha_x, alpha_y,
    alpha_z)`` (world m/s^2, body rad/s^2), or ``None`` when the floor exerts
    nothing (above it, or leaving it faster than the spring pushes). Model in
    the module docstring."""
    pen = F.top - x[2]
    if pen <= 0.0:
        return None
    vx = x[3]
    vy = x[4]
    an = F.w2 * pen - F.c2 * x[5]
    if an <= 0.0:
        return None
    k = F.mu * an / (math.sqrt(vx * vx + vy * vy) + F.v_eps)
    if k > F.k_t_max:
        k = F.k_t_max
    load = an * F.inv_g
    if load > 1.0:
        load = 1.0
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    r20 = 2.0 * (qx * qz - qw * qy)                    # R^T e3 = (r20, r21, r22): world up in body
    r21 = 2.0 * (qy * qz + qw * qx)
    # levelling: rotate body z toward world up about e3_b x R^T e3 = (-r21, r20, 0)
    return (-k * vx, -k * vy, an,
            load * (-F.kth_x * r21 - F.cth_x * x[10]),
            load * (F.kth_y * r20 - F.cth_y * x[11]),
            -load * F.cth_z * x[12])


def with_contact(d: tuple, x, F: FloorParams) -> tuple:
    """A plant derivative ``d`` with the floor's accelerations added to its
    ``v_w`` (3..5) and ``omega_b`` (10..12) rates; ``d`` itself, the same
    object, when the floor exerts nothing (so above the floor nothing changes
    by even a bit)."""
    a = contact_accel(F, x)
    if a is None:
        return d
    return (d[0], d[1], d[2], d[3] + a[0], d[4] + a[1], d[5] + a[2]) + d[6:10] + (
        d[10] + a[3], d[11] + a[4], d[12] + a[5]) + d[13:]


# --------------------------------------------------- stability at the step ---

def _rk4_gain(z: complex) -> float:
    return abs(1.0 + z + z * z / 2.0 + z ** 3 / 6.0 + z ** 4 / 24.0)


def rk4_radius(direction: complex) -> float:
    """How far RK4's stability region (``|R(z)| <= 1``) reaches from 0 along
    the ray of ``direction`` (a complex number in the left half plane): 2.785
    on the negative real axis, 2.83 on the imaginary one."""
    u = direction / abs(direction)
    lo, hi = 0.0, 0.01
    while _rk4_gain(hi * u) <= 1.0 and hi < 10.0:
        lo, hi = hi, hi + 0.01
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if _rk4_gain(mid * u) <= 1.0:
            lo = mid
        else:
            hi = mid
    return lo


def _roots(b: float, c: float) -> tuple[complex, complex]:
    """Roots of ``s^2 + b s + c``."""
    disc = cmath.sqrt(b * b - 4.0 * c)
    return (-b + disc) / 2.0, (-b - disc) / 2.0


def stiff_eigenvalues(F: FloorParams) -> list[complex]:
    """The eigenvalues (1/s) of the contact's linear parts at full load: the
    normal spring-damper, the friction's capped rate, the levelling per axis
    and the yaw damping."""
    return [*_roots(F.c2, F.w2), complex(-F.k_t_max, 0.0), *_roots(F.cth_x, F.kth_x),
            *_roots(F.cth_y, F.kth_y), complex(-F.cth_z, 0.0)]


def rk4_margin(F: FloorParams, dt: float) -> float:
    """The stability margin of the contact at the RK4 step ``dt`` (s): the
    least, over :func:`stiff_eigenvalues`, of RK4's reach along the
    eigenvalue's ray over ``|lambda| dt``. Above 1 the step is stable; the
    defaults give 3.4 at 500 Hz (the yaw grip, -403 1/s, is the stiffest;
    the vertical strut's -234 1/s has 5.9)."""
    return min(rk4_radius(lam) / (abs(lam) * dt) for lam in stiff_eigenvalues(F) if abs(lam) > 0.0)
