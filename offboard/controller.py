"""The ground's per-pose computation, without I/O: pose in, reply out.

Event driven: :meth:`GroundController.on_pose` is called once per pose and
stamps its reply with that pose's time; it reads no clock, so the same code
answers the SIL in either clock mode and, later, a real vehicle.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from configs.schema import Config
from offboard.cascade import attitude_target
from offboard.disturbance import make_disturbance_model
from offboard.feedforward import snap_ff
from offboard.pose_source import Pose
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


class GroundController:
    def __init__(self, cfg: Config):
        c = cfg.control
        self.k1 = np.array(c.k1)
        self.k2 = np.array(c.k2)
        self.k3 = c.k3
        self.k4 = c.k4
        self.kp = np.array(c.kp)
        self.kv = np.array(c.kv)
        self.g = c.gravity
        self.cascaded = cfg.controller != "fl"
        self.trajectory = make_trajectory(cfg.trajectory)
        self.disturbance = make_disturbance_model(cfg)
        self.vehicle_state: dict[int, tuple[float, float, float]] = {}

    def on_vehicle_state(self, t_usec: int, u: float, u_dot: float, u_des: float) -> None:
        self.vehicle_state = {t_usec: (u, u_dot, u_des)}

    def on_pose(self, pose: Pose, fresh: bool = True) -> Reply:
        """The reply to one pose. ``fresh`` False: the pose follows a gap (lost
        or late poses); the disturbance model is told not to learn across it."""
        t = pose.t_usec * 1e-6
        ref = self.trajectory.sample(t)
        vs = self.vehicle_state.get(pose.t_usec)
        self.disturbance.observe(t, pose.p_w, pose.v_w, pose.q_wb,
                                 vs[0] if vs else None, vs[1] if vs else None, fresh,
                                 omega_b=pose.omega_b, psi_ddot=ref.psi_ddot)
        f_e, f_e_dot, f_e_ddot = self.disturbance.predict()
        yaw = (ref.psi, ref.psi_dot, ref.psi_ddot)
        if self.cascaded:
            att = attitude_target(pose.p_w, pose.v_w, ref, self.kp, self.kv, self.g, f_e)
            return Reply(pose.t_usec, None, yaw, f_e, f_e_dot, f_e_ddot, ref, att)
        s = snap_ff(pose.p_w, pose.v_w, ref, self.k1, self.k2, self.k3, self.k4, f_e, f_e_dot, f_e_ddot)
        return Reply(pose.t_usec, s, yaw, f_e, f_e_dot, f_e_ddot, ref)
