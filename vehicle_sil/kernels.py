"""Compiled kernels of the 500 Hz hot path (numba): the RK4 steps of the two
plants and the rotor plant's mixer (``plant_numba.py``), the onboard FL law
(``law_numba.py``), the Dryden wind force (``wind_numba.py``), and the tick
that runs the attitude estimate, the law, the wind and the rotor plant's
step in one call (``tick_numba.py``, for :class:`vehicle_sil.tick.FusedTick`),
and the pose sample the radio pose path sends (``pose_numba.py``).

The plants' reference is :func:`vehicle_sil.dynamics.rk4_step` over
:func:`~vehicle_sil.dynamics.ideal_derivative` (eq. ``sys2``) and
:func:`~vehicle_sil.dynamics.rotor_derivative`; the law's
:func:`vehicle_sil.law.fl_step`; the wind's
:meth:`vehicle_sil.wind.WindDisturbance.force_w`; the tick's, those calls one
after the other as the node's loop makes them; the pose's, ``VehicleNode._pose_fields``.
The kernels compute the
same expressions in the same order, in IEEE double without fast-math (numba's
default: no reassociation, no fused multiply-add), so each returns
its reference's values bit for bit (``tests/test_kernels.py`` checks it over
random states). Measured by ``python -m tools.bench``: a plant step costs
about a quarter of the pure-Python one once the kernel is loaded.

Only the step away from the floor is compiled; a step within reach of the
floor (its contact model, :mod:`vehicle_sil.floor`) stays on the reference.

Loading: :func:`load` imports numba and the kernels on first use, compiling
them into numba's on-disk cache (``NUMBA_CACHE_DIR``, set here to
``~/.cache/quadfl/numba`` unless the user set it, checked writable). It
returns ``None``, and the plants use the reference, when numba is not
installed, fails to load, or ``QUADFL_NO_NUMBA=1`` is set. No socket, no
clock; the cache folder is the only file this module touches.
"""
from __future__ import annotations

import os

_loaded = False
_kernels = None


def cache_dir() -> str:
    """Where numba keeps the compiled kernels (``NUMBA_CACHE_DIR``, or
    ``~/.cache/quadfl/numba``, or ``XDG_CACHE_HOME/quadfl/numba``)."""
    d = os.environ.get("NUMBA_CACHE_DIR")
    if d:
        return d
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "quadfl", "numba")


def _cache_ready() -> bool:
    d = cache_dir()
    try:
        os.makedirs(d, exist_ok=True)
    except OSError:
        return False
    return os.access(d, os.W_OK | os.X_OK)


def disabled() -> bool:
    """``QUADFL_NO_NUMBA`` set to anything but empty or 0."""
    return os.environ.get("QUADFL_NO_NUMBA", "") not in ("", "0")


def load():
    """The compiled kernels (a namespace with ``ideal_rk4``, ``rotor_rk4``, ``mix``, ``rotor_step``,
    ``fl_step``, ``dryden_wind_force``, ``fl_rotor_tick``, ``pose_ned``),
    or ``None`` (numba missing, disabled, or failing: the reference runs)."""
    global _loaded, _kernels
    if _loaded:
        return _kernels
    _loaded = True
    if disabled():
        return None
    if not _cache_ready():
        return None     # every process would compile them again (~2 s): the reference instead
    os.environ.setdefault("NUMBA_CACHE_DIR", cache_dir())
    try:
        _kernels = _build()
    except Exception:  # noqa: BLE001 - numba absent or broken here: the reference path flies the same
        _kernels = None
    return _kernels


def _build():
    import types

    import numpy as np

    from configs.jit import import_numba
    import_numba()                      # without its BLAS probe: 0.1 s of the start (configs/jit.py)
    from vehicle_sil import law_numba as nl
    from vehicle_sil import plant_numba as nb
    from vehicle_sil import wind_numba as nw
    # one call of each, with the argument types the plants pass (tuples of floats), so
    # that the compile, or the load from the cache, happens here and not in a flight's tick
    x = (0.0,) * 6 + (1.0, 0.0, 0.0, 0.0) + (0.0,) * 3
    nb.ideal_rk4(x + (9.81,), (9.81,) + (0.0,) * 6, (9.81, 0.0), 0.002)
    nb.rotor_rk4(x + (500.0,) * 4, (500.0,) * 4 + (0.0,) * 3, (9.81,) + (1.0,) * 11, 0.002)
    nb.mix(9.81, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, (1.0,) * 24)
    # RotorPlant.use_kernels passes the constants as float arrays (dynamics.py)
    nb.rotor_step(x + (500.0,) * 4, 9.81, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, np.ones(24), np.ones(12), 0.002)
    # Onboard.use_kernels: the thrust state as floats, the constants as an array (law.law_consts)
    eye = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    nl.fl_step(9.81, 0.0, 9.81, (0.0,) * 3, eye, (0.0,) * 3, (0.0,) * 3, np.ones(13), 0.0, False)
    # WindDisturbance.use_kernels: the fans as rows of an array, the white noise its block and row
    nw.dryden_wind_force(np.ones((1, 12)), (0.0,) * 3, (0.0,) * 3, eye, np.ones((2, 5)), 1, np.zeros(11),
                         np.ones(28))
    # FusedTick (vehicle_sil/tick.py): its state and constants as arrays, the noise rows as their blocks
    from vehicle_sil import tick as tk
    from vehicle_sil import tick_numba as nt
    _fresh_if_stale(nt.fl_rotor_tick, _tick_sources())
    st = np.zeros(tk.ST_SIZE)
    st[tk.ST_X + 6] = 1.0
    nt.fl_rotor_tick(st, np.ones(tk.C_SIZE), np.ones((1, 12)), np.zeros((2, 6)), 1, np.zeros((2, 5)), 1,
                     np.zeros(11))
    _mark_fresh(_tick_sources())
    # VehicleNode._use_pose_kernel: either plant's state tuple, the noise as its block, arrays
    from vehicle_sil import pose_numba as npo
    for n in (14, 17):
        npo.pose_ned(x + (1.0,) * (n - 13), np.zeros((2, 9)), 1, np.zeros(6), np.ones(4))
    return types.SimpleNamespace(ideal_rk4=nb.ideal_rk4, rotor_rk4=nb.rotor_rk4, mix=nb.mix,
                                 rotor_step=nb.rotor_step, fl_step=nl.fl_step,
                                 dryden_wind_force=nw.dryden_wind_force, fl_rotor_tick=nt.fl_rotor_tick,
                                 pose_ned=npo.pose_ned)


#: what the compiled tick calls or reads (numba's cache stamps the kernel's own file only)
_TICK_DEPENDS = ("law_numba.py", "plant_numba.py", "wind_numba.py", "tick.py")
_HERE = os.path.dirname(os.path.abspath(__file__))


def _tick_stamp() -> str:
    """Where the digest of :func:`_tick_sources` is kept: the cache folder, under
    a name of this copy of the package (numba keeps each copy's code apart too,
    by its path, so two checkouts sharing the cache do not take turns compiling)."""
    import hashlib

    copy = hashlib.sha256(_HERE.encode()).hexdigest()[:16]
    return os.path.join(cache_dir(), f"tick_numba.{copy}.depends")


def _tick_sources() -> str:
    """A digest of the sources :data:`_TICK_DEPENDS` names."""
    import hashlib

    h = hashlib.sha256()
    for name in _TICK_DEPENDS:
        with open(os.path.join(_HERE, name), "rb") as f:
            h.update(f.read())
    return h.hexdigest()


def _fresh_if_stale(dispatcher, digest: str) -> None:
    """Drop ``dispatcher``'s cached code when what it calls changed since it
    was cached (the digest kept beside it differs, or none is kept): its
    next call compiles it afresh (``recompile`` with nothing compiled yet
    empties its cache)."""
    try:
        with open(_tick_stamp()) as f:
            kept = f.read().strip()
    except OSError:
        kept = None
    if kept != digest:
        dispatcher.recompile()


def _mark_fresh(digest: str) -> None:
    """Keep ``digest`` beside the compiled tick, which is now compiled from those sources."""
    path = _tick_stamp()
    tmp = f"{path}.{os.getpid()}.tmp"         # processes starting together each write their own
    try:
        with open(tmp, "w") as f:
            f.write(digest + "\n")
        os.replace(tmp, path)
    except OSError:
        pass


def main() -> int:
    """``python -m vehicle_sil.kernels``: compile the kernels into their cache
    now (the quickstart does, after the install), and say where and how long."""
    import time
    t0 = time.perf_counter()
    k = load()
    took = time.perf_counter() - t0
    if k is None:
        why = "QUADFL_NO_NUMBA is set" if disabled() else \
            ("the cache folder cannot be written" if not _cache_ready() else "numba did not load")
        print(f"vehicle_sil.kernels: the plant runs its pure-Python step ({why})")
    else:
        print(f"vehicle_sil.kernels: compiled plant, law, wind, tick and pose ready in {cache_dir()} "
              f"({took:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
