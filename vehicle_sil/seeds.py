"""The vehicle's random streams, by name. Each is a child of
``numpy.random.SeedSequence(cfg.seed)``: independent of the others, so adding
draws to one stream never shifts another. A stream's index is its identity in
every recorded run: append new names, never reorder."""
from __future__ import annotations

import numpy as np

STREAMS = ("onboard_sensors", "pose_sensors", "link", "wind")


def stream(seed: int, name: str) -> np.random.SeedSequence:
    """The named child of ``SeedSequence(seed)`` (same as ``.spawn(n)[index]``)."""
    return np.random.SeedSequence(seed, spawn_key=(STREAMS.index(name),))


def rng(seed: int, name: str) -> np.random.Generator:
    return np.random.default_rng(stream(seed, name))
