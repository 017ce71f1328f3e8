"""The trajectory kinds: ``trajectory.kind`` to the class that flies it.

Adding a kind: its class in a module of its own with ``from_config``,
``sample``, ``duration``, ``start_pose``, ``segments`` and ``continuous``
(:mod:`offboard.trajectory` says what each means), one line here, and its keys
(a dataclass in ``configs.schema.TRAJECTORY_KINDS``, defaults under
``trajectory_kinds:`` in ``configs/defaults.yaml``). A test holds the three to
the same names.
"""
from __future__ import annotations

from offboard.commanded import Commanded
from offboard.samples import Samples
from offboard.shapes import Circle, Helix, Lemniscate
from offboard.trajectory import Hover, SideSteps, Step, Weave, YawInPlace
from offboard.waypoints import Waypoints

KINDS = {
    "hover": Hover,
    "step": Step,
    "side_steps": SideSteps,
    "weave": Weave,
    "yaw_in_place": YawInPlace,
    "circle": Circle,
    "lemniscate": Lemniscate,
    "helix": Helix,
    "waypoints": Waypoints,
    "samples": Samples,
    "commanded": Commanded,
}


def make_trajectory(traj_cfg):
    """The trajectory object of ``Config.trajectory``."""
    return KINDS[traj_cfg.kind].from_config(traj_cfg)
