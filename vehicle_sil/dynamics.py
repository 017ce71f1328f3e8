"""The vehicle plant: ``x_dot = f(x, cmd, params)``, integrated by one integrator.

Pure maths: no sockets, clocks or files. This runs on the 500 Hz hot path of a
lockstep simulation, so the derivatives, the integrator and the mixer are
written in plain float arithmetic on flat tuples (a numpy call on a 3-vector
costs about 1 us, ``np.cross`` 19 us; a whole plant step here, mixer included,
costs about 8 us (ideal) and 13 us (rotors); ``python -m tools.bench``
measures it on this machine).

Two plants share one interface (:class:`IdealPlant`, :class:`RotorPlant`) and
one integrator (:func:`rk4_step`, the command held constant over the step):

* the idealised model of the paper, eq. ``sys2``: thrust acceleration ``u``
  along body z with the first-order lag of eq. ``thrustdelaymodel``, body
  angular acceleration applied directly;
* a rigid body with four rotors in X configuration, each a first-order speed
  lag, and an onboard mixer that turns ``(u_cmd, alpha_b)`` into rotor speed
  commands and saturates honestly.

Frames: world ENU (z up), body FLU (x forward, y left, z along thrust).
``q_wb = (w, x, y, z)`` is the unit quaternion rotating body vectors into the
world, ``R_wb`` the same rotation as a row-major 9-tuple. Gravity in the world
is ``g_w = (0, 0, -gravity)``. The plants are time-invariant, so the
derivative functions take no time argument.

Every flat state keeps ``p_w`` at indices 0..2, ``v_w`` at 3..5, ``q_wb`` at
6..9 and ``omega_b`` at 10..12; :func:`rk4_step` renormalises indices 6..9.

The floor (:mod:`vehicle_sil.floor`, ``floor.enabled``): a plant given one
integrates with the floor's derivative (the plant's, plus the contact's
accelerations) only in steps that start within reach of it, and that adds
exactly nothing while the feet are above it: a vehicle above the floor flies
bit for bit as without one. A plant may start landed: at rest on the floor,
rotors stopped, no thrust.
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

from vehicle_sil.floor import FloorParams, contact_accel, floor_params, rest_z, rk4_margin, with_contact

Vec3 = tuple[float, float, float]

#: Index of ``q_wb``'s first component (w) in every plant's flat state.
Q_INDEX = 6

_ZERO3 = (0.0, 0.0, 0.0)


# ------------------------------------------------------------ integrator ---

def rk4_step(f: Callable, x: Sequence[float], cmd: tuple, params: tuple, dt: float) -> tuple:
    """One classical Runge-Kutta step of ``x_dot = f(x, cmd, params)``.

    Parameters
    ----------
    f : callable
        Derivative ``f(x, cmd, params) -> sequence`` of the same length as ``x``.
    x : sequence of float
        Flat state at the start of the step, with ``q_wb`` at indices 6..9.
    cmd : tuple
        Plant input, held constant over the step (zero-order hold).
    params : tuple
        Plant constants, passed through to ``f``.
    dt : float
        Step length, s.

    Returns
    -------
    tuple of float
        The state after ``dt``, its quaternion renormalised to unit length.
    """
    h2 = 0.5 * dt
    k1 = f(x, cmd, params)
    k2 = f([a + h2 * b for a, b in zip(x, k1)], cmd, params)
    k3 = f([a + h2 * b for a, b in zip(x, k2)], cmd, params)
    k4 = f([a + dt * b for a, b in zip(x, k3)], cmd, params)
    h6 = dt / 6.0
    y = [a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
    qw, qx, qy, qz = y[6:10]
    n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    y[6:10] = (qw * n, qx * n, qy * n, qz * n)
    return tuple(y)


# ------------------------------------------------------------- rotations ---

def quat_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """``q_wb`` of a level body whose x axis points at ``yaw`` (rad) about world z."""
    return (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))


def rotation_from_quat(qw: float, qx: float, qy: float, qz: float) -> tuple:
    """``R_wb`` (row-major 9-tuple) of the unit quaternion ``q_wb = (w, x, y, z)``."""
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    return (1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
            2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
            2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy))


# ----------------------------------------------------------- ideal plant ---

def ideal_derivative(x: Sequence[float], cmd: tuple, params: tuple) -> tuple:
    """Derivative of the idealised plant, eq. ``sys2`` (``eq:sys2``).

    Parameters
    ----------
    x : sequence of 14 float
        ``0..2``  p_w, position, world, m;
        ``3..5``  v_w, velocity, world, m/s;
        ``6..9``  q_wb = (w, x, y, z), body -> world;
        ``10..12`` omega_b, angular velocity, body, rad/s;
        ``13``    u, thrust acceleration along body z, m/s^2.
    cmd : tuple of 7 float
        ``(u_cmd, alpha_x, alpha_y, alpha_z, a_ext_x, a_ext_y, a_ext_z)``:
        ``u_cmd`` = u^des of eq. ``sys2`` (m/s^2), ``alpha_b`` body angular
        acceleration (rad/s^2), ``a_ext_w`` = f_ext_w / mass, the external
        acceleration in the world frame (m/s^2; the f_e slot of eq. ``sys``).
    params : tuple of 2 float
        ``(gravity, tau)``: |g| (m/s^2) and the thrust lag rate tau (1/s) of
        eq. ``thrustdelaymodel``; ``tau = 0`` freezes ``u`` (the no-lag mode
        sets ``u = u_cmd`` before the step).

    Returns
    -------
    tuple of 14 float
        ``(v, u z + g + a_ext, 1/2 q (x) (0, omega), alpha, -tau (u - u_cmd))``
        with ``z = R_wb e3`` the body z axis in the world.
    """
    _, _, _, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz, u = x
    u_cmd, ax, ay, az, ex, ey, ez = cmd
    g, tau = params
    return (vx, vy, vz,
            2.0 * u * (qx * qz + qw * qy) + ex,
            2.0 * u * (qy * qz - qw * qx) + ey,
            u * (1.0 - 2.0 * (qx * qx + qy * qy)) - g + ez,
            0.5 * (-qx * wx - qy * wy - qz * wz),
            0.5 * (qw * wx + qy * wz - qz * wy),
            0.5 * (qw * wy - qx * wz + qz * wx),
            0.5 * (qw * wz + qx * wy - qy * wx),
            ax, ay, az,
            -tau * (u - u_cmd))


def ideal_derivative_floor(x: Sequence[float], cmd: tuple, params: tuple) -> tuple:
    """:func:`ideal_derivative` with the floor: ``params = (ideal params,
    FloorParams)``; the contact's accelerations added where the feet touch
    (:func:`vehicle_sil.floor.with_contact`)."""
    return with_contact(ideal_derivative(x, cmd, params[0]), x, params[1])


def _near_floor(x: Sequence[float], top: float, dt: float) -> bool:
    """Whether a step of ``dt`` from ``x`` could reach the floor's top: every
    RK4 stage is within ``dt (|v_z| + dt |a_z|)`` of ``x``'s height, inside
    ``2 dt |v_z| + 0.1 m`` for any ``|a_z|`` below 25 km/s^2 at 2 ms."""
    vz = x[5]
    return x[2] - top < 0.1 + 2.0 * dt * (vz if vz > 0.0 else -vz)


class _RigidBody:
    """What both plants share: the flat state ``_x`` (p_w, v_w, q_wb, omega_b
    first, plant-specific parts after), the last external force, and the
    accessors read from them. Subclasses provide ``u``.

    ``vehicle.thrust_error`` is an unmodelled thrust error (a thrust
    coefficient off by that fraction): the rotors make ``1 + thrust_error``
    times the commanded thrust, which the law does not know of."""

    __slots__ = ("_x", "_inv_mass", "_f_ext_w", "_thrust_gain", "_floor", "_a_contact", "_rk4")

    #: the step away from the floor, ``(x, cmd, params, dt) -> x'``: the reference
    #: (rk4_step over the plant's derivative) unless :meth:`use_kernels` swapped in
    #: the compiled one (vehicle_sil/kernels.py, bit for bit the same)
    _KERNEL_NAME = ""

    def use_kernels(self, kernels) -> bool:
        """Integrate with the compiled step of :mod:`vehicle_sil.kernels` (the
        namespace :func:`vehicle_sil.kernels.load` returns); ``None`` keeps the
        reference. Whether the compiled one is in use."""
        if kernels is None:
            return False
        self._rk4 = getattr(kernels, self._KERNEL_NAME)
        return True

    # -- read-only state ------------------------------------------------
    @property
    def p_w(self) -> Vec3:
        """Position, world, m."""
        return self._x[0:3]

    @property
    def v_w(self) -> Vec3:
        """Velocity, world, m/s."""
        return self._x[3:6]

    @property
    def q_wb(self) -> tuple[float, float, float, float]:
        """Attitude quaternion ``(w, x, y, z)``, body -> world."""
        return self._x[6:10]

    @property
    def omega_b(self) -> Vec3:
        """Angular velocity, body, rad/s."""
        return self._x[10:13]

    @property
    def R_wb(self) -> tuple:
        """Rotation body -> world, row-major 9-tuple."""
        return rotation_from_quat(*self._x[6:10])

    @property
    def specific_force_b(self) -> Vec3:
        """Accelerometer reading at the centre of mass, body, m/s^2:
        ``(0, 0, u) + R_wb^T f_ext_w / mass`` (gravity excluded)."""
        r = rotation_from_quat(*self._x[6:10])
        fx, fy, fz = self._f_ext_w
        im = self._inv_mass
        ac = self._a_contact
        if ac is not None:                 # the floor's push and friction, felt by the IMU
            ax, ay, az = fx * im + ac[0], fy * im + ac[1], fz * im + ac[2]
            return (r[0] * ax + r[3] * ay + r[6] * az,
                    r[1] * ax + r[4] * ay + r[7] * az,
                    r[2] * ax + r[5] * ay + r[8] * az + self.u)
        return ((r[0] * fx + r[3] * fy + r[6] * fz) * im,
                (r[1] * fx + r[4] * fy + r[7] * fz) * im,
                (r[2] * fx + r[5] * fy + r[8] * fz) * im + self.u)

    def state_tuple(self) -> tuple:
        """The flat state the plant's derivative function takes."""
        return self._x

    @property
    def in_contact(self) -> bool:
        """Whether the feet touch the floor now (at or below its top: a
        landing-gear contact switch; always ``False`` without a floor). The
        floor may push nothing at that instant (a gear extending after an
        impact, or a vehicle about to leave)."""
        fl = self._floor
        return fl is not None and self._x[2] < fl.top

    @property
    def floor(self) -> FloorParams | None:
        """The floor's constants, ``None`` without a floor."""
        return self._floor

    def _start_pose(self, p0_w, yaw0: float, gravity: float, floor, landed: bool) -> tuple:
        """``p_w + v_w + q_wb + omega_b`` of the start: hovering at ``p0_w``,
        or resting on the floor below it (``landed``)."""
        self._floor = floor
        px, py, pz = (float(c) for c in p0_w)
        if landed:
            if floor is None:
                raise ValueError("a landed start needs a floor")
            pz = rest_z(floor, gravity)
        return (px, py, pz, 0.0, 0.0, 0.0) + quat_from_yaw(float(yaw0)) + (0.0, 0.0, 0.0)

    def _sense_floor(self) -> None:
        """The floor's accelerations at the state now (None: no contact)."""
        self._a_contact = None if self._floor is None else contact_accel(self._floor, self._x)


class IdealPlant(_RigidBody):
    """The idealised plant of eq. ``sys2``: inputs are thrust acceleration and
    body angular acceleration, exactly the two inputs of the paper's model.

    Parameters
    ----------
    ideal : Config.ideal
        ``tau`` (1/s): thrust lag rate, ``u_dot = -tau (u - u_cmd)``; ``None``
        means no lag: ``u = u_cmd`` for the whole step.
    vehicle : Config.vehicle
        Only ``mass`` is used: the nominal mass that turns ``f_ext_w`` (N) into
        an acceleration.
    gravity : float
        |g|, m/s^2 (``Config.control.gravity``).
    p0_w : sequence of 3 float
        Start position, world, m. The vehicle starts hovering: v = 0,
        omega = 0, u = gravity.
    yaw0 : float
        Start heading, rad: body x points at ``yaw0`` in the world xy plane.
    floor : FloorParams or None
        The floor (:func:`vehicle_sil.floor.floor_params`); None: none.
    landed : bool
        Start at rest on the floor below ``p0_w`` (its z is not used), u = 0.
    """

    __slots__ = ("_params", "_lag", "_u_cmd", "_alpha_b", "_fparams")
    _KERNEL_NAME = "ideal_rk4"

    def __init__(self, ideal, vehicle, gravity: float,
                 p0_w: Sequence[float] = _ZERO3, yaw0: float = 0.0,
                 floor: FloorParams | None = None, landed: bool = False) -> None:
        tau = ideal.tau
        self._lag = tau is not None
        self._params = (float(gravity), float(tau) if tau is not None else 0.0)
        self._fparams = (self._params, floor)
        self._inv_mass = 1.0 / vehicle.mass
        self._thrust_gain = 1.0 + getattr(vehicle, "thrust_error", 0.0)
        u0 = 0.0 if landed else float(gravity)
        self._x = self._start_pose(p0_w, yaw0, gravity, floor, landed) + (u0,)
        self._f_ext_w = _ZERO3
        self._u_cmd = u0
        self._alpha_b = _ZERO3
        self._rk4 = _ideal_rk4_ref
        self._sense_floor()

    @property
    def params(self) -> tuple:
        """The constants tuple :func:`ideal_derivative` takes."""
        return self._params

    def step(self, dt: float, u_cmd: float, alpha_b: Sequence[float],
             f_ext_w: Sequence[float] = _ZERO3) -> None:
        """Advance by ``dt`` (s) with the inputs held constant.

        Parameters
        ----------
        dt : float
            Step length, s (> 0).
        u_cmd : float
            Desired thrust acceleration along body z, m/s^2 (u^des of eq. ``sys2``).
            Not limited: the ideal plant has no actuator bounds. The plant
            makes ``(1 + vehicle.thrust_error)`` times it.
        alpha_b : sequence of 3 float
            Body angular acceleration, rad/s^2, applied directly.
        f_ext_w : sequence of 3 float
            External force, world frame, N (wind, disturbance).
        """
        if not dt > 0.0:
            raise ValueError(f"dt must be positive, got {dt!r}")
        u_cmd = float(u_cmd) * self._thrust_gain
        ax, ay, az = float(alpha_b[0]), float(alpha_b[1]), float(alpha_b[2])
        fx, fy, fz = float(f_ext_w[0]), float(f_ext_w[1]), float(f_ext_w[2])
        im = self._inv_mass
        x = self._x
        if not self._lag:
            x = x[:13] + (u_cmd,)
        cmd = (u_cmd, ax, ay, az, fx * im, fy * im, fz * im)
        fl = self._floor
        if fl is not None and _near_floor(x, fl.top, dt):
            self._x = rk4_step(ideal_derivative_floor, x, cmd, self._fparams, dt)
            self._a_contact = contact_accel(fl, self._x)
        else:
            self._x = self._rk4(x, cmd, self._params, dt)
            self._a_contact = None
        self._f_ext_w = (fx, fy, fz)
        self._u_cmd = u_cmd
        self._alpha_b = (ax, ay, az)

    # -- read-only state ------------------------------------------------

    @property
    def u(self) -> float:
        """Thrust acceleration along body z the plant produces now, m/s^2."""
        return self._x[13]

    @property
    def saturated(self) -> bool:
        """Always ``False``: the ideal plant has no actuator bounds."""
        return False

    @property
    def achieved_u(self) -> float:
        """The thrust acceleration command applied at the last step, m/s^2
        (always the command itself: nothing saturates)."""
        return self._u_cmd

    @property
    def achieved_alpha_b(self) -> Vec3:
        """The angular acceleration applied at the last step, rad/s^2."""
        return self._alpha_b



# ----------------------------------------------------------- rotor plant ---
# Geometry (body FLU, seen from above, x forward, y left). Rotor i sits at
# angle 45 + 90 i deg about body z, at arm_length L from the centre:
#
#        front (+x)
#     3 (CW)   0 (CCW)          0: ( d,  d)  45 deg   front-left,  spins CCW
#          \ /                  1: (-d,  d) 135 deg   rear-left,   spins CW
#          / \                  2: (-d, -d) 225 deg   rear-right,  spins CCW
#     2 (CCW)  1 (CW)           3: ( d, -d) 315 deg   front-right, spins CW
#                               with d = L / sqrt(2)
#
# (the diagram puts +y to the left: 0 and 1 are on the left side.) Rotor i
# gives thrust f_i = k_f w_i^2 along body z and a drag (reaction) torque
# -k_m w_i^2 about body z if it spins CCW (positive about +z), +k_m w_i^2 if CW;
# diagonal rotors spin alike, so the drag torques cancel in hover. A thrust at
# r_i = (x_i, y_i, 0) gives torque r_i x (0, 0, f_i) = (y_i f_i, -x_i f_i, 0):
#
#   T     = f0 + f1 + f2 + f3
#   tau_x = d (  f0 + f1 - f2 - f3)
#   tau_y = d (- f0 + f1 + f2 - f3)
#   tau_z = c (- f0 + f1 - f2 + f3),   c = k_m / k_f
#
# The rows of this allocation matrix are orthogonal, so its inverse is its
# transpose with each column scaled by 1 / (4 row scale), exactly.

_SX = (1.0, 1.0, -1.0, -1.0)      # sign of rotor i in tau_x / d
_SY = (-1.0, 1.0, 1.0, -1.0)      # sign of rotor i in tau_y / d
_SZ = (-1.0, 1.0, -1.0, 1.0)      # sign of rotor i in tau_z / c (spin: CCW -1, CW +1)


def allocation_matrix(arm_length: float, k_f: float, k_m: float) -> tuple:
    """The 4x4 allocation ``(T, tau_x, tau_y, tau_z) = A f`` (rows as tuples)."""
    d = arm_length / math.sqrt(2.0)
    c = k_m / k_f
    return ((1.0, 1.0, 1.0, 1.0),
            tuple(d * s for s in _SX),
            tuple(d * s for s in _SY),
            tuple(c * s for s in _SZ))


def allocation_inverse(arm_length: float, k_f: float, k_m: float) -> tuple:
    """``A^-1`` of :func:`allocation_matrix`, rows per rotor: ``f = A^-1 (T, tau)``.

    Exact (``A`` has orthogonal rows). With ``k_m = 0`` yaw is uncontrollable
    and the yaw column is zero (the pseudo-inverse)."""
    d = arm_length / math.sqrt(2.0)
    c = k_m / k_f
    iz = 0.25 / c if c > 0.0 else 0.0
    return tuple((0.25, 0.25 * _SX[i] / d, 0.25 * _SY[i] / d, iz * _SZ[i]) for i in range(4))


def rotor_derivative(x: Sequence[float], cmd: tuple, params: tuple) -> tuple:
    """Derivative of the rotor plant: rigid body, four lagged rotors.

    Parameters
    ----------
    x : sequence of 17 float
        ``0..2``  p_w, position, world, m;
        ``3..5``  v_w, velocity, world, m/s;
        ``6..9``  q_wb = (w, x, y, z), body -> world;
        ``10..12`` omega_b, angular velocity, body, rad/s;
        ``13..16`` w_0..w_3, rotor speeds, rad/s (geometry in the module source).
    cmd : tuple of 7 float
        ``(w_cmd_0, .., w_cmd_3, a_ext_x, a_ext_y, a_ext_z)``: rotor speed
        commands (rad/s) and f_ext_w / mass (m/s^2, world).
    params : tuple
        ``(gravity, inv_mass, k_f, k_m, d, Jx, Jy, Jz, 1/Jx, 1/Jy, 1/Jz, 1/T_rotor)``
        with ``d = arm_length / sqrt(2)``.

    Returns
    -------
    tuple of 17 float
        ``p_dot = v``, ``v_dot = (T / m) z + g + a_ext``,
        ``q_dot = 1/2 q (x) (0, omega)``,
        ``omega_dot = J^-1 (tau - omega x J omega)``,
        ``w_i_dot = (w_cmd_i - w_i) / T_rotor``.
    """
    _, _, _, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz, w0, w1, w2, w3 = x
    c0, c1, c2, c3, ex, ey, ez = cmd
    g, im, kf, km, d, jx, jy, jz, ijx, ijy, ijz, itm = params
    s0, s1, s2, s3 = w0 * w0, w1 * w1, w2 * w2, w3 * w3
    a = kf * (s0 + s1 + s2 + s3) * im            # thrust acceleration along body z
    dk = d * kf
    tx = dk * (s0 + s1 - s2 - s3)
    ty = dk * (s1 + s2 - s0 - s3)
    tz = km * (s1 + s3 - s0 - s2)
    return (vx, vy, vz,
            2.0 * a * (qx * qz + qw * qy) + ex,
            2.0 * a * (qy * qz - qw * qx) + ey,
            a * (1.0 - 2.0 * (qx * qx + qy * qy)) - g + ez,
            0.5 * (-qx * wx - qy * wy - qz * wz),
            0.5 * (qw * wx + qy * wz - qz * wy),
            0.5 * (qw * wy - qx * wz + qz * wx),
            0.5 * (qw * wz + qx * wy - qy * wx),
            (tx - (jz - jy) * wy * wz) * ijx,
            (ty - (jx - jz) * wz * wx) * ijy,
            (tz - (jy - jx) * wx * wy) * ijz,
            (c0 - w0) * itm, (c1 - w1) * itm, (c2 - w2) * itm, (c3 - w3) * itm)


def _ideal_rk4_ref(x, cmd, params, dt) -> tuple:
    """The reference step of the ideal plant (vehicle_sil/kernels.py compiles the same)."""
    return rk4_step(ideal_derivative, x, cmd, params, dt)


def _rotor_rk4_ref(x, cmd, params, dt) -> tuple:
    """The reference step of the rotor plant (vehicle_sil/kernels.py compiles the same)."""
    return rk4_step(rotor_derivative, x, cmd, params, dt)


def rotor_derivative_floor(x: Sequence[float], cmd: tuple, params: tuple) -> tuple:
    """:func:`rotor_derivative` with the floor: ``params = (rotor params,
    FloorParams)`` (:func:`vehicle_sil.floor.with_contact`)."""
    return with_contact(rotor_derivative(x, cmd, params[0]), x, params[1])


class Mixer:
    """The onboard mixer: ``(u_cmd, alpha_b)`` to rotor thrust and speed commands.

    Desired collective thrust ``T = m u_cmd`` (N) and body torque
    ``tau = J alpha_b + omega_b x J omega_b`` (N m, the nominal rigid-body
    model, so that an unsaturated mixer delivers ``alpha_b`` once the rotors
    have settled) are allocated to the four rotor thrusts by the exact inverse
    of the allocation matrix, then saturated to ``[0, k_f w_max^2]`` per rotor:

    * with ``yaw_first_desaturation``: if the thrust + roll/pitch allocation is
      feasible, the yaw part is scaled by the largest ``s`` in ``[0, 1]`` that
      keeps every rotor feasible (PX4's yaw-first priority); if it is not
      feasible, yaw is dropped (``s = 0``) and each rotor is clipped;
    * without: each rotor is clipped.

    Clipping can change thrust, roll and pitch; :attr:`RotorPlant.achieved_u`
    reports the thrust actually commanded.

    Parameters
    ----------
    vehicle : Config.vehicle
    """

    __slots__ = ("mass", "J", "f_max", "w_max", "inv_k_f", "M", "yaw_first")

    def __init__(self, vehicle) -> None:
        self.mass = float(vehicle.mass)
        self.J = tuple(float(j) for j in vehicle.inertia)
        self.w_max = float(vehicle.rotor_speed_max)
        self.f_max = vehicle.thrust_coefficient * self.w_max ** 2
        self.inv_k_f = 1.0 / vehicle.thrust_coefficient
        self.M = allocation_inverse(vehicle.arm_length, vehicle.thrust_coefficient,
                                    vehicle.drag_torque_coefficient)
        self.yaw_first = bool(vehicle.yaw_first_desaturation)

    def thrusts(self, u_cmd: float, ax: float, ay: float, az: float,
                wx: float, wy: float, wz: float) -> tuple[tuple, bool]:
        """Rotor thrust commands ``(f_0..f_3)`` (N) and whether any bound bit.

        ``u_cmd`` is m/s^2 (thrust over the nominal mass), ``a*`` the body
        angular acceleration command (rad/s^2), ``w*`` the current gyro rate
        ``omega_b`` (rad/s) for the gyroscopic term."""
        jx, jy, jz = self.J
        T = self.mass * u_cmd
        tx = jx * ax + (jz - jy) * wy * wz
        ty = jy * ay + (jx - jz) * wz * wx
        tz = jz * az + (jy - jx) * wx * wy
        m0, m1, m2, m3 = self.M
        b0 = m0[0] * T + m0[1] * tx + m0[2] * ty
        b1 = m1[0] * T + m1[1] * tx + m1[2] * ty
        b2 = m2[0] * T + m2[1] * tx + m2[2] * ty
        b3 = m3[0] * T + m3[1] * tx + m3[2] * ty
        y0, y1, y2, y3 = m0[3] * tz, m1[3] * tz, m2[3] * tz, m3[3] * tz
        fm = self.f_max
        sat = False
        if self.yaw_first:
            if 0.0 <= b0 <= fm and 0.0 <= b1 <= fm and 0.0 <= b2 <= fm and 0.0 <= b3 <= fm:
                s = 1.0
                for b, y in ((b0, y0), (b1, y1), (b2, y2), (b3, y3)):
                    if y > 0.0:
                        lim = (fm - b) / y
                    elif y < 0.0:
                        lim = -b / y
                    else:
                        continue
                    if lim < s:
                        s = lim
                if s < 1.0:
                    sat = True
                    y0, y1, y2, y3 = s * y0, s * y1, s * y2, s * y3
            elif tz != 0.0:
                sat = True
                y0 = y1 = y2 = y3 = 0.0
        f = [b0 + y0, b1 + y1, b2 + y2, b3 + y3]
        for i in range(4):
            fi = f[i]
            if fi < 0.0:
                f[i] = 0.0
                sat = True
            elif fi > fm:
                f[i] = fm
                sat = True
        return tuple(f), sat

    def flat(self) -> tuple:
        """The constants as one flat tuple of floats, for the compiled mixer
        (vehicle_sil/plant_numba.py ``mix``): mass, J, the allocation inverse
        row by row, f_max, 1/k_f, w_max, yaw-first (1.0 or 0.0)."""
        return (self.mass, *self.J, *(c for row in self.M for c in row), self.f_max, self.inv_k_f,
                self.w_max, 1.0 if self.yaw_first else 0.0)

    def speeds(self, f: Sequence[float]) -> tuple:
        """Rotor speed commands ``sqrt(f_i / k_f)`` (rad/s), at most ``w_max``."""
        ik = self.inv_k_f
        wm = self.w_max
        return tuple(min(math.sqrt(fi * ik), wm) for fi in f)


class RotorPlant(_RigidBody):
    """A rigid-body quadrotor with four first-order rotor speed lags and an
    onboard :class:`Mixer`; the same inputs as :class:`IdealPlant`.

    Each step, the mixer turns ``(u_cmd, alpha_b)`` and the current
    ``omega_b`` into rotor speed commands, held over the step; the rotors
    follow with ``w_dot = (w_cmd - w) / rotor_time_constant``; thrust
    ``k_f w^2`` and drag torque ``+-k_m w^2`` act on the body (geometry in the
    module source), with the gyroscopic term ``omega x J omega``, gravity and
    ``f_ext_w``. Near hover the thrust then lags ``u_cmd`` at a rate of about
    ``1 / rotor_time_constant``.

    Parameters
    ----------
    vehicle : Config.vehicle
    gravity : float
        |g|, m/s^2 (``Config.control.gravity``).
    p0_w : sequence of 3 float
        Start position, world, m; the vehicle starts hovering (v = 0,
        omega = 0, rotors at hover speed, u = gravity).
    yaw0 : float
        Start heading, rad: body x points at ``yaw0`` in the world xy plane.
    floor : FloorParams or None
        The floor (:func:`vehicle_sil.floor.floor_params`); None: none.
    landed : bool
        Start at rest on the floor below ``p0_w`` (its z is not used), rotors
        stopped.
    """

    __slots__ = ("_params", "_mixer", "_k_f",
                 "_f_cmd", "_w_cmd", "_saturated", "_achieved_u", "_x_mix", "_fparams", "_mix",
                 "_mix_flat", "_step_k", "_step_consts", "_derived_of", "_R", "_u")
    _KERNEL_NAME = "rotor_rk4"

    def __init__(self, vehicle, gravity: float,
                 p0_w: Sequence[float] = _ZERO3, yaw0: float = 0.0,
                 floor: FloorParams | None = None, landed: bool = False) -> None:
        g = float(gravity)
        m = float(vehicle.mass)
        kf = float(vehicle.thrust_coefficient)
        jx, jy, jz = (float(j) for j in vehicle.inertia)
        d = vehicle.arm_length / math.sqrt(2.0)
        self._params = (g, 1.0 / m, kf, float(vehicle.drag_torque_coefficient), d,
                        jx, jy, jz, 1.0 / jx, 1.0 / jy, 1.0 / jz,
                        1.0 / vehicle.rotor_time_constant)
        self._mixer = Mixer(vehicle)
        self._inv_mass = 1.0 / m
        self._thrust_gain = 1.0 + getattr(vehicle, "thrust_error", 0.0)
        self._k_f = kf
        f_h = 0.0 if landed else self._mixer.M[0][0] * (m * g)   # = m g / 4, as the mixer computes it
        self._f_cmd = (f_h,) * 4
        self._w_cmd = self._mixer.speeds(self._f_cmd)
        self._fparams = (self._params, floor)
        self._x = self._start_pose(p0_w, yaw0, g, floor, landed) + self._w_cmd
        self._f_ext_w = _ZERO3
        self._saturated = False
        self._achieved_u = 4.0 * f_h / m
        self._x_mix = self._x         # the state the mixer read at the last step (its omega_b)
        self._rk4 = _rotor_rk4_ref
        self._mix = None                # the compiled mixer, once use_kernels has swapped it in
        self._mix_flat = None
        self._step_k = None             # the compiled mixer + step in one call (plant_numba.rotor_step)
        self._step_consts = None
        self._derived_of = None         # the state whose R_wb (None: not given) and u came with it (_R, _u)
        self._R = self._u = None
        self._sense_floor()

    @property
    def params(self) -> tuple:
        """The constants tuple :func:`rotor_derivative` takes."""
        return self._params

    def use_kernels(self, kernels) -> bool:
        """The compiled RK4 step and the compiled mixer (:class:`_RigidBody`), and
        both in one call away from the floor (``rotor_step``: one dispatch; its
        constants as float arrays, which numba takes for a third of a 24-tuple's cost)."""
        if not super().use_kernels(kernels):
            return False
        import numpy as np

        self._mix = kernels.mix
        self._mix_flat = self._mixer.flat()
        self._step_k = kernels.rotor_step
        self._step_consts = (np.array(self._mix_flat, dtype=np.float64),
                             np.array(self._params, dtype=np.float64))
        return True

    @property
    def mixer(self) -> Mixer:
        """The onboard mixer (its bounds: ``f_max`` N per rotor, ``w_max`` rad/s)."""
        return self._mixer

    @property
    def thrust_max(self) -> float:
        """Largest total rotor thrust, N (``4 k_f w_max^2``)."""
        return 4.0 * self._mixer.f_max

    def step(self, dt: float, u_cmd: float, alpha_b: Sequence[float],
             f_ext_w: Sequence[float] = _ZERO3) -> None:
        """Mix, then advance by ``dt`` (s) with the rotor speed commands held.

        Parameters
        ----------
        dt : float
            Step length, s (> 0).
        u_cmd : float
            Desired thrust acceleration along body z, m/s^2 (collective thrust
            over the nominal mass). The rotors make ``(1 + vehicle.thrust_error)``
            times it.
        alpha_b : sequence of 3 float
            Desired body angular acceleration, rad/s^2.
        f_ext_w : sequence of 3 float
            External force, world frame, N.
        """
        if not dt > 0.0:
            raise ValueError(f"dt must be positive, got {dt!r}")
        x = self._x
        fl = self._floor
        step_k = self._step_k
        if step_k is not None and (fl is None or not _near_floor(x, fl.top, dt)):
            mp, params = self._step_consts
            fx, fy, fz = float(f_ext_w[0]), float(f_ext_w[1]), float(f_ext_w[2])
            self._x, f, w_cmd, sat, self._achieved_u, self._R, self._u = step_k(
                x, float(u_cmd) * self._thrust_gain, float(alpha_b[0]), float(alpha_b[1]), float(alpha_b[2]),
                fx, fy, fz, mp, params, dt)
            self._derived_of = self._x
            self._a_contact = None
            self._f_ext_w = (fx, fy, fz)
            self._f_cmd = f
            self._w_cmd = w_cmd
            self._saturated = sat
            self._x_mix = x
            return
        if self._mix is not None:
            r = self._mix(float(u_cmd) * self._thrust_gain, float(alpha_b[0]), float(alpha_b[1]),
                          float(alpha_b[2]), x[10], x[11], x[12], self._mix_flat)
            f = r[0:4]
            w_cmd = r[4:8]
            sat = r[8]
        else:
            mixer = self._mixer
            f, sat = mixer.thrusts(float(u_cmd) * self._thrust_gain, float(alpha_b[0]), float(alpha_b[1]),
                                   float(alpha_b[2]), x[10], x[11], x[12])
            w_cmd = mixer.speeds(f)
        fx, fy, fz = float(f_ext_w[0]), float(f_ext_w[1]), float(f_ext_w[2])
        im = self._inv_mass
        cmd = w_cmd + (fx * im, fy * im, fz * im)
        if fl is not None and _near_floor(x, fl.top, dt):
            self._x = rk4_step(rotor_derivative_floor, x, cmd, self._fparams, dt)
            self._a_contact = contact_accel(fl, self._x)
        else:
            self._x = self._rk4(x, cmd, self._params, dt)
            self._a_contact = None
        self._f_ext_w = (fx, fy, fz)
        self._f_cmd = f
        self._w_cmd = w_cmd
        self._saturated = sat
        self._achieved_u = (f[0] + f[1] + f[2] + f[3]) * im
        self._x_mix = x

    def took_step(self, x: tuple, y: tuple, f_ext_w: Vec3, f_rot: tuple, w_cmd: tuple, sat: bool,
                  achieved_u: float, u: float) -> None:
        """The plant as :meth:`step` away from the floor leaves it, after the
        compiled tick (vehicle_sil/tick_numba.py) stepped it from ``x`` (its
        state then) to ``y``: ``plant_numba.rotor_step``'s results, the force
        applied (N, world) and the thrust acceleration of ``y``."""
        self._x = y
        self._derived_of = y
        self._R = None
        self._u = u
        self._a_contact = None
        self._f_ext_w = f_ext_w
        self._f_cmd = f_rot
        self._w_cmd = w_cmd
        self._saturated = sat
        self._achieved_u = achieved_u
        self._x_mix = x

    # -- read-only state ------------------------------------------------

    @property
    def rotor_speeds(self) -> tuple[float, float, float, float]:
        """Rotor speeds ``w_0..w_3`` now, rad/s."""
        return self._x[13:17]

    @property
    def rotor_speed_cmd(self) -> tuple[float, float, float, float]:
        """Rotor speed commands of the last step, rad/s."""
        return self._w_cmd

    @property
    def rotor_thrust_cmd(self) -> tuple[float, float, float, float]:
        """Rotor thrust commands of the last step after saturation, N."""
        return self._f_cmd

    @property
    def R_wb(self) -> tuple:
        """Rotation body -> world, row-major 9-tuple (the compiled step's, for
        the state it made)."""
        x = self._x
        if self._derived_of is x:
            R = self._R
            if R is None:
                R = self._R = rotation_from_quat(*x[6:10])
            return R
        return rotation_from_quat(*x[6:10])

    @property
    def u(self) -> float:
        """Thrust acceleration along body z the rotors produce now:
        total rotor thrust / mass, m/s^2."""
        if self._derived_of is self._x:
            return self._u
        w0, w1, w2, w3 = self._x[13:17]
        return self._k_f * (w0 * w0 + w1 * w1 + w2 * w2 + w3 * w3) * self._inv_mass

    @property
    def saturated(self) -> bool:
        """Whether the mixer had to give up anything at the last step (yaw
        scaled down, or a rotor clipped at 0 or its maximum)."""
        return self._saturated

    @property
    def achieved_u(self) -> float:
        """Collective thrust over mass the mixer commanded at the last step,
        after saturation, m/s^2 (the rotors reach it after their lag; equal to
        ``u_cmd`` unless a rotor was clipped)."""
        return self._achieved_u

    @property
    def achieved_alpha_b(self) -> Vec3:
        """Body angular acceleration the mixer's saturated rotor commands of
        the last step give once the rotors settle, at the ``omega_b`` the mixer
        used (the start of that step), rad/s^2. Equals the commanded
        ``alpha_b`` unless :attr:`saturated`."""
        f0, f1, f2, f3 = self._f_cmd
        g, im, kf, km, d, jx, jy, jz, ijx, ijy, ijz, itm = self._params
        wx, wy, wz = self._x_mix[10:13]
        c = km / kf
        return ((d * (f0 + f1 - f2 - f3) - (jz - jy) * wy * wz) * ijx,
                (d * (f1 + f2 - f0 - f3) - (jx - jz) * wz * wx) * ijy,
                (c * (f1 + f3 - f0 - f2) - (jy - jx) * wx * wy) * ijz)



# --------------------------------------------------------------- factory ---

def plant_floor(cfg) -> FloorParams | None:
    """The floor ``cfg.floor`` describes (None: ``floor.enabled`` false), its
    contact checked against the law's RK4 step: a margin below 2
    (:func:`vehicle_sil.floor.rk4_margin`) is a one-line ``ConfigError``."""
    if not cfg.floor.enabled:
        return None
    F = floor_params(cfg.floor, cfg.vehicle, cfg.control.gravity)
    margin = rk4_margin(F, 1.0 / cfg.control.law_rate_hz)
    if margin < 2.0:
        from configs.schema import ConfigError

        raise ConfigError(f"config key 'floor.natural_freq_hz' = {cfg.floor.natural_freq_hz}: the contact is too "
                          f"stiff for the law's step 1/{cfg.control.law_rate_hz:g} s (RK4 margin {margin:.2f}, "
                          f"needs 2): lower it, or floor.friction_rate_max")
    return F


def make_plant(cfg):
    """The plant ``cfg.plant`` names (``'ideal'`` | ``'rotors'``), hovering at
    ``cfg.trajectory.start`` = (x, y, z, yaw), or with ``lifecycle.start:
    landed`` resting on the floor below it, rotors stopped; with the floor of
    ``cfg.floor`` (:func:`plant_floor`)."""
    x, y, z, yaw = cfg.trajectory.start
    g = cfg.control.gravity
    floor = plant_floor(cfg)
    landed = cfg.lifecycle.start == "landed"
    if cfg.plant == "ideal":
        return IdealPlant(cfg.ideal, cfg.vehicle, g, (x, y, z), yaw, floor, landed)
    if cfg.plant == "rotors":
        return RotorPlant(cfg.vehicle, g, (x, y, z), yaw, floor, landed)
    raise ValueError(f"unknown plant '{cfg.plant}' (ideal | rotors)")
