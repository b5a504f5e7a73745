r"""The closed-form predictors of the design problem, as CasADi functions.

The predictor is the closed form of :mod:`spinaxis.analytic` evaluated
symbolically through :mod:`spinaxis.backend`; no numerical integration
happens inside the problem:

* **segments** mode: one CasADi function per distinct constant-load piece,
  ``x_next = seg(x, M1, M2)`` (:func:`segment_map`: the closed form with
  numeric duration, symbolic state and torques), chained over the control
  segments overlaid on the disturbance breakpoints (:func:`control_pieces`;
  segments chain exactly, docs/theory/optimiser.md, "The predictor").  For numeric
  segment times the final state is exactly affine in the torques, so
  :func:`condensed_map` evaluates the chain and its Jacobian once:
  ``x_T = c + J u``.  :func:`segment_predictor` is the chain itself.
* **a burn or an axial torque** (the coefficients change in time): the burn
  predictor of :mod:`spinaxis.burn` is exactly affine in the transverse
  torques for a given spin history, so :func:`condensed_map` takes its
  affine map (:func:`spinaxis.burn.affine_map`, one vectorised call over
  every control piece), to the case's own time (:func:`case_pieces`: cut
  before ``duration``, or extended after it with zero control), and
  :func:`segment_predictor` the same closed form with symbolic torques.
* **pulses** mode: ``K`` pulses per axis of fixed magnitude ``max_torque``
  and free on/off times (:func:`pulse_predictor`).  The closed form takes
  symbolic segment durations (with ``t_max``,
  :func:`free_time_segment_map`); the pulses are combined by superposition,
  which is exact because the final state is affine in the torque history
  for a fixed force history.

The per-piece functions are cached (one CasADi function per distinct piece).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from spinaxis import analytic
from spinaxis import burn as adiabatic
from spinaxis.controllers.design.settings import AXES
from spinaxis.model import Piece, overlay_pieces

from .problem import Case, DesignProblem

__all__ = [
    "control_pieces",
    "case_pieces",
    "segment_map",
    "segment_jacobian_map",
    "condensed_map",
    "free_time_segment_map",
    "segment_predictor",
    "downstream_maps",
    "pulse_predictor",
    "affine_map",
]


def control_pieces(problem) -> list[Piece]:
    """Constant-load pieces of the control segments overlaid on the disturbance.

    Parameters
    ----------
    problem : DesignProblem
        Its ``disturbance`` and control segment ``edges`` (s) are used.

    Returns
    -------
    list of spinaxis.model.Piece
        :func:`spinaxis.model.overlay_pieces`: ``load`` is the disturbance
        load on the piece and ``control`` the index of the control segment
        that contains it.
    """
    edges = problem.edges
    return overlay_pieces(problem.disturbance, zip(edges[:-1], edges[1:]))


def _lift_state(x, r0):
    """Symbolic state components, with the spin rate kept a number (it sets the closed form's nodes)."""
    return tuple(r0 if i == 2 else x[i] for i in range(12))


@functools.lru_cache(maxsize=256)
def segment_map(body5: tuple, r0: float, duration: float, load6: tuple) -> ca.Function:
    """Closed-form map of one constant-load piece, as a CasADi function.

    Parameters
    ----------
    body5 : tuple of 5 float
        ``(D1, D2, D3, lam, mass)``.
    r0 : float
        Spin rate, rad/s.
    duration : float
        Piece length, s.
    load6 : tuple of 6 float
        Disturbance load on the piece, N m and N.

    Returns
    -------
    casadi.Function
        ``seg(x[12], m[2]) -> x_next[12]``: :func:`spinaxis.analytic.propagate`
        over ``duration`` with the load ``load6 + (m1, m2, 0, 0, 0, 0)``.
    """
    x = ca.SX.sym("x", 12)
    m = ca.SX.sym("m", 2)
    load = (load6[0] + m[0], load6[1] + m[1], 0.0, load6[3], load6[4], load6[5])
    out = analytic.propagate(_lift_state(x, r0), body5, load, duration)
    return ca.Function("seg", [x, m], [ca.vertcat(*out)], ["x", "m"], ["x_next"])


@functools.lru_cache(maxsize=256)
def segment_jacobian_map(body5: tuple, r0: float, duration: float, load6: tuple) -> ca.Function:
    """:func:`segment_map` with its Jacobians, for the numeric condensing.

    Parameters
    ----------
    body5, r0, duration, load6
        As for :func:`segment_map`.

    Returns
    -------
    casadi.Function
        ``(x[12], m[2]) -> (x_next[12], d x_next / d x [12x12], d x_next / d m [12x2])``.
    """
    seg = segment_map(body5, r0, duration, load6)
    x = ca.SX.sym("x", 12)
    m = ca.SX.sym("m", 2)
    out = seg(x, m)
    return ca.Function("seg_jac", [x, m], [out, ca.jacobian(out, x), ca.jacobian(out, m)])


def condensed_map(problem: DesignProblem, case: Case) -> tuple[np.ndarray, np.ndarray]:
    """Exact affine map ``x_T = c + J u`` of the segments predictor (cached).

    Parameters
    ----------
    problem : DesignProblem
    case : Case
        One of ``problem.cases``: its body, its motor and its time.

    Returns
    -------
    c : ndarray, shape (12,)
        Final state without control (read-only), at the case's time.
    J : ndarray, shape (12, segments * len(axes))
        Sensitivity to the torque of axis ``j`` on segment ``k`` (column
        ``k * len(axes) + j``), per N m (read-only).

    Notes
    -----
    Constant mass and spin: :func:`_condensed_map`, the per-piece closed
    form linearised in one mapped CasADi call and condensed backwards.  A
    burn or an axial torque: :func:`_burning_condensed_map`, the burn
    predictor's own affine map (:func:`spinaxis.burn.affine_map`, one
    vectorised call).
    """
    body5 = tuple(float(v) for v in case.body)
    key = (tuple(problem.state0), problem.disturbance, problem.segments, problem.duration, problem.axis_index)
    if case.motor is None and not problem.axial_torque:
        return _condensed_cached(body5, *key)
    return _burning_condensed_cached(body5, case.motor, case.time, *key)


def _read_only(c: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c.setflags(write=False)
    J.setflags(write=False)
    return c, J


@functools.lru_cache(maxsize=128)
def _condensed_cached(body5, state0, disturbance, segments, duration, axis_index):
    probe = _CondensingInputs(state0, disturbance, segments, duration, axis_index)
    return _read_only(*_condensed_map(probe, body5))


@functools.lru_cache(maxsize=128)
def _burning_condensed_cached(body5, motor, time, state0, disturbance, segments, duration, axis_index):
    probe = _CondensingInputs(state0, disturbance, segments, duration, axis_index)
    return _read_only(*_burning_condensed_map(probe, body5, motor, time))


@dataclass(frozen=True)
class _CondensingInputs:
    """The fields of :class:`DesignProblem` that :func:`_condensed_map` reads."""

    state0: tuple
    disturbance: tuple
    segments: int
    duration: float
    axis_index: tuple

    @property
    def r0(self) -> float:
        return float(self.state0[2])

    @property
    def axes(self) -> tuple:
        return tuple(AXES[i] for i in self.axis_index)

    @property
    def edges(self) -> np.ndarray:
        return np.linspace(0.0, self.duration, self.segments + 1)


def _condensed_map(problem: DesignProblem, body5: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Exact affine map ``x_T = c + J u`` of the segments predictor, numerically.

    The closed form of each piece (:func:`segment_map`) is evaluated with
    its Jacobians along the uncontrolled trajectory and the pieces are
    condensed backwards, ``J_k = (prod_{i > k} Phi_i) Gamma_k``.  Because
    the final state is affine in the state (``theta`` does not depend on
    the torques) and in the torques for fixed segment times, this equals
    :func:`affine_map` of :func:`segment_predictor` to round-off, without
    building the chain symbolically.

    Parameters
    ----------
    problem : DesignProblem
    body5 : sequence of 5 float

    Returns
    -------
    c : ndarray, shape (12,)
        Final state without control.
    J : ndarray, shape (12, segments * len(axes))
        Sensitivity to the torque of axis ``j`` on segment ``k`` (column
        ``k * len(axes) + j``), per N m.
    """
    body5 = tuple(float(v) for v in body5)
    na = len(problem.axes)
    pieces = control_pieces(problem)
    # The piece maps depend on the state only through theta = theta0 + r0 t
    # (they are affine in the other components, and theta does not respond
    # to torques), so every piece is linearised at (0, ..., theta, ..., 0)
    # in one mapped call per distinct (duration, load).
    groups: dict[tuple, list[int]] = {}
    for i, (t0, t1, load, _) in enumerate(pieces):
        groups.setdefault((round(t1 - t0, 12), load), []).append(i)
    phis: list[Any] = [None] * len(pieces)
    gammas: list[Any] = [None] * len(pieces)
    for (_, load), members in groups.items():
        t0, t1 = pieces[members[0]][0], pieces[members[0]][1]
        fun = segment_jacobian_map(body5, problem.r0, t1 - t0, load).map(len(members))
        states = np.zeros((12, len(members)))
        states[2] = problem.r0
        states[5] = [problem.state0[5] + problem.r0 * pieces[i][0] for i in members]
        _, phi, gamma = fun(states, np.zeros((2, len(members))))
        phi, gamma = np.array(phi), np.array(gamma)
        for col, i in enumerate(members):
            phis[i] = phi[:, 12 * col : 12 * col + 12]
            gammas[i] = gamma[:, 2 * col : 2 * col + 2][:, list(problem.axis_index)]
    J = np.zeros((12, problem.segments * na))
    P = np.eye(12)
    for i in reversed(range(len(pieces))):
        k = pieces[i][3]
        J[:, k * na : (k + 1) * na] += P @ gammas[i]
        P = P @ phis[i]
    c = np.array(analytic.final_state(problem.state0, body5, list(problem.disturbance)), dtype=float)
    return c, J


def case_pieces(problem, time: float) -> list[Piece]:
    """:func:`control_pieces` of a case whose time may differ from ``duration``.

    Parameters
    ----------
    problem : DesignProblem
        Its ``disturbance`` and control segment ``edges`` (s).
    time : float
        The case's time, s: the pieces stop there, or go on after
        ``duration`` with the last disturbance load and no control
        (``control`` None).

    Returns
    -------
    list of spinaxis.model.Piece
    """
    edges = problem.edges
    end = None if time == problem.duration else time
    return overlay_pieces(problem.disturbance, zip(edges[:-1], edges[1:]), end=end)


def _burning_condensed_map(problem, body5, motor, time: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact affine map ``x_T = c + J u`` of a burning (or spinning-up) case.

    The burn predictor is linear in the transverse loads for a given spin
    history (:func:`spinaxis.burn.affine_map`), so one vectorised call with
    a slot per control piece and axis gives the final state at ``time`` and
    its Jacobian; the columns of the pieces of one control segment add up.

    Parameters
    ----------
    problem : DesignProblem or _CondensingInputs
    body5 : tuple of 5 float
        ``(D1, D2, D3, lam, mass)`` at ignition.
    motor : spinaxis.propulsion.Propulsion or None
        The case's motor (None: an axial torque on a body that does not burn).
    time : float
        The case's time, s.

    Returns
    -------
    c : ndarray, shape (12,)
    J : ndarray, shape (12, segments * len(axes))
    """
    na = len(problem.axis_index)
    pieces = case_pieces(problem, time)
    schedule = [(piece.t_start, piece.t_end, piece.load) for piece in pieces]
    slots, columns, values = [], [], []
    for j, piece in enumerate(pieces):
        if piece.control is None:
            continue
        for a, index in enumerate(problem.axis_index):
            slots.append(("load", j, index))
            columns.append(piece.control * na + a)
            values.append(piece.load[index])
    burn = None if motor is None else motor.kernel(body5)
    # The slots replace the disturbance torque of their piece: add it back.
    base, jac = adiabatic.affine_map(problem.state0, body5, schedule, slots, burn=burn)
    J = np.zeros((12, problem.segments * na))
    np.add.at(J.T, np.array(columns, dtype=int), jac.T)
    return base + jac @ np.array(values, dtype=float), J


@functools.lru_cache(maxsize=64)
def free_time_segment_map(body5: tuple, r0: float, load6: tuple, t_max: float) -> ca.Function:
    """Closed-form map of a constant-load piece of symbolic duration.

    Parameters
    ----------
    body5 : tuple of 5 float
        ``(D1, D2, D3, lam, mass)``.
    r0 : float
        Spin rate, rad/s.
    load6 : tuple of 6 float
        Disturbance load, N m and N.
    t_max : float
        Upper bound of the duration, s (the closed form's symbolic-time
        evaluation is exact for ``|tau| <= t_max``).

    Returns
    -------
    casadi.Function
        ``seg(x[12], m[2], tau) -> x_next[12]``.
    """
    x = ca.SX.sym("x", 12)
    m = ca.SX.sym("m", 2)
    tau = ca.SX.sym("tau")
    load = (load6[0] + m[0], load6[1] + m[1], 0.0, load6[3], load6[4], load6[5])
    out = analytic.propagate(_lift_state(x, r0), body5, load, tau, t_max=t_max)
    return ca.Function("seg_t", [x, m, tau], [ca.vertcat(*out)], ["x", "m", "tau"], ["x_next"])


def _torque_pair(problem: DesignProblem, values) -> ca.MX:
    """(M1, M2) from the torques of the controlled axes (0 on an axis without a torquer)."""
    pair = [ca.MX(0.0), ca.MX(0.0)]
    for j, index in enumerate(problem.axis_index):
        pair[index] = values[j]
    return ca.vertcat(*pair)


def segment_predictor(problem: DesignProblem, case: Case) -> ca.Function:
    """Final state as a function of the segment torques (segments mode).

    Parameters
    ----------
    problem : DesignProblem
    case : Case
        One of ``problem.cases``.

    Returns
    -------
    casadi.Function
        ``final_state(u) -> x_T[12]`` with ``u`` of length
        ``segments * len(axes)``: torque of axis ``j`` on segment ``k`` at
        ``u[k * len(axes) + j]``, N m.  Constant mass and spin: the closed
        form chained over :func:`control_pieces` (CasADi MX graph of
        :func:`segment_map` calls).  A burn or an axial torque:
        :func:`spinaxis.analytic.final_state` with the symbolic torques, to
        the case's time (the burn predictor is exactly affine in them).
    """
    body5 = tuple(float(v) for v in case.body)
    na = len(problem.axes)
    u = ca.MX.sym("u", problem.segments * na)
    if case.motor is not None or problem.axial_torque:
        schedule = []
        for t0, t1, load, k in case_pieces(problem, case.time):
            pair = [0.0, 0.0] if k is None else _torque_pair(problem, [u[k * na + j] for j in range(na)])
            schedule.append((t0, t1, (load[0] + pair[0], load[1] + pair[1], *load[2:])))
        final = analytic.final_state(problem.state0, body5, schedule, burn=case.burn())
        return ca.Function("final_state", [u], [ca.vertcat(*final)], ["u"], ["x_T"])
    x = ca.MX(ca.DM(problem.state0))
    for t0, t1, load, k in control_pieces(problem):
        seg = segment_map(body5, problem.r0, t1 - t0, load)
        x = seg(x, _torque_pair(problem, [u[k * na + j] for j in range(na)]))
    return ca.Function("final_state", [u], [x], ["u"], ["x_T"])


def downstream_maps(body5: tuple, state0: tuple, disturbance: tuple) -> list[np.ndarray]:
    """``Psi_j = d x_T / d x(b_j)`` for every disturbance segment ``j = [a_j, b_j]``.

    Parameters
    ----------
    body5 : tuple of 5 float
    state0 : tuple of 12 float
        Initial state (its spin rate and ``theta0``).
    disturbance : tuple of (t_start, t_end, load6)

    Returns
    -------
    list of ndarray, shape (12, 12)
        The exact Jacobian of the closed form chained over the segments
        after ``j`` (the identity for the last): a state deviation at
        ``b_j`` (with no ``theta`` part) reaches the end as ``Psi_j dx``.
    """
    r0, theta0 = state0[2], state0[5]
    psis = []
    P = np.eye(12)
    for a, b, load in reversed(disturbance):
        psis.append(P.copy())
        state = np.zeros(12)
        state[2], state[5] = r0, theta0 + r0 * a
        _, phi, _ = segment_jacobian_map(body5, r0, float(b - a), tuple(load))(state, np.zeros(2))
        P = P @ np.array(phi)
    psis.reverse()
    return psis


@functools.lru_cache(maxsize=64)
def _step_response(body5: tuple, state0: tuple, disturbance: tuple, index: int) -> ca.Function:
    """Final-state response to a unit torque on kernel axis ``index`` switched on at ``t`` until the end."""
    r0, theta0 = state0[2], state0[5]
    t = ca.SX.sym("t")
    several = len(disturbance) > 1
    total = ca.SX.zeros(12)
    psis = downstream_maps(body5, state0, disturbance)
    for (a, b, load), psi in zip(disturbance, psis):
        tau = ca.fmin(ca.fmax(t, a), b) if several else t
        seg = free_time_segment_map(body5, r0, tuple(load), float(b - a))
        state = ca.SX.zeros(12)
        state[2] = r0
        state[5] = theta0 + r0 * tau
        torque = ca.DM.zeros(2)
        torque[index] = 1.0
        # Calling the cached SX function on SX arguments inlines it, and the
        # zero initial deviations simplify away.
        response = seg(state, torque, b - tau) - seg(state, ca.DM.zeros(2), b - tau)
        total = total + ca.mtimes(ca.DM(psi), response)
    return ca.Function("step_response", [t], [total], ["t_on"], ["dx_T"])


def pulse_predictor(problem: DesignProblem, case: Case, signs: Sequence[Sequence[float]]) -> ca.Function:
    r"""Final state as a function of the pulse switching times (pulse mode).

    Parameters
    ----------
    problem : DesignProblem
        Constant mass and spin (:func:`~spinaxis.controllers.design.problem.design_problem`
        refuses pulse mode with a burn or an axial torque).
    case : Case
        One of ``problem.cases``: its body.
    signs : sequence of sequences of float
        ``signs[j][k]`` is +1 or -1: the sign of pulse ``k`` on axis
        ``problem.axes[j]``; its torque is ``signs[j][k] * max_torque[j]``.

    Returns
    -------
    casadi.Function
        ``final_state(w) -> x_T[12]`` with ``w[j * 2K + 2k]`` and
        ``w[j * 2K + 2k + 1]`` the on and off times (s) of pulse ``k`` on
        axis ``j``.

    Notes
    -----
    For a fixed force history the closed-form final state is affine in
    the torque history, so with ``S_j(t)`` the final-state response to a
    unit torque on axis ``j`` switched on at ``t`` and held to the end
    (the closed form with the symbolic duration ``T - t`` and the symbolic
    spin phase ``theta0 + r0 t``; docs/theory/optimiser.md, "The predictor"),

    .. math::

        x_T = x_T^{free} + \sum_{j,k} \sigma_{jk} M_j
              \left[S_j(t^{on}_{jk}) - S_j(t^{off}_{jk})\right].

    With several disturbance segments ``S_j`` runs the switched-on torque
    through each of them (times clipped to the segment) and carries the
    deviation to the end with the exact downstream Jacobian.
    """
    body5 = tuple(float(v) for v in case.body)
    K = problem.pulses
    na = len(problem.axes)
    w = ca.MX.sym("w", na * 2 * K)
    free = np.array(analytic.final_state(problem.state0, body5, list(problem.disturbance)), dtype=float)
    total = ca.MX(ca.DM(free))
    for j in range(na):
        step = _step_response(body5, tuple(problem.state0), tuple(problem.disturbance), problem.axis_index[j])
        for k in range(K):
            amplitude = float(signs[j][k]) * problem.max_torque[j]
            total = total + amplitude * (step(w[j * 2 * K + 2 * k]) - step(w[j * 2 * K + 2 * k + 1]))
    return ca.Function("final_state", [w], [total], ["w"], ["x_T"])


def affine_map(function: ca.Function) -> tuple[np.ndarray, np.ndarray]:
    """Value and Jacobian at zero of a predictor that is affine in its input.

    Parameters
    ----------
    function : casadi.Function
        ``f(u) -> x_T`` (e.g. :func:`segment_predictor`).

    Returns
    -------
    c : ndarray, shape (12,)
        ``f(0)``.
    J : ndarray, shape (12, n)
        ``df/du``, so that ``f(u) = c + J u`` exactly for the segments
        predictor (numeric segment times).
    """
    u = ca.MX.sym("u", function.size1_in(0))
    jac = ca.Function("affine", [u], [function(u), ca.jacobian(function(u), u)])
    c, J = jac(np.zeros(function.size1_in(0)))
    return np.array(c, dtype=float).ravel(), np.array(J, dtype=float)
