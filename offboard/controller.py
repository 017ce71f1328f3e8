"""The ground's per-pose computation, without I/O: pose in, reply out.

Event driven: :meth:`GroundController.on_pose` is called once per pose and
stamps its reply with that pose's time; it reads no clock, so the same code
answers the SIL in either clock mode and, later, a real vehicle.

The disturbance model needs each pose's thrust state ``u`` (FL_VEHICLE_STATE of
the same time). On the radio downlink (``sensors.pose_path: downlink``) it comes
just before its pose. From a motion-capture system (``mocap``) the pose comes
straight and the state later, over the radio: the pose is answered at once,
predicted with the latest known ``u``, and the model trains on it when its state
arrives (:meth:`GroundController.on_vehicle_state`), in pose order, so it learns
from the same pairs as if the state had come first.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from configs.schema import Config
from offboard.cascade import attitude_target
from offboard.disturbance import make_disturbance_model
from offboard.feedforward import snap_ff_floats
from offboard.pose_source import Pose
from offboard.commanded import Commanded
from offboard.kinds import make_trajectory
from offboard.trajectory import Reference


@dataclass(frozen=True)
class Reply:
    """What the ground answers one pose with. ``s_ff_w`` for the law (controller
    ``fl``); ``attitude`` = ``(q_d, omega_d, u_d)`` for the cascaded baselines."""

    t_usec: int
    s_ff_w: np.ndarray | None
    yaw_ref: tuple[float, float, float]     # psi, psi_dot, psi_ddot
    f_e: np.ndarray
    f_e_dot: np.ndarray
    f_e_ddot: np.ndarray
    ref: Reference
    attitude: tuple | None = None

    def __init__(self, t_usec, s_ff_w, yaw_ref, f_e, f_e_dot, f_e_ddot, ref, attitude=None):
        # stored straight in the instance's dict, as offboard.trajectory.Reference (why there)
        d = self.__dict__
        d["t_usec"], d["s_ff_w"], d["yaw_ref"], d["f_e"], d["f_e_dot"], d["f_e_ddot"] = (
            t_usec, s_ff_w, yaw_ref, f_e, f_e_dot, f_e_ddot)
        d["ref"], d["attitude"] = ref, attitude


class GroundController:
    def __init__(self, cfg: Config):
        c = cfg.control
        self.k1 = np.array(c.k1)
        self.k2 = np.array(c.k2)
        self.k3 = c.k3
        self.k4 = c.k4
        self.kp = np.array(c.kp)
        self.kv = np.array(c.kv)
        self._k1, self._k2 = tuple(self.k1.tolist()), tuple(self.k2.tolist())     # snap_ff_floats' gains
        self.g = c.gravity
        self.cascaded = cfg.controller != "fl"
        if cfg.trajectory.kind == "commanded":      # at the floor's rest height with a landed start
            self.trajectory = Commanded.from_config(cfg.trajectory, cfg)
        else:
            self.trajectory = make_trajectory(cfg.trajectory)
        self.disturbance = make_disturbance_model(cfg)
        self.vehicle_state: dict[int, tuple[float, float, float]] = {}
        # the motion-capture path: states arrive after their poses (module docstring)
        self.deferred = cfg.sensors.pose_path == "mocap"
        # a state matches a pose within a quarter of the state period: the pose's time is
        # mapped from the motion-capture clock (TIMESYNC, tens of us), the state's is exact
        self.match_tol_us = int(0.25e6 / cfg.sensors.mocap_rate_hz)
        self.states: deque = deque(maxlen=64)     # (t_usec, u, u_dot, u_des), arrival order
        self.latest: tuple | None = None          # the newest state by time
        self.pending: deque = deque()             # (pose, fresh) answered, not yet trained on
        self.untrained = 0                        # poses whose state never came (trained as u unknown)

    def on_vehicle_state(self, t_usec: int, u: float, u_dot: float, u_des: float) -> None:
        if not self.deferred:
            self.vehicle_state = {t_usec: (u, u_dot, u_des)}
            return
        st = (t_usec, u, u_dot, u_des)
        self.states.append(st)
        if self.latest is None or t_usec > self.latest[0]:
            self.latest = st
        self._train_pending()

    def _train_pending(self) -> None:
        """Train, in pose order, on every answered pose whose state is here; a pose
        older than the newest state by more than the tolerance has lost its state
        (states come in order) and is trained on as one whose ``u`` is unknown."""
        tol = self.match_tol_us
        while self.pending:
            pose, fresh = self.pending[0]
            st = nearest_state(self.states, pose.t_usec, tol)
            if st is None:
                if self.latest is None or self.latest[0] <= pose.t_usec + tol:
                    return                      # may still come
                self.untrained += 1
            self.pending.popleft()
            self.disturbance.train(pose.t_usec * 1e-6, pose.p_w, pose.v_w, pose.q_wb,
                                   st[1] if st else None, fresh)

    def on_pose(self, pose: Pose, fresh: bool = True) -> Reply:
        """The reply to one pose. ``fresh`` False: the pose follows a gap (lost
        or late poses); the disturbance model is told not to learn across it."""
        t = pose.t_usec * 1e-6
        ref = self.trajectory.sample(t)
        if self.deferred:
            self.pending.append((pose, fresh))
            self._train_pending()
            st = nearest_state(self.states, pose.t_usec, self.match_tol_us) or self.latest
            self.disturbance.predict_at(t, pose.p_w, pose.v_w, pose.q_wb,
                                        st[1] if st else None, st[2] if st else None,
                                        omega_b=pose.omega_b, psi_ddot=ref.psi_ddot)
        else:
            vs = self.vehicle_state.get(pose.t_usec)
            self.disturbance.observe(t, pose.p_w, pose.v_w, pose.q_wb,
                                     vs[0] if vs else None, vs[1] if vs else None, fresh,
                                     omega_b=pose.omega_b, psi_ddot=ref.psi_ddot)
        f_e, f_e_dot, f_e_ddot = self.disturbance.predict()
        yaw = (ref.psi, ref.psi_dot, ref.psi_ddot)
        if self.cascaded:
            att = attitude_target(pose.p_w, pose.v_w, ref, self.kp, self.kv, self.g, f_e)
            return Reply(pose.t_usec, None, yaw, f_e, f_e_dot, f_e_ddot, ref, att)
        s = np.array(snap_ff_floats(pose.p_w.tolist(), pose.v_w.tolist(), ref.floats(), self._k1, self._k2,
                                    self.k3, self.k4, f_e.tolist(), f_e_dot.tolist(), f_e_ddot.tolist()))
        return Reply(pose.t_usec, s, yaw, f_e, f_e_dot, f_e_ddot, ref)


def nearest_state(states, t_usec: int, tol_us: int):
    """The state (``(t_usec, ...)``) nearest ``t_usec`` within ``tol_us``, or None."""
    best = None
    for st in states:
        d = abs(st[0] - t_usec)
        if d <= tol_us and (best is None or d < abs(best[0] - t_usec)):
            best = st
    return best
