"""Pluggable models of the acceleration error ``f_e`` (eq. ``sys``).

A model answers, for one pose, ``f_e`` and its first two time derivatives in
the world frame. Three exist, chosen by the scenario's ``compensation`` key:

- ``none``: :class:`ZeroDisturbance`, ``f_e = 0`` (streamed all the same);
- ``issgpr``: :class:`LearnedDisturbance`, the paper's method (section III.C):
  ISSGPR trained online on ``y = (v_t - v_{t-dT}) / dT - (u z + g)``, its
  analytic derivatives (eqs. ``modd1``, ``modd2``) chained through
  ``xi_dot``, ``xi_ddot`` from the model (eqs. ``acc``, ``jerk``);
- ``l1``: :class:`L1Disturbance`, the L1 adaptive estimate (offboard/l1.py),
  with zero derivatives;
- ``issgpr+l1``: :class:`LearnedL1Disturbance`, beyond the paper: the learned
  model, and an L1 estimate of the residual it leaves (the strategy
  ``fl+issgpr+l1``; its class docstring says how it differs from L1-GP and
  GP-MRAC).

Pure: time and everything else come in with the poses; files only in the
learner's ``save``/``load``.
"""
from __future__ import annotations

import math
from collections import deque
from pathlib import Path
from typing import Protocol

import numpy as np

from offboard.issgpr import ISSGPR, features_pv, features_pv_yaw

_Z3 = np.zeros(3)


class DisturbanceModel(Protocol):
    def observe(self, t: float, p_w: np.ndarray, v_w: np.ndarray, q_wb: np.ndarray,
                u: float | None, u_dot: float | None, fresh: bool = True,
                omega_b: np.ndarray | None = None, psi_ddot: float = 0.0) -> None:
        """Take one pose (and the thrust state of the same pose, if known).
        ``fresh`` is False for a pose that follows a gap in the pose stream:
        a learner must not difference across it (no training pair)."""

    def train(self, t: float, p_w: np.ndarray, v_w: np.ndarray, q_wb: np.ndarray,
              u: float | None, fresh: bool = True) -> None:
        """The learning half of :meth:`observe`: take the pose at ``t`` with its
        thrust ``u`` (``None``: never known). Called in pose order, once per pose,
        possibly later than the pose was answered (the motion-capture path: the
        state arrives after the pose)."""

    def predict_at(self, t: float, p_w: np.ndarray, v_w: np.ndarray, q_wb: np.ndarray,
                   u: float | None, u_dot: float | None, omega_b: np.ndarray | None = None,
                   psi_ddot: float = 0.0) -> None:
        """The answering half of :meth:`observe`: ``f_e`` and its derivatives at
        this pose from what has been learned so far, with the thrust ``u`` given
        (the pose's own, or the latest known); read it with :meth:`predict`.
        ``observe`` is ``train`` then ``predict_at``."""

    def predict(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(f_e, f_e_dot, f_e_ddot)`` at the last observed pose, world ENU."""


class ZeroDisturbance:
    """``f_e = 0``: the law without a disturbance model."""

    def observe(self, t, p_w, v_w, q_wb, u, u_dot, fresh=True, omega_b=None, psi_ddot=0.0) -> None:
        pass

    def train(self, t, p_w, v_w, q_wb, u, fresh=True) -> None:
        pass

    def predict_at(self, t, p_w, v_w, q_wb, u, u_dot, omega_b=None, psi_ddot=0.0) -> None:
        pass

    def predict(self):
        return _Z3, _Z3, _Z3

    def f_at(self, p_w, v_w, q_wb):
        return _Z3


def _rot_rows(q) -> tuple:
    """The rows of the body to world rotation of the unit quaternion ``q = (w,
    x, y, z)``, as Python floats (the same IEEE operations as on numpy scalars,
    at a fraction of their cost)."""
    w, x, y, z = np.asarray(q, float).tolist()
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def _rot(q) -> np.ndarray:
    """Body to world rotation (3, 3) of the unit quaternion ``q = (w, x, y, z)``."""
    return np.array(_rot_rows(q))


def heading_rate(R: np.ndarray, omega_b) -> float:
    """The exact rate of the heading ``psi = atan2(R10, R00)``, rad/s, from the
    attitude ``R`` (body to world) and the body rates: with ``R_dot = R
    [omega_b]x``, ``R00_dot = R01 r - R02 q`` and ``R10_dot = R11 r - R12 q``,
    so ``psi_dot = (R00 R10_dot - R10 R00_dot) / (R00^2 + R10^2)``; with ZYX
    angles it is ``(q sin phi + r cos phi) / cos theta``. Where body x is
    nearly vertical (``R00^2 + R10^2 < 1e-6``) the heading is undefined and the
    world z rate ``(R omega_b)_z`` stands in."""
    if omega_b is None:
        return 0.0
    _, wq, wr = float(omega_b[0]), float(omega_b[1]), float(omega_b[2])
    r00, r01, r02 = float(R[0, 0]), float(R[0, 1]), float(R[0, 2])
    r10, r11, r12 = float(R[1, 0]), float(R[1, 1]), float(R[1, 2])
    h = r00 * r00 + r10 * r10
    if h < 1e-6:
        return float(R[2, 0] * omega_b[0] + R[2, 1] * wq + R[2, 2] * wr)
    return (r00 * (r11 * wr - r12 * wq) - r10 * (r01 * wr - r02 * wq)) / h


class LearnedDisturbance:
    """The paper's learned acceleration error model, fed one pose at a time.

    Training pairs: ``y = (v_t - v_{t-dT}) / dT - mean(u z + g)`` over the
    interval (the paper's ``u_{t-1} z_{t-1}`` taken as the interval's mean, so a
    ``dT`` longer than the pose period stays consistent), input ``xi`` at the
    interval's midpoint (mean of its ends). A gap in the poses empties the
    history: no pair spans it. ``u`` is the vehicle's thrust state of the same
    pose (FL_VEHICLE_STATE), ``z`` the body z axis of its ODOMETRY.

    Prediction at the pose: ``f = f_e(xi)``; ``a = u z + g + f`` and
    ``j = u_dot z + u z_dot + f_dot`` (eqs. ``acc``, ``jerk``, ``z_dot = omega_w
    x z``) give ``xi_dot``, ``xi_ddot`` and by the chain rule ``f_dot = J
    xi_dot``, ``f_ddot = J xi_ddot + xi_dot^T H xi_dot``. With
    ``dynamics=False`` the derivatives are sent as zero (the ablation).
    """

    def __init__(self, learner_cfg, gravity: float, dynamics: bool = True):
        L = learner_cfg
        self.yaw = L.features == "pv_yaw"
        d = 8 if self.yaw else 6
        scales = (L.length_scale_pv,) * 6 + ((L.length_scale_yaw,) * 2 if self.yaw else ())
        self.state_in = L.state_in
        self.state_out = L.state_out
        self.loaded = False
        self.model = None
        if L.state_in and Path(L.state_in).exists():
            # a restarted ground picks up where it stopped (a missing file: a first run)
            self.model = ISSGPR.load(L.state_in)
            self.loaded = True
        if self.model is None:
            self.model = ISSGPR(n_features=L.n_features, length_scales=scales, sigma_f=L.sigma_f,
                                sigma_n=L.sigma_n, n_outputs=3, seed=L.seed)
        if self.model.n_inputs != d:
            raise ValueError(f"learner.state_in {L.state_in}: a model of {self.model.n_inputs} inputs, "
                             f"but learner.features = {L.features} needs {d}")
        self.dT = L.dT
        self.g = np.array([0.0, 0.0, -gravity])
        self._g = (0.0, 0.0, -float(gravity))
        self.dynamics = dynamics
        self.hist: deque = deque()
        self._no_pair = [0.0] * (d + 3)      # train_chain_pv's (mid, y) on a pose that completes no pair
        self.trained = 0
        self.out = (_Z3, _Z3, _Z3)
        self.last_y = None          # the last training target (the measured disturbance), for logs

    def _xi(self, p, v, psi):
        return features_pv_yaw(p, v, psi) if self.yaw else features_pv(p, v)

    def observe(self, t, p_w, v_w, q_wb, u, u_dot, fresh=True, omega_b=None, psi_ddot=0.0) -> None:
        """Train on the pair this pose completes, then predict at it.

        The yaw rate in ``xi_dot`` (pv_yaw features) is the exact rate of the
        heading ``psi = atan2(R10, R00)`` from the attitude and the body rates,
        :func:`heading_rate`. (The world z component of the body rates,
        ``(R omega_b)_z = psi_dot - sin(theta) phi_dot`` with ZYX angles, which
        was used before, is ``psi_dot cos^2 theta`` in a steady yaw about the
        thrust axis: 48 % low at the 44 deg the yaw experiment tilts to, and
        39-79 % off at instants of its flights; tests/test_disturbance.py.)
        ``psi_ddot`` is the caller's (the ground passes the reference's: the
        pose carries no angular acceleration).
        """
        # the attitude's rows and the pose's floats made once, for both halves
        rows = _rot_rows(q_wb)
        p, v = np.asarray(p_w, float).tolist(), np.asarray(v_w, float).tolist()
        pair = self._pair(t, p, v, rows, u, fresh)
        xi, xd0, xdd0 = self._inputs(p, v, rows, u, u_dot, omega_b, psi_ddot)
        if xd0 is None:
            self._fold(pair)
            self.out = (self.model.predict(np.array(xi))[0], _Z3, _Z3)
            return
        # both halves in one call (ISSGPR.train_chain_pv: update, then chain_pv, as two calls would)
        x = np.array([*(pair[0] + pair[1] if pair is not None else self._no_pair), *xi, *xd0, *xdd0])
        ok, f, f_dot, f_ddot = self.model.train_chain_pv(x, pair is not None)
        if ok:
            self.trained += 1
            d = len(xi)
            self.last_y = x[d:d + 3]
        self.out = (f, f_dot, f_ddot)

    def train(self, t, p_w, v_w, q_wb, u, fresh=True) -> None:
        """Append this pose (with its thrust ``u``) to the history and train on
        the pair it completes; ``u`` None or ``fresh`` False empties the history.

        Per pose arithmetic on 3-vectors in Python floats (a numpy call on three
        numbers costs ~1 us, a float operation ~30 ns), in the order the numpy
        expressions had: the same numbers."""
        if u is None:
            self.hist.clear()
            return
        self._train(t, np.asarray(p_w, float).tolist(), np.asarray(v_w, float).tolist(), _rot_rows(q_wb), u,
                    fresh)

    def _train(self, t, p, v, rows, u, fresh) -> None:
        """:meth:`train` on the pose's position and velocity as lists of floats and
        its attitude as :func:`_rot_rows`."""
        self._fold(self._pair(t, p, v, rows, u, fresh))

    def _fold(self, pair) -> None:
        """Fold in the training pair ``(mid, y)`` of :meth:`_pair` (None: none)."""
        if pair is None:
            return
        y = np.array(pair[1])
        if self.model.update(np.array(pair[0]), y):
            self.trained += 1
            self.last_y = y

    def _pair(self, t, p, v, rows, u, fresh) -> tuple[list, list] | None:
        """The history's step for this pose (as :meth:`_train` takes it), and the
        training pair it completes, ``(mid, y)`` as lists of floats, if any."""
        if not fresh or u is None:
            self.hist.clear()
        if u is None:
            return None
        psi = float(np.arctan2(rows[1][0], rows[0][0])) if self.yaw else 0.0     # only pv_yaw uses it
        g0, g1, g2 = self._g
        acc = (u * rows[0][2] + g0, u * rows[1][2] + g1, u * rows[2][2] + g2)     # u z + g
        hist = self.hist
        hist.append((t, p, v, acc, psi))
        # train on the oldest sample at least dT back
        reach = self.dT - 1e-9
        while len(hist) >= 2 and t - hist[1][0] >= reach:
            hist.popleft()
        t0, p0, v0, _, psi0 = hist[0]
        if t - t0 >= reach and len(hist) >= 2:
            # the mean of u z + g over the poses before this one, summed in order (as numpy.mean sums)
            n = len(hist) - 1
            m0, m1, m2 = hist[0][3]
            for i in range(1, n):
                a0, a1, a2 = hist[i][3]
                m0, m1, m2 = m0 + a0, m1 + a1, m2 + a2
            dt = t - t0
            y = [(v[0] - v0[0]) / dt - m0 / n, (v[1] - v0[1]) / dt - m1 / n, (v[2] - v0[2]) / dt - m2 / n]
            mid = [0.5 * (p0[0] + p[0]), 0.5 * (p0[1] + p[1]), 0.5 * (p0[2] + p[2]),
                   0.5 * (v0[0] + v[0]), 0.5 * (v0[1] + v[1]), 0.5 * (v0[2] + v[2])]
            if self.yaw:                 # features_pv_yaw at the midpoint, the mean heading
                psi_m = float(np.arctan2(np.sin(psi0) + np.sin(psi), np.cos(psi0) + np.cos(psi)))
                mid += [math.sin(psi_m), math.cos(psi_m)]
            return mid, y
        return None

    def predict_at(self, t, p_w, v_w, q_wb, u, u_dot, omega_b=None, psi_ddot=0.0) -> None:
        """``f_e`` and its derivatives at this pose, with thrust ``u`` and its
        rate (``u`` None: the derivatives are sent as zero). ``xi_dot`` and
        ``xi_ddot`` contain ``f`` and ``f_dot`` themselves (``a = u z + g + f``,
        ``j = u_dot z + u z_dot + f_dot``): ``ISSGPR.chain_pv`` is given the
        rest, ``xi_dot0 = (v, u z + g, ...)`` and ``xi_ddot0 = (u z + g, u_dot z +
        u z_dot, ...)``, and chains them in one call. 3-vectors in Python floats
        as in :meth:`train`; ``R omega_b`` stays numpy's."""
        self._predict_at(np.asarray(p_w, float).tolist(), np.asarray(v_w, float).tolist(), _rot_rows(q_wb), u,
                         u_dot, omega_b, psi_ddot)

    def _predict_at(self, p, v, rows, u, u_dot, omega_b, psi_ddot) -> None:
        """:meth:`predict_at` on lists of floats and :func:`_rot_rows` (as :meth:`_train`)."""
        xi, xd0, xdd0 = self._inputs(p, v, rows, u, u_dot, omega_b, psi_ddot)
        if xd0 is None:
            self.out = (self.model.predict(np.array(xi))[0], _Z3, _Z3)
        else:
            self.out = self.model.chain_pv(np.array(xi), np.array(xd0), np.array(xdd0), in_place=True)

    def _inputs(self, p, v, rows, u, u_dot, omega_b, psi_ddot) -> tuple[list, list | None, list | None]:
        """The model's input ``xi`` at this pose and what its derivatives hold
        apart from ``f``, ``f_dot``: ``xi_dot0``, ``xi_ddot0`` of :meth:`predict_at`
        (None, None: the derivatives are sent as zero), as lists of floats."""
        if self.yaw:
            psi = float(np.arctan2(rows[1][0], rows[0][0]))
            sp, cp = math.sin(psi), math.cos(psi)
            xi = p + v + [sp, cp]                                   # features_pv_yaw
        else:
            xi = p + v                                              # features_pv
        if not self.dynamics or u is None:
            return xi, None, None
        (r00, r01, z0), (r10, r11, z1), (r20, r21, z2) = rows
        # one flat array reshaped (half the cost of numpy's nested conversion); R.dot is R @ (the
        # same BLAS gemv) without matmul's dispatch
        R = np.array((r00, r01, z0, r10, r11, z1, r20, r21, z2)).reshape(3, 3)
        wx, wy, wz = R.dot(omega_b).tolist() if omega_b is not None else (0.0, 0.0, 0.0)     # any numbers
        zd = (wy * z2 - wz * z1, wz * z0 - wx * z2, wx * z1 - wy * z0)      # z_dot = omega_w x z
        g0, g1, g2 = self._g
        a0 = [u * z0 + g0, u * z1 + g1, u * z2 + g2]                        # eq. acc without f_e
        ud = u_dot or 0.0
        j0 = [ud * z0 + u * zd[0], ud * z1 + u * zd[1], ud * z2 + u * zd[2]]  # eq. jerk without f_e_dot
        if self.yaw:                     # feature_rates_pv_yaw's chain rule for (sin psi, cos psi)
            pd = heading_rate(R, omega_b)
            return (xi, v + a0 + [cp * pd, -sp * pd],
                    a0 + j0 + [-sp * pd ** 2 + cp * psi_ddot, -cp * pd ** 2 - sp * psi_ddot])
        return xi, v + a0, a0 + j0

    def predict(self):
        return self.out

    def f_at(self, p_w, v_w, q_wb) -> np.ndarray:
        """``f_e`` alone at this pose from what has been learned so far (no
        derivatives, no thrust needed): the model's mean at ``xi`` as
        :meth:`predict_at` forms it."""
        rows = _rot_rows(q_wb)
        xi = np.asarray(p_w, float).tolist() + np.asarray(v_w, float).tolist()
        if self.yaw:
            psi = float(np.arctan2(rows[1][0], rows[0][0]))
            xi += [math.sin(psi), math.cos(psi)]
        return self.model.predict(np.array(xi))[0]

    def save(self) -> str | None:
        if self.state_out:
            self.model.save(self.state_out)
            return self.state_out
        return None


class L1Disturbance:
    """The L1 adaptive estimate (offboard/l1.py) as a disturbance model: its
    filtered estimate as ``f_e``, derivatives zero."""

    def __init__(self, l1_cfg, gravity: float):
        from offboard.l1 import L1Estimator
        self.est = L1Estimator(a_s=l1_cfg.a_s, omega_c=l1_cfg.omega_c, gravity=gravity,
                               filter_order=l1_cfg.filter_order)

    def observe(self, t, p_w, v_w, q_wb, u, u_dot, fresh=True, omega_b=None, psi_ddot=0.0) -> None:
        self.est.observe(t, p_w, v_w, q_wb, u, u_dot, fresh)

    def train(self, t, p_w, v_w, q_wb, u, fresh=True) -> None:
        self.est.observe(t, p_w, v_w, q_wb, u, None, fresh)

    def predict_at(self, t, p_w, v_w, q_wb, u, u_dot, omega_b=None, psi_ddot=0.0) -> None:
        pass                        # the estimate does not depend on this pose's u: f_e as adapted so far

    def predict(self):
        return self.est.predict()


class LearnedL1Disturbance:
    """``fl+issgpr+l1``: a learned model of ``f_e`` and an L1 adaptive
    estimate of the residual it leaves, added to it.

    The learned model (``learned``, a :class:`LearnedDisturbance`; tests put a
    zero model or an oracle in its place) trains on exactly the pairs it trains
    on in ``fl+issgpr``: nothing of the L1 estimate enters its targets. The L1
    estimator (``est``, an :class:`offboard.l1.L1Estimator` at
    ``l1.residual_omega_c`` with the filter of ``l1.residual_filter_order``)
    takes the learned ``f_e`` at each pose as a known
    input of its state predictor (``known_w``), held with ``u z + g`` over the
    interval that starts at the pose, so its plant model is ``v_dot = u z + g
    + f_learned + sigma_r`` and it estimates the residual ``sigma_r``. Sent:
    ``f_e = f_learned + sigma_r_filtered``, with the derivatives of the learned
    model alone (the L1 estimate is piecewise constant: it has none).

    The known input at a pose is the learned ``f_e`` sent for it (the model
    after training on the pair that pose completes); on the motion-capture
    path, where training comes after the answer, it is :meth:`LearnedDisturbance.f_at`
    at training time, the same model at the same ``xi``.

    Published relatives, and how this differs:

    - L1-GP (Gahlawat, Zhao, Patterson, Hovakimyan and Theodorou, "L1-GP: L1
      adaptive control with Bayesian learning", L4DC 2020): a GP learns the
      uncertainty from the L1 loop's own estimates and its mean enters the
      predictor as a known term, with the L1 law adapting to what the GP does
      not capture; the filter bandwidth is raised as the GP's variance falls.
      Here the learner trains on the paper's raw pairs ``y`` (not on L1's
      output), the learned model is a sparse-spectrum GP with analytic
      derivatives fed forward through ``s_ff``, and the bandwidth is fixed.
    - GP-MRAC (Chowdhary, Kingravi, How and Vela, "Bayesian nonparametric
      adaptive control using Gaussian processes", IEEE TNNLS 2015): the GP *is*
      the adaptive element of a model-reference loop, trained on the
      reference model's tracking error, with no separate fast estimator.
      Here the GP models the field's shape and a separate piecewise-constant
      L1 law follows what is left (the turbulence's gusts).
    """

    def __init__(self, learned, est):
        self.learned = learned
        self.est = est
        self.out = (_Z3, _Z3, _Z3)

    # the learner's face, as node and stats read it (a zero or oracle model has none)
    @property
    def model(self):
        return self.learned.model

    @property
    def trained(self):
        return self.learned.trained

    @property
    def loaded(self):
        return self.learned.loaded

    @property
    def last_y(self):
        return self.learned.last_y

    def save(self) -> str | None:
        save = getattr(self.learned, "save", None)
        return save() if save is not None else None

    def _compose(self) -> None:
        f, fd, fdd = self.learned.predict()
        self.out = (f + self.est.f_e_, fd, fdd)

    def observe(self, t, p_w, v_w, q_wb, u, u_dot, fresh=True, omega_b=None, psi_ddot=0.0) -> None:
        self.learned.observe(t, p_w, v_w, q_wb, u, u_dot, fresh, omega_b, psi_ddot)
        self.est.observe(t, p_w, v_w, q_wb, u, None, fresh, known_w=self.learned.predict()[0])
        self._compose()

    def train(self, t, p_w, v_w, q_wb, u, fresh=True) -> None:
        self.learned.train(t, p_w, v_w, q_wb, u, fresh)
        known = self.learned.f_at(p_w, v_w, q_wb) if u is not None else None
        self.est.observe(t, p_w, v_w, q_wb, u, None, fresh, known_w=known)

    def predict_at(self, t, p_w, v_w, q_wb, u, u_dot, omega_b=None, psi_ddot=0.0) -> None:
        self.learned.predict_at(t, p_w, v_w, q_wb, u, u_dot, omega_b, psi_ddot)
        self._compose()

    def predict(self):
        return self.out


def make_disturbance_model(cfg) -> DisturbanceModel:
    if cfg.compensation == "issgpr":
        return LearnedDisturbance(cfg.learner, cfg.control.gravity, cfg.disturbance_dynamics)
    if cfg.compensation == "l1":
        return L1Disturbance(cfg.l1, cfg.control.gravity)
    if cfg.compensation == "issgpr+l1":
        from offboard.l1 import L1Estimator
        return LearnedL1Disturbance(
            LearnedDisturbance(cfg.learner, cfg.control.gravity, cfg.disturbance_dynamics),
            L1Estimator(a_s=cfg.l1.a_s, omega_c=cfg.l1.residual_omega_c, gravity=cfg.control.gravity,
                        filter_order=cfg.l1.residual_filter_order))
    return ZeroDisturbance()
