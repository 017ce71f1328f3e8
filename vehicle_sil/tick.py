"""The 500 Hz tick's sense, law and plant step in one compiled call, where the
tick is plain: :class:`FusedTick`.

Pure: no socket, clock or file. The node (:mod:`vehicle_sil.node`) asks for a
:class:`FusedTick` once (:meth:`FusedTick.make`: feedback linearization on
the rotor plant, no floor, the compiled kernels loaded, a calm run or the
compiled Dryden wind) and runs it in the periods the onboard stack calls
plain (:meth:`vehicle_sil.onboard.Onboard.law_plain`: HOLD, or FLY with
valid commands); every other period (the failsafe, an expiry, the cascade,
the life cycle, the floor, the ideal plant, ``QUADFL_NO_NUMBA=1``) runs the
separate Python calls, which stay the reference. Both leave the plant, the
stack, the wind and the noise streams in the same state, bit for bit: the
kernel (vehicle_sil/tick_numba.py) computes the same expressions in the same
order, and the two paths may alternate within a flight.

The kernel keeps its inputs in one array updated in place (numba converts
an array for about the cost of one float argument, a 17-tuple of floats for
the cost of six); what the Python side changed since the last fused period
(the plant stepped by the reference, a new command, the thrust state of a
failsafe) is copied in before the call, found by identity.
"""
from __future__ import annotations

import numpy as np

from vehicle_sil.law import law_consts

#: the layout of the compiled tick's state array (vehicle_sil/tick_numba.py; updated in place): the rotor
#: plant's state, the law's (u, u_dot, u_des), the thrust the actuators achieved last period and whether
#: they saturated (1.0 or 0.0), s_ff_w, yaw_ref ...
ST_X, ST_TH, ST_U_SAT, ST_HAS_SAT, ST_S_FF, ST_YAW_REF, ST_SIZE = 0, 17, 20, 21, 22, 25, 28
#: ... and of its constants: law.law_consts, the plant's 1 + thrust_error, whether the wind blows (1.0 or
#: 0.0), the law period (s), WindDisturbance's compiled constants, Mixer.flat(), RotorPlant.params
C_LP, C_GAIN, C_WINDY, C_DT, C_KC, C_MP, C_PARAMS, C_SIZE = 0, 13, 14, 15, 16, 44, 68, 80

_NO_WHITE = np.zeros((1, 5))     # a calm run's stand-ins for the turbulence's arguments
_NO_FANS = np.zeros((0, 12))


class FusedTick:
    """Steps 4 and 5 of the node's loop (module docstring) for one flight's
    plant, onboard stack, wind and onboard noise."""

    __slots__ = ("_kern", "_plant", "_onboard", "_took_law", "_took_step", "_noise_next", "_white_next",
                 "_fans", "_wst", "_st", "_cst", "_x_of", "_th_of", "_s_ff_of", "_yaw_of")

    def __init__(self, kern, plant, onboard, wind_parts, noise, dt: float) -> None:
        self._kern = kern
        self._plant = plant
        self._onboard = onboard
        self._took_law = onboard.took_law
        self._took_step = plant.took_step
        self._noise_next = noise.next_index
        cst = np.zeros(C_SIZE)
        cst[C_LP:C_LP + 13] = law_consts(onboard.P)
        cst[C_GAIN] = plant._thrust_gain        # as RotorPlant.step scales u_cmd
        cst[C_DT] = dt
        mp, params = plant._step_consts
        cst[C_MP:C_MP + 24] = mp
        cst[C_PARAMS:C_PARAMS + 12] = params
        if wind_parts is None:
            self._fans, self._wst, self._white_next = _NO_FANS, np.zeros(11), None
        else:
            fans, kc, state, next_row = wind_parts
            cst[C_WINDY] = 1.0
            cst[C_KC:C_KC + 28] = kc
            self._fans, self._wst, self._white_next = fans, state, next_row
        self._cst = cst
        self._st = np.zeros(ST_SIZE)
        self._x_of = self._th_of = self._s_ff_of = self._yaw_of = None   # what _st holds (None: nothing yet)

    @classmethod
    def make(cls, kernels, plant, onboard, disturbance, noise, dt: float) -> FusedTick | None:
        """The fused tick of this flight, or None where it cannot stand for the
        separate calls: no compiled kernels (``kernels`` None), another plant
        than the compiled rotor plant, a floor, the cascade or the life
        cycle, a wind other than calm or the compiled Dryden one."""
        from vehicle_sil.dynamics import RotorPlant
        from vehicle_sil.wind import NoWind

        if kernels is None or not hasattr(kernels, "fl_rotor_tick"):
            return None
        if type(plant) is not RotorPlant or plant._step_k is None or plant.floor is not None:
            return None
        if onboard.cascaded or onboard.life is not None or onboard._fl_k is None:
            return None
        if isinstance(disturbance, NoWind):
            parts = None
        else:
            parts = disturbance.compiled_parts() if hasattr(disturbance, "compiled_parts") else None
            if parts is None:
                return None
        return cls(kernels.fl_rotor_tick, plant, onboard, parts, noise, dt)

    def run(self) -> float:
        """One plain period (:meth:`vehicle_sil.onboard.Onboard.law_plain`):
        the sensed attitude and rate, the law, the wind's force and the plant's
        step, as ``Onboard.control`` then ``plant.step`` make them; the
        thrust command ``u_cmd`` (m/s^2) the plant was given."""
        st = self._st
        pl = self._plant
        ob = self._onboard
        x = pl._x
        if x is not self._x_of:                  # stepped by the reference since (or the first period)
            st[ST_X:ST_X + 17] = x
            st[ST_U_SAT] = pl.achieved_u
            st[ST_HAS_SAT] = 1.0 if pl.saturated else 0.0
        th = ob.thrust
        if th is not self._th_of:
            st[ST_TH:ST_TH + 3] = th
        s_ff = ob.s_ff_w
        if s_ff is not self._s_ff_of:
            st[ST_S_FF:ST_S_FF + 3] = s_ff
            self._s_ff_of = s_ff
        yaw = ob.yaw_ref
        if yaw is not self._yaw_of:
            st[ST_YAW_REF:ST_YAW_REF + 3] = yaw
            self._yaw_of = yaw
        noise, i = self._noise_next()
        wn = self._white_next
        white, j = (_NO_WHITE, 0) if wn is None else wn()
        u_cmd, th_n, r22, f, y, f_rot, w_cmd, sat, achieved_u, u = self._kern(
            st, self._cst, self._fans, noise, i, white, j, self._wst)
        self._took_law(th_n, r22)
        self._th_of = ob.thrust
        self._took_step(x, y, f, f_rot, w_cmd, sat, achieved_u, u)
        self._x_of = y
        return u_cmd
