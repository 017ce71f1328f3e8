"""What the onboard controller and the pose path measure: truth plus seeded
white noise. Noise is drawn in blocks from an injected ``numpy.random.Generator``
(one stream per purpose), so the 500 Hz path pays a list lookup per tick and
a run is reproducible.
"""
from __future__ import annotations

import numpy as np

# the differenced velocity of a pose stream is shared with the ground (which
# differences the motion-capture stream itself): one implementation, in the wire package
from mavlink_dialect.differencing import DifferencedVelocity  # noqa: F401  (vehicle_sil.node imports it from here)


class NoiseBlock:
    """Rows of ``width`` independent N(0, sigma_i^2) draws, ``block`` rows at a time."""

    def __init__(self, rng: np.random.Generator, sigmas, block: int = 1024):
        self._rng = rng
        self._sig = np.asarray(sigmas, float)
        self._block = block
        self._arr = np.empty((0, self._sig.size))   # the block drawn last
        self._rows: list | None = []                # the same as lists of floats, made when first asked
        self._n = 0                                 # its rows
        self._i = 0

    def _draw(self) -> None:
        self._arr = self._rng.standard_normal((self._block, self._sig.size)) * self._sig
        self._rows = None
        self._n = self._block
        self._i = 0

    def next(self) -> list[float]:
        if self._i >= self._n:
            self._draw()
        rows = self._rows
        if rows is None:
            rows = self._rows = self._arr.tolist()
        row = rows[self._i]
        self._i += 1
        return row

    def next_index(self) -> tuple[np.ndarray, int]:
        """The next row as ``(block, index)``, unconverted (the compiled tick
        reads it there, vehicle_sil/tick_numba.py): the same stream, and the
        same count, as :meth:`next`, with which it may alternate."""
        i = self._i
        if i >= self._n:
            self._draw()
            i = 0
        self._i = i + 1
        return self._arr, i


def perturb_rotation(R: tuple, dx: float, dy: float, dz: float) -> tuple:
    """``R (I + [d]x)``: a small body-frame attitude error ``d`` (rad) applied to a
    row-major 9-tuple rotation. First order: for the sub-milliradian errors of an
    attitude estimate the loss of orthogonality is below 1e-6."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    return (r00 + r01 * dz - r02 * dy, r01 - r00 * dz + r02 * dx, r02 + r00 * dy - r01 * dx,
            r10 + r11 * dz - r12 * dy, r11 - r10 * dz + r12 * dx, r12 + r10 * dy - r11 * dx,
            r20 + r21 * dz - r22 * dy, r21 - r20 * dz + r22 * dx, r22 + r20 * dy - r21 * dx)


def perturb_quaternion(q, dx: float, dy: float, dz: float) -> tuple:
    """``q (x) (1, d/2)``, normalised: a small body-frame rotation error ``d`` (rad)."""
    w, x, y, z = q
    hx, hy, hz = 0.5 * dx, 0.5 * dy, 0.5 * dz
    nw = w - x * hx - y * hy - z * hz
    nx = x + w * hx + y * hz - z * hy
    ny = y + w * hy + z * hx - x * hz
    nz = z + w * hz + x * hy - y * hx
    n = (nw * nw + nx * nx + ny * ny + nz * nz) ** -0.5
    return (nw * n, nx * n, ny * n, nz * n)
