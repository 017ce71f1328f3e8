"""The configuration schema both processes share.

A scenario is YAML written by hand. It is merged over ``configs/defaults.yaml``
(the one place every default lives) and loaded into frozen, typed dataclasses
that validate on load. Any problem raises :class:`ConfigError` with one line
naming the key, for the command-line front ends to print.

``shared_hash`` is what the two processes compare at start-up (FL_HELLO): the
``control`` section, which both sides of the linearization must agree on.
The ``planning`` section (what a planned reference may ask, each limit inside
its ``control`` guard) is read by the ground's planning alone and not hashed.
"""
from __future__ import annotations

import copy
import dataclasses
import difflib
import hashlib
import json
import math
import os
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping

import yaml

from configs import CONFIG_DIR, DEFAULTS, SCENARIO_DIR


class ConfigError(ValueError):
    """A configuration problem, worded as one line for the user."""


# ---------------------------------------------------------------- schema ---
# A strategy is a label for a combination of separate keys (issue 4).
STRATEGIES = {
    "fl": {"controller": "fl", "compensation": "none", "disturbance_dynamics": True},
    "fl+issgpr": {"controller": "fl", "compensation": "issgpr", "disturbance_dynamics": True},
    "fl+issgpr-nodyn": {"controller": "fl", "compensation": "issgpr", "disturbance_dynamics": False},
    "fl+l1": {"controller": "fl", "compensation": "l1", "disturbance_dynamics": False},
    "pd+issgpr": {"controller": "so3", "compensation": "issgpr", "disturbance_dynamics": False},
    "fl+issgpr+l1": {"controller": "fl", "compensation": "issgpr+l1", "disturbance_dynamics": True},
}
# Each field carries its validation in metadata: ``rng`` = (lo, hi) inclusive,
# ``choices`` = allowed strings, ``n`` = vector length, ``nonzero`` = a vector
# that must not be zero, ``nullable`` = may be null, ``items`` = a list of
# mappings, each validated as that dataclass (keys ``where[i].name``),
# ``path`` = a file path, relative to the YAML file that names it and made
# absolute on load (:func:`resolve_paths`), ``copy`` = an input file a run
# folder keeps a copy of (:func:`input_files`).
# ``auto`` = may also be the string "auto" (``duration``: resolve_duration).

def _f(**meta: Any) -> Any:
    return dataclasses.field(metadata=meta)


# ------------------------------------------------------------ trajectories ---
# Each trajectory kind has its own keys, validated by that kind's dataclass
# below; their defaults are under ``trajectory_kinds:`` in defaults.yaml. A
# scenario writes the kind's keys flat under ``trajectory:``. The ground's class
# for each kind is in offboard/trajectory.py (``KINDS``); a test holds the two
# registries to the same names. (The keys live here, not beside the classes,
# because the vehicle loads the configuration too and never imports the ground.)

@dataclass(frozen=True)
class HoverKeys:
    """Hold ``start``."""


@dataclass(frozen=True)
class CommandedKeys:
    """The reference comes from a ground station (offboard/commanded.py, offboard/gcs.py):
    at rest at ``start`` (on the floor with ``lifecycle.start: landed``) until commanded."""


@dataclass(frozen=True)
class StepKeys:
    target: tuple[float, ...] = _f(n=4, rng=(-1e4, 1e4))
    at: float = _f(rng=(0.0, 1e6))


@dataclass(frozen=True)
class SideStepsKeys:
    target: tuple[float, ...] = _f(n=4, rng=(-1e4, 1e4))
    at: float = _f(rng=(0.0, 1e6))
    count: int = _f(rng=(1, 100000))
    period: float = _f(rng=(0.01, 1e6))


@dataclass(frozen=True)
class WeaveKeys:
    at: float = _f(rng=(0.0, 1e6))
    ramp: float = _f(rng=(0.01, 100.0))


@dataclass(frozen=True)
class YawInPlaceKeys:
    at: float = _f(rng=(0.0, 1e6))
    ramp: float = _f(rng=(0.01, 100.0))
    yaw_rate_deg_s: float = _f(rng=(-3600.0, 3600.0))
    turns: float = _f(rng=(0.0, 1000.0))


WAYPOINT_FILE_SUFFIXES = (".yaml", ".yml", ".csv")


@dataclass(frozen=True)
class CircleKeys:
    """A circle through ``start``, entered from hover and left back to hover
    (offboard/shapes.py)."""

    radius: float = _f(rng=(0.01, 1e4))
    plane: str = _f(choices=("xy", "xz", "yz"))
    start_angle_deg: float = _f(rng=(-360.0, 360.0))
    direction: str = _f(choices=("ccw", "cw"))
    peak_speed: float = _f(rng=(0.01, 100.0))
    laps: float = _f(rng=(0.01, 1e4))
    at: float = _f(rng=(0.0, 1e6))
    ramp: float = _f(rng=(0.01, 100.0))
    yaw_mode: str = _f(choices=("hold", "tangent"))


@dataclass(frozen=True)
class LemniscateKeys:
    """Gerono's figure-eight centred on ``start`` (offboard/shapes.py)."""

    a: float = _f(rng=(0.01, 1e4))
    b: float = _f(rng=(0.01, 1e4))
    plane: str = _f(choices=("xy", "xz", "yz"))
    peak_speed: float = _f(rng=(0.01, 100.0))
    laps: float = _f(rng=(0.01, 1e4))
    at: float = _f(rng=(0.0, 1e6))
    ramp: float = _f(rng=(0.01, 100.0))
    yaw_mode: str = _f(choices=("hold", "tangent"))


@dataclass(frozen=True)
class HelixKeys:
    """The circle, rising along the axis its plane leaves out (offboard/shapes.py)."""

    radius: float = _f(rng=(0.01, 1e4))
    rise_per_lap: float = _f(rng=(-1e4, 1e4))
    plane: str = _f(choices=("xy", "xz", "yz"))
    start_angle_deg: float = _f(rng=(-360.0, 360.0))
    direction: str = _f(choices=("ccw", "cw"))
    peak_speed: float = _f(rng=(0.01, 100.0))
    laps: float = _f(rng=(0.01, 1e4))
    at: float = _f(rng=(0.0, 1e6))
    ramp: float = _f(rng=(0.01, 100.0))
    yaw_mode: str = _f(choices=("hold", "tangent"))


@dataclass(frozen=True)
class WaypointsKeys:
    """A minimum-snap path through waypoints (offboard/minsnap.py), from
    ``start`` at rest to the last waypoint at rest; the waypoints inline or
    in a ``file`` (YAML or CSV, offboard/trajfiles.py), exactly one of the two."""

    waypoints: tuple | None = _f(rows=4, rng=(-1e4, 1e4), nullable=True)
    file: str | None = _f(nullable=True, path=True, copy=True)
    times: tuple | None = _f(seq=True, rng=(0.0, 1e6), nullable=True)
    at: float = _f(rng=(0.0, 1e6))
    max_speed: float = _f(rng=(0.01, 100.0))
    max_accel: float = _f(rng=(0.01, 100.0))
    max_yaw_rate_deg_s: float = _f(rng=(0.1, 3600.0))
    max_yaw_accel_deg_s2: float = _f(rng=(0.1, 36000.0))
    yaw_mode: str = _f(choices=("short", "absolute"))
    stop_at_waypoints: bool = _f()

    def __post_init__(self):
        if (self.waypoints is None) == (self.file is None):
            both = "not both" if self.file is not None else "one of them"
            raise ConfigError(f"trajectory kind 'waypoints' takes its waypoints inline (trajectory.waypoints) "
                              f"or from a file (trajectory.file: YAML or CSV), {both}")
        if self.file is not None and Path(self.file).suffix.lower() not in WAYPOINT_FILE_SUFFIXES:
            raise ConfigError(f"config key 'trajectory.file' = {self.file!r}: a waypoints file ends in "
                              f"{', '.join(WAYPOINT_FILE_SUFFIXES)}")


@dataclass(frozen=True)
class SamplesKeys:
    """Timed positions from a CSV (``t,x,y,z[,yaw]``) fitted with a spline
    continuous through snap (offboard/samples.py), entered and left at rest."""

    file: str | None = _f(nullable=True, path=True, copy=True)
    at: float = _f(rng=(0.0, 1e6))
    smoothing: float | None = _f(rng=(1e-3, 1e3), nullable=True)
    tolerance_m: float = _f(rng=(1e-6, 10.0))

    def __post_init__(self):
        if self.file is None:
            raise ConfigError("config key 'trajectory.file' must name the CSV of samples (t,x,y,z[,yaw]) "
                              "for trajectory kind 'samples'")
        if Path(self.file).suffix.lower() != ".csv":
            raise ConfigError(f"config key 'trajectory.file' = {self.file!r}: the samples file is a CSV "
                              f"(ends in .csv)")


TRAJECTORY_KINDS: dict[str, type] = {
    "hover": HoverKeys,
    "step": StepKeys,
    "side_steps": SideStepsKeys,
    "weave": WeaveKeys,
    "yaw_in_place": YawInPlaceKeys,
    "circle": CircleKeys,
    "lemniscate": LemniscateKeys,
    "helix": HelixKeys,
    "waypoints": WaypointsKeys,
    "samples": SamplesKeys,
    "commanded": CommandedKeys,
}


@dataclass(frozen=True)
class Trajectory:
    """The reference: its ``kind``, the ``start`` pose both processes use, and
    the kind's own keys (``params``, the kind's dataclass above), which read
    as attributes of this section too (``cfg.trajectory.target``)."""

    kind: str = _f(choices=tuple(TRAJECTORY_KINDS))
    start: tuple[float, ...] = _f(n=4, rng=(-1e4, 1e4))
    params: Any = _f(kind_keys=True)

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            return getattr(object.__getattribute__(self, "params"), name)
        except AttributeError:
            kind = object.__getattribute__(self, "kind")
            raise AttributeError(f"trajectory kind {kind!r} has no key {name!r}") from None


@dataclass(frozen=True)
class LinkDir:
    """One direction of the emulated link beyond its fixed latency (vehicle_sil/link.py)."""

    jitter_ms: float = _f(rng=(0.0, 10000.0))
    jitter_dist: str = _f(choices=("none", "uniform", "exponential", "normal"))
    in_order: bool = _f()
    loss: float = _f(rng=(0.0, 0.99))
    burst_len: float | None = _f(rng=(1.0, 1e6), nullable=True)
    duplicate: float = _f(rng=(0.0, 1.0))
    corrupt: float = _f(rng=(0.0, 1.0))
    preset: str | None = _f(choices=("radio-2g4", "telemetry-57k6"), nullable=True)
    rate_bytes_s: float | None = _f(rng=(1.0, 1e10), nullable=True)
    overhead_bytes: float = _f(rng=(0.0, 1000.0))
    queue_limit_bytes: float | None = _f(rng=(1.0, 1e9), nullable=True)
    blackouts: tuple = _f(pairs=True, rng=(0.0, 1e6))
    trace: str | None = _f(nullable=True, path=True, copy=True)


@dataclass(frozen=True)
class Link:
    uplink_latency_ms: float = _f(rng=(0.0, 10000.0))
    downlink_latency_ms: float = _f(rng=(0.0, 10000.0))
    uplink: LinkDir = _f()
    downlink: LinkDir = _f()
    signing_key_file: str | None = _f(nullable=True, path=True)
    serial_bits_per_byte: int = _f(rng=(7, 13))
    serial_queue_bytes: int = _f(rng=(64, 1 << 24))


@dataclass(frozen=True)
class Control:
    k1: tuple[float, ...] = _f(n=3, rng=(0.0, 1e7))
    k2: tuple[float, ...] = _f(n=3, rng=(0.0, 1e7))
    k3: float = _f(rng=(0.0, 1e5))
    k4: float = _f(rng=(0.0, 1e4))
    k_yaw: float = _f(rng=(0.0, 1e4))
    k_yaw_rate: float = _f(rng=(0.0, 1e3))
    tau_u: float | None = _f(rng=(0.1, 1e4), nullable=True)
    pose_rate_hz: float = _f(rng=(1.0, 500.0))
    law_rate_hz: float = _f(rng=(50.0, 2000.0))
    gravity: float = _f(rng=(0.0, 100.0))
    u_min: float = _f(rng=(0.01, 100.0))
    u_max: float = _f(rng=(1.0, 1000.0))
    tilt_max_deg: float = _f(rng=(5.0, 89.0))
    alpha_max: float = _f(rng=(1.0, 1e5))
    kp: tuple[float, ...] = _f(n=3, rng=(0.0, 1e4))
    kv: tuple[float, ...] = _f(n=3, rng=(0.0, 1e4))
    k_theta: tuple[float, ...] = _f(n=3, rng=(0.0, 1e5))
    k_omega: tuple[float, ...] = _f(n=3, rng=(0.0, 1e4))


@dataclass(frozen=True)
class Planning:
    """What a planned reference may ask (tools/envelope.py); each inside its
    ``control`` guard of the same name (checked on load), not hashed."""

    u_min: float = _f(rng=(0.01, 100.0))
    u_max: float = _f(rng=(1.0, 1000.0))
    tilt_max_deg: float = _f(rng=(1.0, 89.0))
    omega_max: float = _f(rng=(0.01, 1000.0))
    alpha_max: float = _f(rng=(1.0, 1e5))


@dataclass(frozen=True)
class Ideal:
    tau: float | None = _f(rng=(0.1, 1e4), nullable=True)


@dataclass(frozen=True)
class Vehicle:
    mass: float = _f(rng=(0.01, 100.0))
    inertia: tuple[float, ...] = _f(n=3, rng=(1e-6, 10.0))
    arm_length: float = _f(rng=(0.01, 5.0))
    thrust_coefficient: float = _f(rng=(1e-12, 1.0))
    drag_torque_coefficient: float = _f(rng=(0.0, 1.0))
    rotor_speed_max: float = _f(rng=(1.0, 1e5))
    rotor_time_constant: float = _f(rng=(1e-4, 1.0))
    yaw_first_desaturation: bool = _f()
    thrust_error: float = _f(rng=(-0.5, 0.5))


@dataclass(frozen=True)
class Floor:
    """The floor and its landing-gear contact (vehicle_sil/floor.py)."""

    enabled: bool = _f()
    height: float = _f(rng=(-1e4, 1e4))
    gear_height: float = _f(rng=(0.0, 10.0))
    natural_freq_hz: float = _f(rng=(0.1, 1000.0))
    damping_ratio: float = _f(rng=(0.0, 10.0))
    friction: float = _f(rng=(0.0, 10.0))
    stick_speed: float = _f(rng=(1e-6, 10.0))
    friction_rate_max: float = _f(rng=(0.0, 1e5))


@dataclass(frozen=True)
class Lifecycle:
    """The flight's life cycle: a landed start, arming, the land detector
    (vehicle_sil/onboard.py, vehicle_sil/land_detector.py)."""

    start: str = _f(choices=("air", "landed"))
    idle_thrust: float = _f(rng=(0.0, 1000.0))
    spoolup_s: float = _f(rng=(0.0, 60.0))
    disarm_preflight_s: float = _f(rng=(0.0, 86400.0))
    disarm_land_s: float | None = _f(rng=(0.0, 86400.0), nullable=True)
    land_trigger_s: float = _f(rng=(0.0, 60.0))
    land_vz_max: float = _f(rng=(0.0, 10.0))
    land_rot_max_deg_s: float = _f(rng=(0.0, 3600.0))
    land_low_thrust: float = _f(rng=(0.0, 1.0))


@dataclass(frozen=True)
class Fan:
    """One entry of ``wind.fans``: a fan's jet (vehicle_sil/wind.py, FanJet)."""

    position: tuple[float, ...] = _f(n=3, rng=(-1e4, 1e4))
    axis: tuple[float, ...] = _f(n=3, rng=(-1e4, 1e4), nonzero=True)
    exit_speed: float = _f(rng=(0.0, 100.0))
    core_radius: float = _f(rng=(1e-3, 100.0))
    spread_deg: float = _f(rng=(0.0, 80.0))
    axial_decay: float = _f(rng=(1e-3, 1e6))
    lateral_decay: float | None = _f(rng=(1e-3, 1e6), nullable=True)
    profile: str = _f(choices=("gaussian", "cone"))


@dataclass(frozen=True)
class Wind:
    model: str = _f(choices=("none", "fans"))
    centre: tuple[float, ...] = _f(n=3, rng=(-1e4, 1e4))
    fans: tuple = _f(items=Fan)
    turbulence: float = _f(rng=(0.0, 1.0))
    turbulence_floor: float = _f(rng=(0.0, 10.0))
    correlation_time: float = _f(rng=(0.001, 100.0))
    turbulence_spectrum: str = _f(choices=("dryden", "first_order"))
    drag_plane: float = _f(rng=(0.0, 100.0))
    drag_axial: float = _f(rng=(0.0, 100.0))
    plate_normal: tuple[float, ...] = _f(n=3, rng=(-1e4, 1e4), nonzero=True)
    plate_area: float = _f(rng=(0.0, 10.0))
    plate_cd: float = _f(rng=(0.0, 5.0))
    air_density: float = _f(rng=(0.0, 10.0))


@dataclass(frozen=True)
class Learner:
    n_features: int = _f(rng=(1, 5000))
    features: str = _f(choices=("pv", "pv_yaw"))
    length_scale_pv: float = _f(rng=(1e-3, 1e4))
    length_scale_yaw: float = _f(rng=(1e-3, 1e4))
    sigma_f: float = _f(rng=(1e-6, 1e6))
    sigma_n: float = _f(rng=(1e-6, 1e6))
    dT: float = _f(rng=(0.001, 10.0))
    seed: int = _f(rng=(0, 2**63 - 1))
    state_in: str | None = _f(nullable=True, path=True)
    state_out: str | None = _f(nullable=True, path=True)


@dataclass(frozen=True)
class L1:
    a_s: float = _f(rng=(0.01, 1e4))
    omega_c: float = _f(rng=(0.01, 1e4))
    residual_omega_c: float = _f(rng=(0.01, 1e4))
    filter_order: int = _f(rng=(1, 2))
    residual_filter_order: int = _f(rng=(1, 2))


@dataclass(frozen=True)
class Sensors:
    gyro_noise: float = _f(rng=(0.0, 1.0))
    attitude_noise: float = _f(rng=(0.0, 0.5))
    position_noise: float = _f(rng=(0.0, 1.0))
    velocity_noise: float = _f(rng=(0.0, 1.0))
    velocity_source: str = _f(choices=("noisy_truth", "differentiated"))
    velocity_cutoff_hz: float = _f(rng=(0.1, 1000.0))
    pose_path: str = _f(choices=("downlink", "mocap"))
    mocap_rate_hz: float = _f(rng=(1.0, 1000.0))
    mocap_latency_s: float = _f(rng=(0.0, 1.0))
    mocap_sends_rates: bool = _f()


@dataclass(frozen=True)
class VehicleProcess:
    watchdog_s: float = _f(rng=(0.05, 3600.0))
    peer_alive_backstop_s: float = _f(rng=(0.1, 86400.0))
    hello_timeout_s: float = _f(rng=(0.1, 86400.0))
    gcs_rate_hz: float = _f(rng=(0.1, 500.0))
    failsafe_descent_rate: float = _f(rng=(0.0, 5.0))
    failsafe_speed_gain: float = _f(rng=(0.01, 100.0))
    failsafe_accel_max: float = _f(rng=(0.01, 50.0))
    command_hold_s: float = _f(rng=(0.005, 60.0))


@dataclass(frozen=True)
class Ground:
    hello_timeout_s: float = _f(rng=(0.1, 86400.0))
    vehicle_gone_s: float = _f(rng=(0.1, 3600.0))
    peer_alive_backstop_s: float = _f(rng=(0.1, 86400.0))
    disturbance_rate_hz: float = _f(rng=(0.1, 500.0))


@dataclass(frozen=True)
class Geofence:
    """A box in the local frame (world ENU, m): ``min`` below ``max`` on every
    axis (checked on load); offboard/geofence.py refuses what lies outside."""

    min: tuple[float, ...] = _f(n=3, rng=(-1e4, 1e4))
    max: tuple[float, ...] = _f(n=3, rng=(-1e4, 1e4))

    def __post_init__(self):
        for i, axis in enumerate("xyz"):
            if not self.min[i] < self.max[i]:
                raise ConfigError(f"config key 'gcs.geofence.min' = {list(self.min)}: its {axis} "
                                  f"({self.min[i]:g}) must be below gcs.geofence.max's ({self.max[i]:g})")


@dataclass(frozen=True)
class Gcs:
    """The ground's face to a ground station (issue 13): PX4's identity,
    commands, setpoints, missions, parameters (offboard/params.py serves the
    tunable keys under FL_* and PX4 names)."""

    origin: tuple[float, ...] = _f(n=3, rng=(-1e4, 1e5))
    takeoff_alt_m: float = _f(rng=(0.1, 100.0))
    land_speed_m_s: float = _f(rng=(0.05, 5.0))
    max_speed_m_s: float = _f(rng=(0.01, 20.0))
    max_accel_m_s2: float = _f(rng=(0.01, 20.0))
    offboard_loss_timeout_s: float = _f(rng=(0.05, 60.0))
    acceptance_radius_m: float = _f(rng=(0.01, 100.0))
    mission_max_items: int = _f(rng=(1, 65535))
    mission_retry_s: float = _f(rng=(0.01, 60.0))
    mission_timeout_s: float = _f(rng=(0.1, 600.0))
    signing_key_file: str | None = _f(nullable=True, path=True)
    geofence: Geofence = _f()

    def __post_init__(self):
        lat, lon, _ = self.origin
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise ConfigError(f"config key 'gcs.origin' = {list(self.origin)}: latitude must be in "
                              f"[-90, 90] and longitude in [-180, 180] degrees")
        if self.mission_retry_s >= self.mission_timeout_s:
            raise ConfigError(f"config key 'gcs.mission_retry_s' = {self.mission_retry_s} must be below "
                              f"gcs.mission_timeout_s = {self.mission_timeout_s}")


@dataclass(frozen=True)
class Config:
    duration: float | str = _f(rng=(0.01, 1e6), auto=True)     # s, or "auto": resolve_duration()
    settle_s: float = _f(rng=(0.0, 1e6))
    plant: str = _f(choices=("ideal", "rotors"))
    controller: str = _f(choices=("fl", "so3", "reduced"))
    seed: int = _f(rng=(0, 2**63 - 1))
    strategy: str | None = _f(choices=tuple(STRATEGIES), nullable=True)
    compensation: str = _f(choices=("none", "issgpr", "l1", "issgpr+l1"))
    disturbance_dynamics: bool = _f()
    trajectory: Trajectory = _f()
    link: Link = _f()
    control: Control = _f()
    planning: Planning = _f()
    ideal: Ideal = _f()
    floor: Floor = _f()
    lifecycle: Lifecycle = _f()
    vehicle: Vehicle = _f()
    wind: Wind = _f()
    sensors: Sensors = _f()
    learner: Learner = _f()
    l1: L1 = _f()
    vehicle_process: VehicleProcess = _f()
    ground: Ground = _f()
    gcs: Gcs = _f()


# ---------------------------------------------------------------- loading ---

#: libyaml's safe loader where PyYAML was built with it (its wheels are): the same
#: documents, parsed ten times faster (defaults.yaml: 2.2 against 32 ms); every
#: process of a flight, its summary and its figure load the configuration
_SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def parse_yaml(text: str, path, error: type[Exception] = ConfigError):
    """``text`` (read from ``path``) as YAML; malformed YAML is one ``error``
    naming the file and line: ``w.yaml:2: not valid YAML (...)``."""
    try:
        return yaml.load(text, Loader=_SAFE_LOADER)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f":{mark.line + 1}" if mark is not None else ""
        raise error(f"{path}{where}: not valid YAML ({getattr(e, 'problem', e)})") from None


def _read_yaml(path: Path, what: str) -> dict:
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{what} not found: {path}") from None
    except OSError as e:
        raise ConfigError(f"cannot read {what} {path}: {e.strerror}") from None
    data = parse_yaml(text, path)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a scenario must be a YAML mapping of keys, got {type(data).__name__}")
    return data


def shipped_scenarios() -> list[str]:
    """Names of the scenarios shipped as package data."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def scenario_description(name: str) -> str:
    """A shipped scenario's one-line description: the first comment line of its YAML."""
    try:
        lines = (SCENARIO_DIR / f"{name}.yaml").read_text().splitlines()
    except OSError:
        return ""
    for line in lines:
        text = line.strip()
        if text.startswith("#"):
            return text.lstrip("#").strip()
        if text:
            break
    return ""


def _did_you_mean(word: str, candidates, prefix: str = "") -> str:
    """`` (did you mean 'PREFIX+match'?)`` for the closest candidate, or ``""``."""
    close = difflib.get_close_matches(word, [str(c) for c in candidates], n=1, cutoff=0.6)
    return f" (did you mean '{prefix}{close[0]}'?)" if close else ""


def _other_places(key: str, tree: Mapping, where: str = "") -> list[str]:
    """Dotted keys of ``tree`` whose last part is ``key`` (a key given at the wrong depth)."""
    out = []
    for k, v in tree.items():
        if k == key and where:
            out.append(f"{where}{k}")
        if isinstance(v, Mapping):
            out += _other_places(key, v, f"{where}{k}.")
    return out


def _unknown_key(key: str, name: str, known, where: str, defaults: Mapping | None = None) -> ConfigError:
    hint = _did_you_mean(name, known, where)
    if not hint and defaults is not None:
        places = _other_places(name, defaults)
        if places:
            hint = f" (did you mean {' or '.join(repr(p) for p in places[:3])}?)"
    return ConfigError(f"unknown config key '{key}'{hint}")


def resolve_scenario(name_or_path: str | Path) -> Path:
    """A scenario by path, or by the name of a shipped one (``r1_step``)."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    if p.suffix in ("", ".yaml", ".yml") and p.parent == Path("."):
        cand = SCENARIO_DIR / (p.stem + ".yaml")
        if cand.is_file():
            return cand
    names = shipped_scenarios()
    hint = _did_you_mean(p.stem, names) if p.parent == Path(".") else ""
    raise ConfigError(
        f"unknown scenario '{name_or_path}'{hint}: no such file, and not a shipped scenario "
        f"({', '.join(names)}; quadfl scenarios lists them)")


def _merge(base: dict, over: Mapping, where: str, root: Mapping | None = None) -> dict:
    root = base if root is None else root
    out = copy.deepcopy(base)
    for k, v in over.items():
        key = f"{where}{k}"
        if k not in base:
            raise _unknown_key(key, str(k), base, where, root)
        if isinstance(base[k], dict):
            if not isinstance(v, Mapping):
                raise ConfigError(f"config key '{key}' must be a mapping of keys")
            out[k] = _merge(base[k], v, key + ".", root)
        else:
            out[k] = copy.deepcopy(v)
    return out


def merge_overrides(a: Mapping, b: Mapping) -> dict:
    """Two override mappings as one, ``b`` winning key by key at every depth
    (checked against the schema only when loaded)."""
    out = dict(a)
    for k, v in b.items():
        out[k] = merge_overrides(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) else v
    return out


def _convert(cls: type, data: Mapping, where: str) -> Any:
    names = {f.name for f in fields(cls)}
    for k in data:
        if k not in names:                 # sections are merged over the defaults first; list items are not
            raise _unknown_key(f"{where}{k}", str(k), sorted(names), where)
    kwargs = {}
    for f in fields(cls):
        key = f"{where}{f.name}"
        if f.name not in data:
            raise ConfigError(f"missing config key '{key}'")
        kwargs[f.name] = _value(f, data[f.name], key)
    return cls(**kwargs)


def _convert_trajectory(data: Mapping, where: str) -> Trajectory:
    """``kind`` and ``start`` as usual; every other key by the kind's own dataclass."""
    f = {x.name: x for x in fields(Trajectory)}
    kind = _value(f["kind"], data.get("kind"), f"{where}kind")
    start = _value(f["start"], data.get("start"), f"{where}start")
    rest = {k: v for k, v in data.items() if k not in ("kind", "start")}
    return Trajectory(kind, start, _convert(TRAJECTORY_KINDS[kind], rest, where))


def _chosen_kind(kind: Any, layers: list) -> Any:
    """The trajectory kind the layers choose over ``kind`` (the last
    ``trajectory.kind`` given wins), unchecked."""
    for layer in layers:
        t = layer.get("trajectory") if isinstance(layer, Mapping) else None
        if isinstance(t, Mapping) and "kind" in t:
            kind = t["kind"]
    return kind


def _trajectory_defaults(base: dict, layers: list) -> None:
    """Give ``base['trajectory']`` the defaults of the kind the layers choose
    (the last ``trajectory.kind`` given wins), so that merging checks each key
    against that kind; a key of another kind is an error naming the kind."""
    kinds = base.pop("trajectory_kinds")
    tr = base["trajectory"]
    kind = _chosen_kind(tr["kind"], layers)
    if not isinstance(kind, str) or kind not in TRAJECTORY_KINDS:
        hint = _did_you_mean(str(kind), TRAJECTORY_KINDS, "") if isinstance(kind, str) else ""
        raise ConfigError(f"config key 'trajectory.kind' must be one of {', '.join(TRAJECTORY_KINDS)}, "
                          f"got {kind!r}{hint}")
    own = kinds.get(kind) or {}
    for layer in layers:
        t = layer.get("trajectory") if isinstance(layer, Mapping) else None
        if not isinstance(t, Mapping):
            continue
        for k in list(t):
            if k in ("kind", "start") or k in own:
                continue
            if any(k in (kinds.get(o) or {}) for o in TRAJECTORY_KINDS):
                if k in OLD_FLAT_TRAJECTORY and _same(t[k], OLD_FLAT_TRAJECTORY[k]):
                    del t[k]            # a run folder's config.yaml from before the kinds had keys of their own
                    continue
                keys = ", ".join(["kind", "start", *own]) or "kind, start"
                raise ConfigError(f"config key 'trajectory.{k}' is not a key of trajectory kind '{kind}' "
                                  f"(its keys: {keys})")
    tr.update(copy.deepcopy(own))


# Before each kind had keys of its own, a resolved config.yaml held every one of
# these with its default: such a key of another kind, at exactly this value,
# is dropped on load, so that recorded run folders still load and replay.
OLD_FLAT_TRAJECTORY = {"target": [0.0, 0.0, 0.0, 0.0], "at": 1.0, "count": 1, "period": 4.0, "ramp": 2.0,
                       "yaw_rate_deg_s": 120.0, "turns": 4.0}


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return not isinstance(a, bool) and isinstance(a, (int, float)) and a == b


def _number(v: Any, key: str, integer: bool = False) -> float | int:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"config key '{key}' must be a number, got {v!r}")
    if integer:
        if isinstance(v, float) and not v.is_integer():
            raise ConfigError(f"config key '{key}' must be an integer, got {v!r}")
        return int(v)
    v = float(v)
    if not math.isfinite(v):
        raise ConfigError(f"config key '{key}' must be finite, got {v!r}")
    return v


def _check_range(v: float, key: str, rng: tuple[float, float] | None) -> None:
    if rng is not None and not (rng[0] <= v <= rng[1]):
        raise ConfigError(f"config key '{key}' = {v!r} is out of range [{rng[0]:g}, {rng[1]:g}]")


def _value(f: dataclasses.Field, v: Any, key: str) -> Any:
    meta = f.metadata
    typ = f.type
    if meta.get("auto") and isinstance(v, str):          # duration: auto (resolve_duration)
        if v != "auto":
            raise ConfigError(f"config key '{key}' must be a number or 'auto', got {v!r}")
        return v
    section = _SECTION_CLASSES.get(typ)
    if section is not None:
        if not isinstance(v, Mapping):
            raise ConfigError(f"config key '{key}' must be a mapping of keys")
        if section is Trajectory:
            return _convert_trajectory(v, key + ".")
        return _convert(section, v, key + ".")
    if v is None:
        if meta.get("nullable"):
            return None
        raise ConfigError(f"config key '{key}' must not be null")
    items = meta.get("items")
    if items is not None:
        if not isinstance(v, (list, tuple)) or not all(isinstance(x, Mapping) for x in v):
            keys = ", ".join(f.name for f in fields(items))
            raise ConfigError(f"config key '{key}' must be a list of mappings with keys {keys}, got {v!r}")
        return tuple(_convert(items, x, f"{key}[{i}].") for i, x in enumerate(v))
    if meta.get("pairs"):
        if not isinstance(v, (list, tuple)) or not all(isinstance(x, (list, tuple)) and len(x) == 2 for x in v):
            raise ConfigError(f"config key '{key}' must be a list of [start_s, duration_s] pairs, got {v!r}")
        out = tuple((_number(a, key), _number(b, key)) for a, b in v)
        for a, b in out:
            _check_range(a, key, meta.get("rng"))
            _check_range(b, key, meta.get("rng"))
        return out
    if meta.get("path"):
        if not isinstance(v, str) or not v:
            raise ConfigError(f"config key '{key}' must be a file path, got {v!r}")
        return v
    if "choices" in meta:
        if not isinstance(v, str) or v not in meta["choices"]:
            raise ConfigError(f"config key '{key}' = {v!r} is not one of: {', '.join(meta['choices'])}")
        return v
    if typ in ("bool",):
        if not isinstance(v, bool):
            raise ConfigError(f"config key '{key}' must be true or false, got {v!r}")
        return v
    if "rows" in meta:                      # a list of at least one n-vector: waypoints
        n = meta["rows"]
        if (not isinstance(v, (list, tuple)) or not v
                or not all(isinstance(r, (list, tuple)) and len(r) == n for r in v)):
            raise ConfigError(f"config key '{key}' must be a list of rows of {n} numbers, got {v!r}")
        out = tuple(tuple(_number(x, f"{key}[{i}]") for x in r) for i, r in enumerate(v))
        for i, r in enumerate(out):
            for x in r:
                _check_range(x, f"{key}[{i}]", meta.get("rng"))
        return out
    if meta.get("seq"):                     # a list of numbers of any length: times
        if not isinstance(v, (list, tuple)) or not v:
            raise ConfigError(f"config key '{key}' must be a list of numbers, got {v!r}")
        out = tuple(_number(x, f"{key}[{i}]") for i, x in enumerate(v))
        for i, x in enumerate(out):
            _check_range(x, f"{key}[{i}]", meta.get("rng"))
        return out
    if "n" in meta:
        if not isinstance(v, (list, tuple)) or len(v) != meta["n"]:
            raise ConfigError(f"config key '{key}' must be a list of {meta['n']} numbers, got {v!r}")
        out = tuple(_number(x, key) for x in v)
        for x in out:
            _check_range(x, key, meta.get("rng"))
        if meta.get("nonzero") and not math.sqrt(sum(x * x for x in out)) > 1e-9:
            raise ConfigError(f"config key '{key}' must be a nonzero direction (it is normalised), got {v!r}")
        return out
    num = _number(v, key, integer=(typ == "int"))
    _check_range(num, key, meta.get("rng"))
    return num


# Section types by their annotation (a string, under ``from __future__ import annotations``).
_SECTION_CLASSES = {c.__name__: c for c in (Trajectory, LinkDir, Link, Control, Planning, Ideal, Floor,
                                             Lifecycle, Vehicle,
                                             Wind, Learner, L1, Sensors,
                                             VehicleProcess, Ground, Geofence, Gcs)}


def _cross_checks(cfg: Config) -> None:
    c = cfg.control
    if c.u_min >= c.u_max:
        raise ConfigError(f"config key 'control.u_min' = {c.u_min} must be below control.u_max = {c.u_max}")
    if c.u_max <= c.gravity:
        raise ConfigError(f"config key 'control.u_max' = {c.u_max} cannot hold hover against gravity {c.gravity}")
    ticks = c.law_rate_hz / c.pose_rate_hz
    if abs(ticks - round(ticks)) > 1e-9:
        raise ConfigError(f"config key 'control.pose_rate_hz' = {c.pose_rate_hz} must divide law_rate_hz = {c.law_rate_hz}")
    mt = c.law_rate_hz / cfg.sensors.mocap_rate_hz
    if abs(mt - round(mt)) > 1e-9:
        raise ConfigError(f"config key 'sensors.mocap_rate_hz' = {cfg.sensors.mocap_rate_hz:g} must divide "
                          f"control.law_rate_hz = {c.law_rate_hz:g}")
    dt_us = 1e6 / c.law_rate_hz
    if abs(dt_us - round(dt_us)) > 1e-9 or round(dt_us) % 4:
        raise ConfigError(f"config key 'control.law_rate_hz' = {c.law_rate_hz} must give a tick of a whole multiple of 4 us")
    pl = cfg.planning
    if pl.u_min >= pl.u_max:
        raise ConfigError(f"config key 'planning.u_min' = {pl.u_min} must be below "
                          f"planning.u_max = {pl.u_max}")
    if pl.u_min < c.u_min:
        raise ConfigError(f"config key 'planning.u_min' = {pl.u_min} is below its guard "
                          f"control.u_min = {c.u_min}")
    for key in ("u_max", "tilt_max_deg", "alpha_max"):
        if getattr(pl, key) > getattr(c, key):
            raise ConfigError(f"config key 'planning.{key}' = {getattr(pl, key)} is above its guard "
                              f"control.{key} = {getattr(c, key)}")
    tr = cfg.trajectory
    if tr.kind == "yaw_in_place" and tr.yaw_rate_deg_s == 0.0:
        raise ConfigError("config key 'trajectory.yaw_rate_deg_s' must not be 0 for kind yaw_in_place "
                          "(it turns 'turns' revolutions at this rate)")
    for i, f in enumerate(cfg.wind.fans):
        key = f"wind.fans[{i}].lateral_decay"
        if f.profile == "cone" and f.lateral_decay is None:
            raise ConfigError(f"config key '{key}' must be a length (m) for profile cone, got null")
        if f.profile != "cone" and f.lateral_decay is not None:
            raise ConfigError(f"config key '{key}' = {f.lateral_decay!r} applies to profile cone only "
                              f"(null for {f.profile})")
    _floor_checks(cfg)
    v = cfg.vehicle
    t_max = 4 * v.thrust_coefficient * v.rotor_speed_max ** 2
    if cfg.plant == "rotors" and t_max <= v.mass * c.gravity:
        raise ConfigError(f"vehicle: rotors give {t_max:.1f} N at most, less than the weight {v.mass * c.gravity:.1f} N")


def _floor_checks(cfg: Config) -> None:
    """The floor and the life cycle against the rest: a landed start needs the
    floor, an air start must not begin inside it, the contact must be stable at
    the law's RK4 step, and idle thrust must be clear of the law's 1/u guard."""
    fl, lc, c = cfg.floor, cfg.lifecycle, cfg.control
    if lc.start == "landed" and not fl.enabled:
        raise ConfigError("config key 'lifecycle.start' = 'landed' needs the floor: set floor.enabled: true")
    if lc.idle_thrust < c.u_min or lc.idle_thrust >= c.gravity:
        raise ConfigError(f"config key 'lifecycle.idle_thrust' = {lc.idle_thrust} must be at least "
                          f"control.u_min = {c.u_min} (the law's 1/u guard) and below gravity {c.gravity}")
    if not fl.enabled:
        return
    top = fl.height + fl.gear_height
    z0 = cfg.trajectory.start[2]
    if lc.start == "air" and z0 <= top:
        raise ConfigError(f"config key 'trajectory.start' z = {z0} is not above the floor's top {top:g} "
                          f"(floor.height + floor.gear_height): start higher, or set lifecycle.start: landed")
    # the contact's stiffness against the law's step: vehicle_sil.dynamics.make_plant (configs may
    # not import the vehicle's maths), the same one-line ConfigError


# ----------------------------------------------------------------- paths ---
# A path key (``path=True``) is relative to the YAML file that names it: a
# scenario's to the scenario's folder, defaults.yaml's to configs/, and the
# overrides given as a mapping (``--set``, which no file names) to the
# current folder. Each is made absolute on load, so a resolved config.yaml
# (a run folder's) names every file absolutely and flies from any folder.

def _absolute(v: str, base: Path) -> str:
    return os.path.abspath(os.path.join(base, os.path.expanduser(v)))


def _resolve(data: Any, cls: type, base: Path, kinds: list[str]) -> Any:
    if not isinstance(data, Mapping):
        return data                                 # not a mapping: left for validation to name
    own = {f.name: f for f in fields(cls)}
    out = dict(data)
    for k, v in data.items():
        f = own.get(k)
        if cls is Trajectory and k not in ("kind", "start"):
            f = next((g for kd in kinds for g in fields(TRAJECTORY_KINDS[kd]) if g.name == k), None)
        if f is None:
            continue                                # an unknown key: named by the merge
        section = _SECTION_CLASSES.get(f.type)
        if section is not None:
            out[k] = _resolve(v, section, base, kinds)
        elif f.metadata.get("path") and isinstance(v, str) and v:
            out[k] = _absolute(v, base)
    return out


def resolve_paths(layer: Mapping, base: str | Path, kind: str | None = None) -> dict:
    """``layer`` (a scenario's keys, or overrides) with every path key, a
    non-empty string, made absolute against the folder ``base`` (``~``
    expanded); a trajectory key is a path if it is one of ``kind`` (any kind
    when ``kind`` is None or unknown). Anything else is left as it is."""
    kinds = [kind] if kind in TRAJECTORY_KINDS else list(TRAJECTORY_KINDS)
    return _resolve(layer, Config, Path(base), kinds)


def input_files(cfg: Config) -> list[tuple[str, str]]:
    """``(key, path)`` of each input file ``cfg`` names (the ``copy=True``
    path keys that are set: the trajectory's file, the link traces), in
    schema order; keys dotted as a scenario writes them (``trajectory.file``)."""
    out: list[tuple[str, str]] = []

    def walk(obj: Any, where: str) -> None:
        if isinstance(obj, Trajectory):
            obj = obj.params                        # the kind's keys are written flat
        for f in fields(obj):
            v = getattr(obj, f.name)
            if dataclasses.is_dataclass(v):
                walk(v, f"{where}{f.name}.")
            elif f.metadata.get("copy") and v is not None:
                out.append((f"{where}{f.name}", v))

    walk(cfg, "")
    return out


def load_config(scenario: str | Path | None = None, overrides: Mapping | None = None) -> Config:
    """Load ``defaults.yaml``, merge a scenario (path or shipped name) and
    ``overrides`` (a nested mapping, e.g. from ``--set``), validate, return.
    Path keys are relative to the file that names them (the scenario's
    folder; ``overrides``: the current folder) and come back absolute."""
    base = _read_yaml(DEFAULTS, "defaults file")
    layers, folders = [], []
    if scenario is not None:
        path = resolve_scenario(scenario)
        layers.append(_read_yaml(path, "scenario"))
        folders.append(Path(os.path.abspath(path)).parent)
    if overrides:
        layers.append(copy.deepcopy(dict(overrides)))
        folders.append(Path.cwd())
    _trajectory_defaults(base, layers)
    kind = _chosen_kind(base["trajectory"]["kind"], layers)
    base = resolve_paths(base, CONFIG_DIR, kind)
    layers = [resolve_paths(layer, folder, kind) for layer, folder in zip(layers, folders)]
    data = base
    for layer in layers:
        data = _merge(data, layer, "")
    strategy = data.get("strategy")
    if isinstance(strategy, str) and strategy in STRATEGIES:
        data.update(STRATEGIES[strategy])          # the label sets its keys
    cfg = _convert(Config, data, "")
    _cross_checks(cfg)
    return cfg


# ------------------------------------------------------- duration: auto ---
# ``duration: auto`` flies a trajectory to its end and ``settle_s`` beyond. The
# trajectory objects are the ground's (offboard/kinds.py), which configs may not
# import: the front end builds the trajectory and hands its end to
# resolve_duration before it writes a run's config.yaml; the two processes
# started by hand need a number (fixed_duration).

def resolve_duration(cfg: Config, motion_end_s: float) -> Config:
    """``cfg`` with ``duration: auto`` resolved to ``motion_end_s`` (the
    trajectory's ``duration``: when its motion ends, s) plus ``settle_s``;
    a ``cfg`` with a number as it is. A trajectory whose motion never ends
    (the weave: inf) or that never moves (hover: 0) is a ConfigError naming
    the key."""
    if cfg.duration != "auto":
        return cfg
    end = float(motion_end_s)
    kind = cfg.trajectory.kind
    if not math.isfinite(end):
        raise ConfigError(f"config key 'duration' = 'auto' needs a trajectory that comes to rest; kind "
                          f"'{kind}' never does: give duration in s")
    if not end > 0.0:
        raise ConfigError(f"config key 'duration' = 'auto' needs a trajectory that moves; kind '{kind}' "
                          f"holds still from the start: give duration in s")
    d = end + cfg.settle_s
    _check_range(d, "duration", next(f for f in fields(Config) if f.name == "duration").metadata["rng"])
    return dataclasses.replace(cfg, duration=d)


def fixed_duration(cfg: Config) -> float:
    """``cfg.duration`` in s, for a process started by hand: ``auto`` is a
    ConfigError saying to give ``--duration`` (only the front end, which
    builds the trajectory, resolves it)."""
    if cfg.duration == "auto":
        raise ConfigError("config key 'duration' is 'auto', which only quadfl fly resolves (from the "
                          "trajectory's end): give --duration S (quadfl traj check shows the value)")
    return float(cfg.duration)


def to_dict(cfg: Any) -> Any:
    """A plain nested dict (tuples as lists), the resolved configuration to dump."""
    if isinstance(cfg, Trajectory):                 # flat, as a scenario writes it
        return {"kind": cfg.kind, "start": to_dict(cfg.start), **to_dict(cfg.params)}
    if dataclasses.is_dataclass(cfg):
        return {f.name: to_dict(getattr(cfg, f.name)) for f in fields(cfg)}
    if isinstance(cfg, tuple):
        return [to_dict(x) for x in cfg]
    return cfg


def dump_yaml(cfg: Config) -> str:
    return yaml.safe_dump(to_dict(cfg), sort_keys=False)


def _hash(obj: Any) -> int:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"))
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big")


def shared_hash(cfg: Config) -> int:
    """Hash of what both processes must agree on: the control section and the controller."""
    return _hash({"controller": cfg.controller, "control": to_dict(cfg.control)})


def config_hash(cfg: Config) -> int:
    """Hash of the whole resolved configuration (provenance in summary.json)."""
    return _hash(to_dict(cfg))
