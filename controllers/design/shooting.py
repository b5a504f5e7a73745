"""The baseline: the same design problem by multiple shooting with a CasADi integrator.

This is how a CasADi user would transcribe the problem without closed forms:
the linearised equations of motion (docs/theory/linear.md,
eq. (eq-linear-model); :func:`spinaxis.linear.matrices`) integrated by
``casadi.integrator`` (CVODES by default) over every constant-load piece,
with the states at the piece boundaries as decision variables and
continuity constraints between them.  Cost, bounds, slacks, impulse budget
and the terminal tolerance rows are those of the closed-form transcription
(:func:`spinaxis.controllers.design.transcription.segments_objective`,
:func:`~spinaxis.controllers.design.transcription.add_terminal_and_budget`), so the two
reach the same optimum; it serves the tests and the benchmark, and is not a
mock.

The 10 linear states live in the frame turning with ``theta``; the terminal
inertial transverse velocity is ``v1 + i v2 = e^{i theta_T} u``, with the
numeric ``theta_T = theta0 + r0 T``.  The force enters the state matrix,
``A(f) = A0 + f1 A1 + f2 A2 + f3 A3`` (affine in ``f``), and each piece is
integrated on ``[0, 1]`` with its duration as a parameter, so one integrator
serves every piece.

A burn (or an axial torque) makes the linearised model time-varying
(docs/theory/burn.md): at every instant its matrices are those of
:func:`spinaxis.linear.matrices` for the body, the loads plus the thrust,
the jet damping (``drag``) and the spin at that instant
(:func:`spinaxis.linear.frozen`).  :func:`burning_integrator` integrates
exactly that: the burn's quantities are the polynomials in time of
:meth:`spinaxis.propulsion.Burn.state` on one thrust-table segment (its
coefficients are parameters, so one integrator serves every piece; the
pieces are cut at the table's rows), and the spin ``r`` and the turning
angle ``theta`` are integrated alongside, ``d(D3 r)/dt = M3 - mdot re2 r``
and ``theta' = r``.  The spin does not depend on the transverse states or
torques, so its values at the nodes and ``theta_T`` are numbers, taken from
the same integrator before the solve.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from spinaxis import analytic, linear
from spinaxis.errors import ModelError
from spinaxis.model import Piece, time_tolerance

from .predictors import case_pieces, control_pieces
from .problem import DesignProblem
from .solvers import IPOPT_OPTIONS, ipopt_succeeded
from .transcription import ConstraintRows, add_terminal_and_budget, segments_objective

__all__ = ["INTEGRATOR_OPTIONS", "linear_integrator", "burning_rhs", "burning_integrator", "solve_multiple_shooting"]

#: Options per integrator plugin: tight tolerances, so that the optimum
#: agrees with the closed form's to well below 1e-6.
INTEGRATOR_OPTIONS: dict[str, dict[str, Any]] = {
    "cvodes": {"abstol": 1e-12, "reltol": 1e-12, "max_num_steps": 100000},
    "idas": {"abstol": 1e-12, "reltol": 1e-12, "max_num_steps": 100000},
    "rk": {"number_of_finite_elements": 200},
}


def linear_integrator(body5, r0: float, plugin: str = "cvodes", options: dict | None = None) -> ca.Function:
    """CasADi integrator of the linearised model over one piece.

    Parameters
    ----------
    body5 : sequence of 5 float
        ``(D1, D2, D3, lam, mass)``.
    r0 : float
        Spin rate, rad/s.
    plugin : str, default "cvodes"
        CasADi integrator plugin.
    options : dict, optional
        Plugin options (default :data:`INTEGRATOR_OPTIONS`).

    Returns
    -------
    casadi.Function
        ``F(x0=x[10], p=[M1, M2, f1, f2, f3, duration]) -> xf``: the linear
        states after ``duration`` s of constant inputs (N m, N).
    """
    zero = (0.0,) * 6
    A0, B = linear.matrices(body5, r0, zero)
    Af = []
    for i in (3, 4, 5):
        unit = [0.0] * 6
        unit[i] = 1.0
        Af.append(linear.matrices(body5, r0, tuple(unit))[0] - A0)
    x = ca.SX.sym("x", 10)
    p = ca.SX.sym("p", 6)
    A = ca.DM(A0) + p[2] * ca.DM(Af[0]) + p[3] * ca.DM(Af[1]) + p[4] * ca.DM(Af[2])
    ode = p[5] * (ca.mtimes(A, x) + ca.mtimes(ca.DM(B), p[:5]))
    return ca.integrator("linear_model", plugin, {"x": x, "p": p, "ode": ode}, 0.0, 1.0, _options(plugin, options))


def _options(plugin: str, options: dict | None) -> dict:
    """:data:`INTEGRATOR_OPTIONS` of the plugin, overridden by ``options``."""
    return {**INTEGRATOR_OPTIONS.get(plugin, {}), **(options or {})}


#: Parameters of :func:`burning_integrator`, in order.
BURNING_PARAMETERS = (
    "M1",
    "M2",
    "M3",
    "f1",
    "f2",
    "f3",
    "t_start",
    "duration",
    "t_k",
    "F_k",
    "slope",
    "I_k",
)


def burning_rhs(body5, burn, x, r, t, load, piece):
    """Right-hand side of the time-varying linearised model of a burning body (CasADi).

    At time ``t`` the matrices are :func:`spinaxis.linear.matrices` of the
    plant frozen at ``t`` (:func:`spinaxis.linear.frozen`: the body, the
    loads plus the thrust's force and misalignment torque, the jet damping)
    with the spin ``r``; ``x' = A x + B u`` written out entry by entry
    (the linear system of docs/theory/linear.md with the jet damping of
    docs/theory/burn.md), so that the
    arguments may be CasADi expressions.

    Parameters
    ----------
    body5 : sequence of 5 float
        ``(D1, D2, D3, lam, mass)`` at ignition (kg m^2, N m s, kg).
    burn : spinaxis.propulsion.Burn or None
        The motor; None for a body that does not burn (an axial torque only).
    x : CasADi vector of 10
        Linear states ``p, q, psi, phi, Re u, Im u, Re rho, Im rho, v3, x3``.
    r : CasADi scalar
        Spin rate, rad/s.
    t : CasADi scalar
        Time, s.
    load : sequence of 6
        ``M1, M2, M3, f1, f2, f3`` of the loads without the thrust (N m, N).
    piece : tuple of 4
        ``(t_k, F_k, slope, I_k)`` of the thrust-table segment holding ``t``
        (:meth:`spinaxis.propulsion.Burn.piece`); ignored without a burn.

    Returns
    -------
    dx : casadi expression, 10 rows
        ``x'`` in the units of ``x`` per s.
    dr : casadi expression
        ``r'``, rad/s^2: ``(M3 - (D3' + mdot re2) r) / D3`` (docs/theory/burn.md).
    """
    lam = body5[3]
    if burn is None:
        d1, d2, d3, mass = body5[0], body5[1], body5[2], body5[4]
        drag = (0.0, 0.0, 0.0)
        m1, m2, m3, f1, f2, f3 = load
    else:
        now = burn.state(t, piece)
        d1, d2, d3 = now.inertia
        mass, drag = now.mass, now.drag
        m1, m2, m3 = (a + b for a, b in zip(load[:3], now.torque))
        f1, f2, f3 = (a + b for a, b in zip(load[3:], now.force))
    a1 = ((d3 - d2) * r + lam) / d1
    a2 = ((d3 - d1) * r + lam) / d2
    p, q, psi, phi, ur, ui, rr, ri, v3 = (x[i] for i in range(9))
    dx = ca.vertcat(
        (m1 - drag[0] * p) / d1 - a1 * q,
        (m2 - drag[1] * q) / d2 + a2 * p,
        p + r * phi,
        q - r * psi,
        r * ui + (f1 + f3 * phi) / mass,
        -r * ur + (f2 - f3 * psi) / mass,
        ur + r * ri,
        ui - r * rr,
        (f3 - f1 * phi + f2 * psi) / mass,
        v3,
    )
    return dx, (m3 - drag[2] * r) / d3


def burning_integrator(body5, burn, plugin: str = "cvodes", options: dict | None = None) -> ca.Function:
    """CasADi integrator of the time-varying linearised model over one piece.

    Parameters
    ----------
    body5 : sequence of 5 float
        ``(D1, D2, D3, lam, mass)`` at ignition (kg m^2, N m s, kg).
    burn : spinaxis.propulsion.Burn or None
        The motor (None: a body that does not burn, under an axial torque).
    plugin : str, default "cvodes"
        CasADi integrator plugin.
    options : dict, optional
        Plugin options (default :data:`INTEGRATOR_OPTIONS`).

    Returns
    -------
    casadi.Function
        ``F(x0=[x[10], r, theta], p=[...]) -> xf``: the linear states, the
        spin (rad/s) and the angle turned (rad) after ``duration`` s, for
        the parameters :data:`BURNING_PARAMETERS` (constant loads in N m
        and N, the piece's start and duration in s, and its thrust-table
        segment of :meth:`spinaxis.propulsion.Burn.piece`).  The piece must
        lie inside one thrust-table segment.
    """
    state = ca.SX.sym("x", 12)
    p = ca.SX.sym("p", len(BURNING_PARAMETERS))
    s = ca.SX.sym("s")
    t = p[6] + s * p[7]
    dx, dr = burning_rhs(body5, burn, state[:10], state[10], t, [p[i] for i in range(6)], (p[8], p[9], p[10], p[11]))
    ode = p[7] * ca.vertcat(dx, dr, state[10])
    dae = {"x": state, "p": p, "t": s, "ode": ode}
    return ca.integrator("burning_linear_model", plugin, dae, 0.0, 1.0, _options(plugin, options))


def _terminal_state(problem: DesignProblem, xN, theta_T=None, r_T=None) -> list:
    """12-component final state from the 10 linear states (only the used entries symbolic)."""
    theta_T = problem.state0[5] + problem.r0 * problem.duration if theta_T is None else float(theta_T)
    r_T = problem.r0 if r_T is None else float(r_T)
    c, s = float(np.cos(theta_T)), float(np.sin(theta_T))
    v1 = c * xN[4] - s * xN[5]
    v2 = s * xN[4] + c * xN[5]
    x1 = c * xN[6] - s * xN[7]
    x2 = s * xN[6] + c * xN[7]
    return [xN[0], xN[1], r_T, xN[2], xN[3], theta_T, v1, v2, xN[8], x1, x2, xN[9]]


def solve_multiple_shooting(
    problem: DesignProblem,
    *,
    integrator: str = "cvodes",
    integrator_options: dict | None = None,
    ipopt_options: dict | None = None,
) -> dict:
    """Solve a segments-mode design problem by multiple shooting.

    Parameters
    ----------
    problem : DesignProblem
        From :func:`~spinaxis.controllers.design.problem.design_problem`, segments
        mode (every case of a robust problem gets its own shooting chain; a
        burning case integrates the time-varying model,
        :func:`burning_integrator`).
    integrator : str, default "cvodes"
        CasADi integrator plugin.
    integrator_options : dict, optional
        Overrides :data:`INTEGRATOR_OPTIONS`.
    ipopt_options : dict, optional
        Extra IPOPT options.

    Returns
    -------
    dict
        ``cost`` (in the units of the cost kind), ``torques`` (N m, layout
        of :func:`~spinaxis.controllers.design.predictors.segment_predictor`),
        ``status``, ``success``, ``iterations``, ``build_time_s``,
        ``solve_time_s``, ``wall_time_s``, ``n_variables``.

    Raises
    ------
    ModelError
        In pulse mode (the baseline covers fixed segments).
    """
    if problem.mode != "segments":
        raise ModelError("the multiple-shooting baseline covers mode = 'segments' only")
    start = time.perf_counter()
    seg = segments_objective(problem)
    rows = seg.rows.copy()
    chains = [
        _shooting_chain(problem, b, seg.torques, rows, integrator, integrator_options)
        for b in range(len(problem.cases))
    ]
    add_terminal_and_budget(problem, [chain.final for chain in chains], seg.impulse, rows)
    nlp = {"x": ca.vertcat(seg.x, *[chain.variables for chain in chains]), "f": seg.f, "g": rows.vector()}
    solver = ca.nlpsol("multiple_shooting", "ipopt", nlp, dict(IPOPT_OPTIONS, **(ipopt_options or {})))
    built = time.perf_counter()
    sol = solver(
        x0=np.concatenate([seg.x0] + [chain.guess for chain in chains]),
        lbx=np.concatenate([seg.lbx] + [-np.inf * np.ones(chain.guess.shape[0]) for chain in chains]),
        ubx=np.concatenate([seg.ubx] + [np.inf * np.ones(chain.guess.shape[0]) for chain in chains]),
        lbg=np.array(rows.lower),
        ubg=np.array(rows.upper),
    )
    done = time.perf_counter()
    stats = solver.stats()
    x = np.array(sol["x"], dtype=float).ravel()
    return {
        "cost": float(sol["f"]) * seg.cost_scale,
        "torques": x[: seg.n] * np.tile(problem.max_torque, problem.segments),
        "status": str(stats.get("return_status", "")),
        "success": ipopt_succeeded(stats),
        "iterations": int(stats.get("iter_count", 0)),
        "build_time_s": built - start,
        "solve_time_s": done - built,
        "wall_time_s": done - start,
        "n_variables": int(x.shape[0]),
    }


@dataclass
class _Chain:
    """The shooting chain of one case: node variables, their start and the final state."""

    variables: Any
    guess: np.ndarray
    final: Any


def _pair(problem: DesignProblem, torques, k):
    """``(M1, M2)`` of control segment ``k`` (zero outside the control horizon)."""
    pair = [0.0, 0.0]
    if k is not None:
        na = len(problem.axes)
        for j, index in enumerate(problem.axis_index):
            pair[index] = torques[k * na + j]
    return pair


def _nodes(problem: DesignProblem, free, state_guess, rows: ConstraintRows, advance) -> tuple:
    """Node states scaled by the uncontrolled motion, and their continuity rows.

    ``advance(i, state)`` is the linear state after piece ``i`` from ``state``.
    """
    guess = state_guess
    scale = np.maximum(np.max(np.abs(guess), axis=0), 1e-6 * max(1.0, float(np.max(np.abs(guess)))))
    X = ca.MX.sym("X", 10, free)
    states = X * ca.DM(scale)
    continuity = [(states[:, 0] - ca.DM(linear.to_linear_state(np.asarray(problem.state0)))) / ca.DM(scale)]
    for i in range(free - 1):
        continuity.append((advance(i, states[:, i]) - states[:, i + 1]) / ca.DM(scale))
    rows.add(ca.vertcat(*continuity), 0.0, 0.0, [("continuity", "", "")] * 10 * free)
    # vec(X) stacks the nodes.
    return ca.vec(X), (guess / scale).ravel(), states[:, -1]


def _shooting_chain(problem: DesignProblem, index: int, torques, rows: ConstraintRows, integrator, options) -> _Chain:
    """The chain of one case: constant coefficients, or the burning model."""
    if problem.changing(index):
        return _burning_chain(problem, index, torques, rows, integrator, options)
    body = problem.cases[index].body
    pieces = control_pieces(problem)
    node_times = np.array([piece.t_start for piece in pieces] + [problem.duration])
    F = linear_integrator(body, problem.r0, integrator, options)
    free = np.column_stack(
        analytic.propagate_schedule(problem.state0, body, list(problem.disturbance), node_times, warn=False)
    )

    def advance(i, state):
        t0, t1, load, k = pieces[i]
        pair = _pair(problem, torques, k)
        params = ca.vertcat(load[0] + pair[0], load[1] + pair[1], load[3], load[4], load[5], t1 - t0)
        return F(x0=state, p=params)["xf"]

    variables, guess, last = _nodes(problem, len(pieces) + 1, linear.to_linear_state(free), rows, advance)
    return _Chain(variables, guess, ca.vertcat(*_terminal_state(problem, last)))


def _burning_pieces(problem: DesignProblem, index: int, burn) -> list[Piece]:
    """The case's control pieces, cut at the rows of the thrust table (each piece in one table segment)."""
    cuts = [] if burn is None else [float(t) for t in np.asarray(burn.times)]
    tol = time_tolerance(problem.cases[index].time)
    out = []
    for piece in case_pieces(problem, problem.cases[index].time):
        inside = [t for t in cuts if piece.t_start + tol < t < piece.t_end - tol]
        edges = [piece.t_start, *inside, piece.t_end]
        out += [Piece(a, b, piece.load, piece.control) for a, b in zip(edges[:-1], edges[1:])]
    return out


def _burning_chain(problem: DesignProblem, index: int, torques, rows: ConstraintRows, integrator, options) -> _Chain:
    """The chain of a burning (or spinning-up) case over the time-varying linearised model.

    The spin and the turning angle do not depend on the transverse states
    or torques: they are integrated first, piece by piece with the same
    integrator (the linear states at zero), and enter the chain as numbers.
    """
    case = problem.cases[index]
    burn = case.burn()
    pieces = _burning_pieces(problem, index, burn)
    F = burning_integrator(case.body, burn, integrator, options)

    def params(piece, pair):
        segment = (0.0, 0.0, 0.0, 0.0) if burn is None else burn.piece(0.5 * (piece.t_start + piece.t_end))
        load = piece.load
        return ca.vertcat(
            load[0] + pair[0],
            load[1] + pair[1],
            *load[2:],
            piece.t_start,
            piece.t_end - piece.t_start,
            *(float(v) for v in segment),
        )

    spins, theta = [float(problem.state0[2])], float(problem.state0[5])
    for piece in pieces:
        end = np.array(F(x0=np.r_[np.zeros(10), spins[-1], 0.0], p=params(piece, (0.0, 0.0)))["xf"]).ravel()
        spins.append(float(end[10]))
        theta += float(end[11])
    node_times = np.array([piece.t_start for piece in pieces] + [case.time])
    free = np.column_stack(
        analytic.propagate_schedule(problem.state0, case.body, problem.schedule(index), node_times, burn=burn)
    )

    def advance(i, state):
        x0 = ca.vertcat(state, spins[i], 0.0)
        return F(x0=x0, p=params(pieces[i], _pair(problem, torques, pieces[i].control)))["xf"][:10]

    variables, guess, last = _nodes(problem, len(pieces) + 1, linear.to_linear_state(free), rows, advance)
    return _Chain(variables, guess, ca.vertcat(*_terminal_state(problem, last, theta, spins[-1])))
