r"""Process models of the estimators: the exact discretisation (kf) and the closed form (ukf).

Nothing here integrates numerically: the linear Kalman filter steps with the
exact discretisation of :mod:`spinaxis.linear`, and the unscented filter
steps with the closed form of :mod:`spinaxis.analytic`.  The state layout is
:class:`~spinaxis.estimators.problem.EstimationProblem`'s.

Linear process model (kf)
-------------------------
On a load segment with force ``f`` the rows ``p, q, psi, phi`` (and ``u``)
of the linear model ``x' = A x + B [M1, M2, f1, f2, f3]`` (docs/theory/linear.md,
eq. (eq-linear-model)) do not
depend on ``Re rho, Im rho, v3, x3``, so the matching block of
``expm(A dt)`` is the exponential of the block: :func:`spinaxis.linear.discretise`
gives the exact transition of the estimated states, and its input matrix
gives the columns of the torque states (constant over a step).  A step
that crosses a segment boundary is split there and composed exactly; at the
boundary the torque states jump by the change of the prior mean
(:class:`LinearProcessModel`).

Closed-form process model (ukf)
-------------------------------
The attitude block is propagated by the closed form
(:func:`spinaxis.analytic.propagate`, seed eqs. (3), (6)-(11);
:func:`closed_form_attitude`).  It is affine in ``(p, q, psi, phi, M1, M2)``
for a given ``lam``; its matrix ``Phi(lam; dt)`` is evaluated by one
vectorised closed-form call on Chebyshev nodes in ``lam`` and interpolated
(see :class:`ClosedFormTransition`), which reproduces the direct call to
about 1e-15 (tested) at a fraction of its cost.

Examples
--------
>>> import spinaxis
>>> from spinaxis.estimators import EstimationProblem
>>> model = LinearProcessModel(EstimationProblem.from_scenario(spinaxis.default_scenario()))
>>> F, c, Q = model.step(0.0, 0.02)
>>> F.shape, bool(Q.any())
((6, 6), False)
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections import OrderedDict
from typing import Any

import numpy as np
from filterpy.common import van_loan_discretization

from spinaxis import analytic, guard, linear
from spinaxis.errors import ModelError, ValidityWarning

from .problem import EstimationProblem

__all__ = [
    "DT_DECIMALS",
    "CACHE_SIZE",
    "LinearProcessModel",
    "ClosedFormTransition",
    "closed_form_attitude",
    "SHORT_PHASE",
    "BurningTransition",
]

#: Indices of p, q, psi, phi, u_re, u_im in spinaxis.linear.LINEAR_STATES.
_LINEAR_INDEX = {name: linear.LINEAR_STATES.index(name) for name in ("p", "q", "psi", "phi", "u_re", "u_im")}

#: Step lengths are cached per dt rounded to this many decimals (s): 1e-12 s
#: changes ``expm(A dt)`` by about ``|A| 1e-12``, far below any tolerance.
DT_DECIMALS = 12

#: Largest number of cached steps per model (irregular sampling would
#: otherwise grow the cache without bound).  A burn caches one transition per
#: step time: 4096 hold the 3000 steps of a 60 s burn at 50 Hz, so a second
#: run over the same times (a Monte Carlo of one prior) computes none again.
CACHE_SIZE = 4096


def _dt_key(dt: float) -> float:
    return round(float(dt), DT_DECIMALS)


class _LRU(OrderedDict):
    """A small least-recently-used cache (``get`` refreshes, ``put`` evicts)."""

    def __init__(self, size: int = CACHE_SIZE) -> None:
        super().__init__()
        self.size = size

    def lookup(self, key: Any) -> Any:
        value = super().get(key)
        if value is not None:
            self.move_to_end(key)
        return value

    def put(self, key: Any, value: Any) -> Any:
        self[key] = value
        if len(self) > self.size:
            self.popitem(last=False)
        return value


# ---------------------------------------------------------------------------
# Linear process model (kf): the exact discretisation, cached per dt
# ---------------------------------------------------------------------------


class LinearProcessModel:
    r"""Exact discrete process ``x[k+1] = F x[k] + c + w`` of the kf.

    Parameters
    ----------
    problem : EstimationProblem
        Body, spin, schedule, burn and state layout.

    Attributes
    ----------
    names : tuple of str
        State names, length n.
    cache : OrderedDict
        Transitions of single-piece steps, at most :data:`CACHE_SIZE`
        entries: ``(dt, segment) -> (F, c, Q)`` with constant coefficients;
        in a burn, ``("coast", thrust row, segment, dt)`` before ignition
        and after burnout, and ``("burn", t0, t1, segment)`` per step time
        while the motor burns.

    Notes
    -----
    For one segment with load ``(M1, M2, 0, f1, f2, f3)``:
    ``F10, G10 = spinaxis.linear.discretise(body5, r0, load6, dt)``; the
    estimated dynamic states ``s`` (``p, q, psi, phi`` and optionally
    ``u``) take ``F[s, s] = F10[s, s]`` and, for the torque states,
    ``F[s, M] = G10[s, :2]``; torques, ``lam`` and biases are constant
    (identity rows).  The known force enters ``c = G10[s, 2:4] [f1, f2]``
    (``f3`` only through ``A``), and known torques (``torque_sigma = 0``)
    ``c += G10[s, :2] [M1, M2]``.  With ``torque_walk = w > 0`` the
    process noise is ``Q = integral_0^dt e^{A s} L L^T e^{A^T s} ds`` with
    ``L = w`` on the torque rows, by Van Loan's method
    (:func:`filterpy.common.van_loan_discretization`); otherwise ``Q = 0``.

    **In a burn** (docs/theory/burn.md) the linear model is time-varying.  A step is
    split at the thrust table's rows (:meth:`EstimationProblem.spans`), and
    each piece ``[a, b]`` is exact for the model frozen on it:
    ``spinaxis.linear.frozen(body5, burn, load, (a + b)/2)`` gives the
    inertias, mass, jet damping and the loads plus the thrust's force and
    misalignment torque at the midpoint, and ``discretise(body_t, r_ab,
    load_t, b - a, drag=drag_t)`` the transition, with ``r_ab`` the mean
    spin of the burn's spin solution over the piece
    (:meth:`~spinaxis.estimators.spin.SpinHistory.mean_rate`).  The
    misalignment torque is known: it enters ``c`` through ``G10[s, :2]``,
    and the torque states estimate the ``[loads]`` torque around it.  The
    axial torque changes only the spin, which the spin solution carries.
    """

    def __init__(self, problem: EstimationProblem) -> None:
        self.problem = problem
        self.names = problem.names
        n = problem.n
        self._n = n
        self._dyn = [i for i, name in enumerate(self.names) if name in _LINEAR_INDEX]
        self._dyn_lin = [_LINEAR_INDEX[self.names[i]] for i in self._dyn]
        self._torque = [self.names.index(m) for m in ("M1", "M2") if m in self.names]
        self._dyn_block = np.ix_(self._dyn, self._dyn)
        self._dyn_lin_block = np.ix_(self._dyn_lin, self._dyn_lin)
        self._torque_block = np.ix_(self._dyn, self._torque)
        self.cache: _LRU = _LRU()
        #: The forcing returned for steps without any (test with ``is``).
        self.zero_c = np.zeros(n)
        self.zero_c.setflags(write=False)
        self._zero_q = np.zeros((n, n))
        self._burn = problem.burn
        self._one_segment = len(problem.segments) == 1 and self._burn is None
        self._t_limit = problem.t_limit
        if self._burn is not None:
            self._last_row = len(np.asarray(self._burn.times)) - 1

    def _load(self, segment: int) -> tuple[float, ...]:
        load = self.problem.segments[segment][2]
        return (load[0], load[1], 0.0, load[3], load[4], load[5])

    def _plant(self, segment: int, a: float, b: float) -> tuple[tuple, float, tuple, tuple]:
        """``(body5, r, load6, drag)`` of the linear model on ``[a, b]``: the
        scenario's without a burn; in a burn, frozen at the midpoint with the
        mean spin (the spin at ``a`` when ``b = a``), and the known torque in
        ``load6`` (the thrust's, plus the ``[loads]`` torque when the torques
        are not states)."""
        p = self.problem
        load = self._load(segment)
        if self._burn is None:
            return p.body5, p.r0, load, None
        if self._torque:
            load = (0.0, 0.0, *load[2:])
        body_t, load_t, drag = linear.frozen(p.body5, self._burn, load, 0.5 * (a + b))
        spin = p.spin.mean_rate(a, b) if b > a else p.spin.rate(a)
        return body_t, spin, (load_t[0], load_t[1], 0.0, *load_t[3:]), drag

    def continuous(self, segment: int, t: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Continuous matrices of the estimated states on one segment.

        Parameters
        ----------
        segment : int
            Load segment index.
        t : float, optional
            In a burn, the instant the model is frozen at, s (default 0);
            ignored without a burn.

        Returns
        -------
        A : ndarray, shape (n, n)
            ``x' = A x + b`` on the estimated states (torque states as
            columns of the core's ``B``).
        b : ndarray, shape (n,)
            Constant forcing (known force, known misalignment torque, and
            known torques when they are not states).
        """
        t = 0.0 if t is None else float(t)
        body, r, load, drag = self._plant(segment, t, t)
        a10, b10 = linear.matrices(body, r, load, drag)
        return self._embed(a10, b10, load, np.zeros((self._n, self._n)), torque_known=self._burn is not None)

    def _embed(
        self,
        square: np.ndarray,
        inputs: np.ndarray,
        load: tuple[float, ...],
        base: np.ndarray,
        *,
        torque_known: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The estimated states' matrix and forcing from the core's pair ``(A, B)``
        or ``(F, G)``: the block of the dynamic states in ``base`` (zeros for
        ``A``, the identity for ``F``), the torque columns of ``B``/``G`` when
        the torques are states, and the forcing of the known force and of
        the load's torque when it is known (``torque_known``, or when the
        torques are not states)."""
        out = base
        out[self._dyn_block] = square[self._dyn_lin_block]
        u = linear.input_vector(load)
        forcing = np.zeros(self._n)
        forcing[self._dyn] = inputs[self._dyn_lin, 2:4] @ u[2:4]
        if self._torque:
            out[self._torque_block] = inputs[self._dyn_lin, 0:2]
        if torque_known or not self._torque:
            forcing[self._dyn] += inputs[self._dyn_lin, 0:2] @ u[0:2]
        return out, forcing

    def _transition(self, segment: int, a: float, b: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(F, c, Q)`` over ``[a, b]`` inside one segment (and one thrust row), read-only."""
        body, r, load, drag = self._plant(segment, a, b)
        dt = b - a
        f10, g10 = linear.discretise(body, r, load, dt, drag=drag)
        known = self._burn is not None
        f, c = self._embed(f10, g10, load, np.eye(self._n), torque_known=known)
        walk = self.problem.estimator.torque_walk
        if walk > 0.0 and self._torque:
            a10, b10 = linear.matrices(body, r, load, drag)
            a_n, _b = self._embed(a10, b10, load, np.zeros((self._n, self._n)), torque_known=known)
            noise = np.zeros((self._n, len(self._torque)))
            noise[self._torque, range(len(self._torque))] = walk
            _phi, q = van_loan_discretization(a_n, noise, dt)
            q = 0.5 * (q + q.T)
        else:
            q = self._zero_q
        if not c.any():
            c = self.zero_c
        for arr in (f, c, q):
            arr.setflags(write=False)
        return f, c, q

    def _single(self, dt: float, segment: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The cached transition of a constant-coefficient step of length ``dt``."""
        key = (_dt_key(dt), segment)
        hit = self.cache.lookup(key)
        if hit is not None:
            return hit
        return self.cache.put(key, self._transition(segment, 0.0, key[0]))

    def _frozen(self, a: float, b: float, segment: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The cached transition of a piece of a burn: per dt before ignition
        and after burnout (constant coefficients), per step time while the
        motor burns."""
        row = int(self._burn.segment_index(0.5 * (a + b)))
        if 0 <= row < self._last_row:
            key: tuple = ("burn", _dt_key(a), _dt_key(b), segment)
        else:
            key = ("coast", row, segment, _dt_key(b - a))
        hit = self.cache.lookup(key)
        if hit is not None:
            return hit
        return self.cache.put(key, self._transition(segment, a, b))

    def step(self, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Transition from ``t0`` to ``t1``.

        Parameters
        ----------
        t0, t1 : float
            Step start and end, s (``t1 > t0``).

        Returns
        -------
        F : ndarray, shape (n, n)
            State transition.
        c : ndarray, shape (n,)
            Known forcing over the step (force, known torques, the thrust's
            misalignment torque, and the jumps of the torque prior mean at
            segment boundaries); the read-only :attr:`zero_c` when there is
            none.
        Q : ndarray, shape (n, n)
            Process noise covariance accumulated over the step.

        Notes
        -----
        Pieces on successive segments (or thrust rows) compose as
        ``F = F2 F1``, ``c = F2 (c1 + J) + c2`` and ``Q = F2 Q1 F2^T + Q2``,
        where ``J`` adds the change of the prior torque mean to the torque
        states.  Single-piece steps are cached (read-only arrays).
        """
        problem = self.problem
        if self._burn is not None:
            parts = [(seg, self._frozen(a, b, seg)) for a, b, seg in problem.spans(t0, t1)]
            return self._chain(problem.segment_of(t0), parts)
        if self._one_segment and t1 <= self._t_limit:
            return self._single(t1 - t0, 0)
        pieces = problem.pieces(t0, t1)
        return self._chain(problem.segment_of(t0), [(seg, self._single(dt, seg)) for dt, seg in pieces])

    def _chain(self, prev: int, parts: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Compose the pieces ``(segment, (F, c, Q))`` of a step that starts on segment ``prev``."""
        if len(parts) == 1 and parts[0][0] == prev:
            return parts[0][1]
        problem = self.problem
        f_tot = np.eye(self._n)
        c_tot = np.zeros(self._n)
        q_tot = np.zeros((self._n, self._n))
        for seg, (f, c, q) in parts:
            if seg != prev and self._torque:
                c_tot[self._torque] += problem.torque_prior(seg) - problem.torque_prior(prev)
            f_tot = f @ f_tot
            c_tot = f @ c_tot + c
            q_tot = f @ q_tot @ f.T + q
            prev = seg
        return f_tot, c_tot, 0.5 * (q_tot + q_tot.T)


# ---------------------------------------------------------------------------
# Closed-form process model (ukf)
# ---------------------------------------------------------------------------


def closed_form_attitude(x4, torque, lam, body5, r0, dt):
    """Closed-form attitude block over ``dt``, for arrays of states.

    Parameters
    ----------
    x4 : array_like, shape (K, 4)
        ``p, q`` (rad/s), ``psi, phi`` (rad) at the step start.
    torque : array_like, shape (K, 2)
        ``M1, M2`` (N m), constant over the step.
    lam : float or array_like, shape (K,)
        Effective axial gyrostatic momentum, N m s.
    body5 : sequence of 5 float
        ``D1, D2, D3`` (kg m^2), ``lam`` (ignored, replaced by ``lam``),
        ``mass`` (kg).
    r0 : float
        Spin rate, rad/s.
    dt : float
        Step, s.

    Returns
    -------
    ndarray, shape (K, 4)
        ``p, q, psi, phi`` at the step end.

    Notes
    -----
    One call of :func:`spinaxis.analytic.propagate` (seed eqs. (3),
    (6)-(11)) vectorised over the K rows.  The attitude block does not
    depend on ``theta``, the velocity or the force, which are set to 0.
    """
    x4 = np.asarray(x4, dtype=float)
    torque = np.asarray(torque, dtype=float)
    zero = np.zeros(x4.shape[0])
    state = (x4[:, 0], x4[:, 1], r0, x4[:, 2], x4[:, 3], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    body = (body5[0], body5[1], body5[2], np.broadcast_to(np.asarray(lam, dtype=float), zero.shape), body5[4])
    load = (torque[:, 0], torque[:, 1], 0.0, 0.0, 0.0, 0.0)
    out = analytic.propagate(state, body, load, float(dt))
    return np.stack([np.broadcast_to(v, zero.shape) for v in (out.p, out.q, out.psi, out.phi)], axis=-1)


#: Chebyshev degrees tried for the lam table, in order.
_CHEB_DEGREES = (16, 32, 64, 128)
#: A table is accepted when its last quarter of Chebyshev coefficients is
#: below this, relative to each entry's largest (converged to round-off) ...
_CHEB_TOL = 1e-13
#: ... and keeps the coefficients above this relative size.
_CHEB_KEEP = 1e-15


def _block_scale(entry_scale: np.ndarray) -> np.ndarray:
    """Scale of each of the 24 entries of Phi for its round-off: the largest
    entry of the same output row and input group (state or torque columns).
    An entry that is small by cancellation (e.g. psi from phi near r0 dt = pi)
    carries the round-off of its row, not of its own size."""
    block = entry_scale.reshape(4, 6)
    out = np.empty((4, 6))
    out[:, :4] = block[:, :4].max(axis=1, keepdims=True)
    out[:, 4:] = block[:, 4:].max(axis=1, keepdims=True)
    return np.maximum(out.reshape(24), 1e-300)


class ClosedFormTransition:
    r"""Closed-form attitude transition ``Phi(lam; dt)``, tabulated in ``lam``.

    For a fixed ``lam`` the closed form maps ``(p, q, psi, phi, M1, M2)`` at
    the start of a step linearly to ``(p, q, psi, phi)`` at its end, so
    ``x_att[k+1] = Phi(lam; dt) [x_att[k]; M]`` with ``Phi`` of shape (4, 6).
    Its entries are entire functions of ``lam`` (they depend on it through
    ``a1, a2`` and even functions of ``Omega``, docs/theory/seed-model.md,
    eq. (eq-even-basis)).

    Parameters
    ----------
    body5 : sequence of 5 float
        ``D1, D2, D3`` (kg m^2), prior ``lam`` (N m s), ``mass`` (kg).
    r0 : float
        Spin rate, rad/s.
    lam_center : float
        Centre of the tabulated ``lam`` interval, N m s.
    lam_halfwidth : float
        Half width of the interval, N m s (0: ``lam`` is fixed and the
        table is the single matrix at ``lam_center``).
    mode : {"table", "direct"}, default "table"
        ``"table"`` interpolates ``Phi``; ``"direct"`` calls the closed form
        on the states at every step (:func:`closed_form_attitude`), the
        reference the table is tested against.

    Attributes
    ----------
    tables : OrderedDict
        ``dt -> (center, halfwidth, coefficients)``, coefficients of shape
        (degree, 24) (Chebyshev series of the 24 entries of ``Phi``).
    rebuilds : int
        Number of tables rebuilt because a sigma point left the interval.

    Notes
    -----
    A table is built by one call of :func:`spinaxis.analytic.propagate` on
    the 6 unit vectors at the Chebyshev nodes ``lam_j = c + h cos(pi (j +
    1/2) / N)``; the coefficients follow from the discrete cosine
    transform, and the degree is raised (16 to 128) until the last quarter
    of the coefficients of every entry is below 1e-13 of the largest entry
    of its row and column group (the series has converged to round-off);
    terms below 1e-15 of it are dropped.  Evaluating the series is one
    product of ``T_k(x) = cos(k arccos x)`` with the coefficients, instead of
    the closed form's divided differences at every step.
    """

    def __init__(self, body5, r0, lam_center, lam_halfwidth, mode="table") -> None:
        if mode not in ("table", "direct"):
            raise ModelError(f"mode: must be 'table' or 'direct', got {mode!r}")
        self.body5 = tuple(float(v) for v in body5)
        self.r0 = float(r0)
        self.center = float(lam_center)
        self.halfwidth = float(lam_halfwidth)
        self.mode = mode
        self.tables: _LRU = _LRU()
        self.rebuilds = 0
        self._basis = np.eye(6)

    def _phi_at(self, lam: np.ndarray, dt: float) -> np.ndarray:
        """Closed-form Phi at each lam, shape (len(lam), 4, 6): one call."""
        k = lam.size
        basis = np.tile(self._basis, (k, 1))  # (6k, 6), rows: lam-major
        lams = np.repeat(lam, 6)
        out = closed_form_attitude(basis[:, :4], basis[:, 4:], lams, self.body5, self.r0, dt)
        return out.reshape(k, 6, 4).transpose(0, 2, 1)

    def _build(self, dt: float, center: float, halfwidth: float):
        if halfwidth == 0.0:
            phi = self._phi_at(np.array([center]), dt)[0]
            return (center, 0.0, phi.reshape(1, 24))
        for degree in _CHEB_DEGREES:
            j = np.arange(degree)
            nodes = np.cos(np.pi * (j + 0.5) / degree)
            values = self._phi_at(center + halfwidth * nodes, dt).reshape(degree, 24)
            kernel = np.cos(np.pi * np.outer(j, j + 0.5) / degree)  # (k, j)
            coeffs = (2.0 / degree) * kernel @ values
            coeffs[0] *= 0.5
            rel = np.abs(coeffs) / _block_scale(np.max(np.abs(coeffs), axis=0))
            if np.max(rel[-(degree // 4) :]) < _CHEB_TOL:
                # Converged to round-off well before the top: keep the terms
                # above the round-off plateau only (fewer terms to evaluate).
                keep = int(np.max(np.flatnonzero(np.max(rel, axis=1) > _CHEB_KEEP))) + 1
                return (center, halfwidth, coeffs[: max(keep, 2)].copy())
        raise ModelError(
            f"closed-form transition: no Chebyshev table in lam for dt = {dt} s on "
            f"[{center - halfwidth}, {center + halfwidth}] N m s; use mode='direct'"
        )

    def matrices(self, lam, dt) -> np.ndarray:
        """``Phi(lam; dt)`` for each ``lam``.

        Parameters
        ----------
        lam : float or array_like, shape (K,)
            Effective axial momentum, N m s.
        dt : float
            Step, s.

        Returns
        -------
        ndarray, shape (K, 4, 6)
            Rows ``p, q, psi, phi`` at the step end; columns ``p, q, psi,
            phi, M1, M2`` at its start.
        """
        lam = np.atleast_1d(np.asarray(lam, dtype=float))
        if self.mode == "direct":
            return self._phi_at(lam, dt)
        key = _dt_key(dt)
        table = self.tables.lookup(key)
        if table is None:
            table = self.tables.put(key, self._build(key, self.center, self.halfwidth))
        center, halfwidth, coeffs = table
        if halfwidth == 0.0:
            return np.broadcast_to(coeffs.reshape(4, 6), (lam.size, 4, 6))
        x = (lam - center) / halfwidth
        if np.abs(x).max() > 1.0:
            mid = float(np.mean(lam))
            half = max(halfwidth, 1.5 * float(np.max(np.abs(lam - mid))))
            self.rebuilds += 1
            table = self.tables.put(key, self._build(key, mid, half))
            center, halfwidth, coeffs = table
            x = (lam - center) / halfwidth
        # T_k(x) = cos(k arccos x) for all terms at once, then one product.
        terms = np.cos(np.outer(np.arccos(x), np.arange(coeffs.shape[0])))
        return (terms @ coeffs).reshape(lam.size, 4, 6)

    def propagate(self, x4, torque, lam, dt) -> np.ndarray:
        """Propagate attitude blocks over ``dt``.

        Parameters
        ----------
        x4 : ndarray, shape (K, 4)
            ``p, q, psi, phi`` at the step start.
        torque : ndarray, shape (K, 2)
            ``M1, M2``, N m.
        lam : float or ndarray, shape (K,)
            N m s.
        dt : float
            s.

        Returns
        -------
        ndarray, shape (K, 4)
        """
        if self.mode == "direct":
            return closed_form_attitude(x4, torque, lam, self.body5, self.r0, dt)
        lam = np.asarray(lam, dtype=float)
        if lam.shape != (x4.shape[0],):
            lam = np.broadcast_to(lam, (x4.shape[0],))
        phi = self.matrices(lam, dt)
        start = np.concatenate((x4, torque), axis=1)[:, :, None]
        return (phi @ start)[:, :, 0]


# ---------------------------------------------------------------------------
# The ukf's process in a burn: the burn's closed form, frozen where too short
# ---------------------------------------------------------------------------

#: A piece of a burn whose phase ``(b - a) min(|r|, Omega)`` is below this
#: (rad) is propagated by the linear model frozen on it instead of the burn's
#: closed form.  On so short a piece the closed form's adiabatic series (which
#: differentiates its Chebyshev interpolants, dividing by ``h |mu|`` each time)
#: loses digits to round-off (measured on the default burn against the truth
#: model: 1e-5 of the step's motion at 0.16 rad, 2e-4 at 0.04 rad, worse below),
#: while freezing the coefficients costs only ``O(dt^2)`` there: 4e-6 at 0.04 rad.
SHORT_PHASE = 0.06


class BurningTransition:
    r"""The attitude block over a piece of a burn, for arrays of sigma points.

    Parameters
    ----------
    problem : EstimationProblem
        Body at ignition, spin, burn and load schedule.

    Attributes
    ----------
    frozen_pieces : int
        Pieces propagated by the frozen linear model (shorter than
        :data:`SHORT_PHASE`).
    truth_pieces : int
        Pieces propagated by the truth model because the closed form left
        its domain there (``estimator.outside_domain = "truth"``).

    Notes
    -----
    The closed form of the burn, :func:`spinaxis.analytic.final_state` with
    ``burn=`` (docs/theory/burn.md, "The adiabatic closed form"), on all
    points at once: ``lam``
    and the torques ``M1, M2`` as arrays in the body and the load, the
    nozzle distance in the burn's fields (``le0`` and ``le_bo`` shifted
    together), the spin at the piece's start from the known spin.  The
    attitude block does not depend on ``theta``, the velocity or the
    position, which start at 0.  A piece shorter than :data:`SHORT_PHASE`
    is propagated point by point by the exact discretisation of the linear
    model frozen at its midpoint (:func:`spinaxis.linear.frozen`,
    :func:`spinaxis.linear.discretise`, the mean spin): the fallback on a
    piece too short for the adiabatic series (see :data:`SHORT_PHASE`).

    Each closed-form piece goes through the closed forms' rule
    (:func:`spinaxis.guard.closed_form`), with a flag of the rates or the
    attitude (the endpoint bound of the small-angle terms, or the truncation,
    above :data:`spinaxis.validity.THRESHOLD`) counted as leaving the
    domain too (the block carries no velocity).  Where the rule refuses,
    ``estimator.outside_domain`` decides: ``"refuse"`` raises the
    :class:`~spinaxis.errors.ModelError`, ``"truth"`` propagates the piece's
    points with the truth model (:func:`spinaxis.truth.propagate_schedule`)
    and warns once with a :class:`~spinaxis.errors.ValidityWarning`.
    """

    def __init__(self, problem: EstimationProblem) -> None:
        self.problem = problem
        self.frozen_pieces = 0
        self.truth_pieces = 0

    def _burn(self, shift):
        burn = self.problem.burn
        if shift is None:
            return burn
        return dataclasses.replace(burn, le0=burn.le0 + shift, le_bo=burn.le_bo + shift)

    def short(self, a: float, b: float) -> bool:
        """Whether the piece ``[a, b]`` is too short for the closed form (:data:`SHORT_PHASE`).

        Parameters
        ----------
        a, b : float
            Piece start and end, s.

        Returns
        -------
        bool
        """
        p = self.problem
        body_t, _load, _drag = linear.frozen(p.body5, p.burn, (0.0,) * 6, 0.5 * (a + b))
        r = p.spin.rate(a)
        a1, a2 = linear.nutation_coefficients(body_t, r)
        return (b - a) * min(abs(r), math.sqrt(abs(a1 * a2))) < SHORT_PHASE

    def propagate(self, x4, torque, lam, shift, a, b, load) -> np.ndarray:
        """``p, q, psi, phi`` at ``b`` from their values at ``a``.

        Parameters
        ----------
        x4 : ndarray, shape (K, 4)
            ``p, q`` (rad/s), ``psi, phi`` (rad) at ``a``.
        torque : ndarray, shape (K, 2)
            ``M1, M2`` of the loads, N m (the thrust's torque is added).
        lam : float or ndarray, shape (K,)
            N m s.
        shift : ndarray, shape (K,), or None
            Change of the nozzle distance from the scenario's, m.
        a, b : float
            The piece, s, inside one load segment and one thrust row.
        load : sequence of 6 float
            The segment's loads (``M3``, forces; N m, N).

        Returns
        -------
        ndarray, shape (K, 4)
        """
        if self.short(a, b):
            self.frozen_pieces += 1
            return self._frozen(x4, torque, lam, shift, a, b, load)
        p = self.problem
        k = x4.shape[0]
        lam = np.broadcast_to(np.asarray(lam, dtype=float), (k,))
        state = (x4[:, 0], x4[:, 1], p.spin.rate(a), x4[:, 2], x4[:, 3], *(0.0,) * 7)
        body = (p.body5[0], p.body5[1], p.body5[2], lam, p.body5[4])
        loads = (torque[:, 0], torque[:, 1], load[2], load[3], load[4], load[5])
        report: dict[str, Any] = {}
        end = analytic.final_state(
            state, body, [(a, b, loads)], burn=self._burn(shift), positions=False, check=False, report=report
        )
        try:
            guard.closed_form(
                end,
                truncation=report["truncation"],
                start=state,
                body=body,
                duration=b - a,
                flag="raise",
                quantities=("rates", "attitude"),
            )
        except ModelError as exc:
            if p.estimator.outside_domain != "truth":
                raise ModelError(
                    f'{exc} (the ukf\'s process model on [{a:g}, {b:g}] s; estimator.outside_domain = "truth" '
                    "falls back to the truth model there)"
                ) from None
            if self.truth_pieces == 0:
                warnings.warn(
                    ValidityWarning(
                        f"the ukf's closed form leaves its domain on [{a:g}, {b:g}] s ({exc}); "
                        "its sigma points are propagated by the truth model there (estimator.outside_domain)",
                        ("series",),
                    ),
                    stacklevel=2,
                )
            self.truth_pieces += 1
            return self._truth(x4, torque, lam, shift, a, b, load)
        return np.stack([np.broadcast_to(v, (k,)) for v in (end.p, end.q, end.psi, end.phi)], axis=-1)

    def _truth(self, x4, torque, lam, shift, a, b, load) -> np.ndarray:
        """The fallback outside the closed form's domain: the truth model, point by point."""
        from spinaxis import truth

        p = self.problem
        k = x4.shape[0]
        lam = np.broadcast_to(np.asarray(lam, dtype=float), (k,))
        out = np.empty((k, 4))
        for i in range(k):
            burn = self._burn(None if shift is None else float(shift[i]))
            body = (*p.body5[:3], float(lam[i]), p.body5[4])
            state = (x4[i, 0], x4[i, 1], p.spin.rate(a), x4[i, 2], x4[i, 3], *(0.0,) * 7)
            loads = (float(torque[i, 0]), float(torque[i, 1]), *load[2:])
            end = truth.propagate_schedule(state, body, [(a, b, loads)], np.array([a, b]), burn=burn).stack()[-1]
            out[i] = end[[0, 1, 3, 4]]
        return out

    def _frozen(self, x4, torque, lam, shift, a, b, load) -> np.ndarray:
        """The short-piece fallback: the frozen linear model's exact transition, point by point."""
        p = self.problem
        k = x4.shape[0]
        lam = np.broadcast_to(np.asarray(lam, dtype=float), (k,))
        r = p.spin.mean_rate(a, b)
        out = np.empty((k, 4))
        for i in range(k):
            burn = self._burn(None if shift is None else float(shift[i]))
            body = (*p.body5[:3], float(lam[i]), p.body5[4])
            known = (float(torque[i, 0]), float(torque[i, 1]), *load[2:])
            body_t, load_t, drag = linear.frozen(body, burn, known, 0.5 * (a + b))
            load_t = (load_t[0], load_t[1], 0.0, *load_t[3:])
            f10, g10 = linear.discretise(body_t, r, load_t, b - a, drag=drag)
            out[i] = f10[:4, :4] @ x4[i] + g10[:4] @ linear.input_vector(load_t)
        return out
