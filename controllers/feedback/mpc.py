r"""Receding-horizon control with the closed-form predictor: a warm-started QP.

At every control period the controller solves, from the current estimate,

.. math::

    \min_{U}\ \sum_{j=1}^{N} \left(y_j^\top Q\, y_j + (U_j + M_d + M_{k,j})^\top R\, (U_j + M_d + M_{k,j})\right)
    \quad\text{s.t.}\quad |U_{j,a}| \le M_{\max,a},

over ``N = horizon`` segments of one control period each, where ``U_j`` is
the control torque ``(M1, M2)`` on segment ``j``, ``M_d`` the estimated
disturbance torque, ``M_{k,j}`` the model's known torque on the segment (a
burn's thrust misalignment, docs/theory/burn.md; zero without a burn) and
``y_j`` the regulated quantities of
:mod:`spinaxis.controllers.feedback.regulation` (coning rates, attitude,
drift error) at the end of segment ``j``, predicted by the **closed form**
(docs/theory/seed-model.md; with ``[propulsion]`` the burn's,
docs/theory/burn.md, "The adiabatic closed form").  This is the
torque-profile optimiser of :mod:`spinaxis.controllers.design.problem` on a
moving horizon, with the terminal constraints replaced by a tracking cost so
that it is always feasible (docs/theory/mpc.md, "MPC").

The time-varying predictor
    The model on the control grid (:class:`~spinaxis.controllers.feedback.horizon.ModelGrid`):
    one exact affine map per segment (:func:`spinaxis.burn.affine_map`, at
    the model's spin there), chained into the condensed matrices
    ``X = c + J_s s + J_d M_d + J_u U`` of the horizon that starts at the
    current time, every control period.  The Hessian
    ``H = J_u^T W J_u + R`` and the gradient follow in numpy.  Past the end
    of the run the model's loads and the torquers stop (the thrust is off
    after burnout): the nodes there cost the state at the end carried on by
    the free motion, and their torques are held at zero by the bounds.

The constant-mass predictor
    Without a burn, with one force over the schedule and a horizon inside
    the run, every segment map is the same: the predictor is one CasADi
    ``Function`` ``X = pred(s, M_d, U)`` of the initial state ``s`` (``p,
    q, psi, phi, v, x`` with ``theta = 0``; ``r0`` fixed), the disturbance
    and the torques, built once (:class:`CondensedPredictor`).  Over
    numeric segment durations it is affine in all three (the closed form is
    linear in the state and the loads for fixed ``r0``), so its condensed
    matrices are computed once (exact Jacobians) and checked affine.  The
    Hessian is constant; only the gradient changes, from a second CasADi
    ``Function`` ``g(s, M_d, ref)``.

The constant one removes the theta dependence by rotation: the closed form
commutes with rotations about the inertial z axis, so the estimate is
rotated into the frame of its own theta and the drift reference into the
same frame.  The time-varying one predicts in inertial axes (each segment
map turned by the model's theta).

QP
    A CasADi ``conic`` (daqp by default) with box bounds, warm-started from
    the previous solution shifted by one segment and its bound multipliers.
    With the delay, the first predicted segment carries the committed
    command and ``U`` starts one period later.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import casadi as ca
import numpy as np

from spinaxis import analytic
from spinaxis.errors import ModelError

from .horizon import REGULATED_STATE, ModelGrid
from .regulation import Regulation

__all__ = ["MPC_SOLVERS", "CondensedPredictor", "MPCController", "QPStatistics"]

#: CasADi conic plugins the MPC accepts, with options that silence them.
MPC_SOLVERS: dict[str, dict[str, Any]] = {
    "qpoases": {"printLevel": "none", "error_on_fail": False},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9, "warm_start": True}, "error_on_fail": False},
    "daqp": {"error_on_fail": False},
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False},
}

#: Indices of the 10 symbolic state components in the 12-state (r, theta fixed).
_FREE = (0, 1, 3, 4, 6, 7, 8, 9, 10, 11)


@dataclasses.dataclass(frozen=True)
class QPStatistics:
    """What the MPC's QP solver did over a run.

    Attributes
    ----------
    solver : str
        CasADi conic plugin (:data:`MPC_SOLVERS`).
    horizon : int
        Segments in the horizon.
    solve_times : ndarray, shape (solves,)
        Wall time of each QP solve, s.
    iterations : ndarray of int, shape (solves,)
        Solver iterations of each solve (0 where the plugin does not count them).
    statuses : dict of str to int
        Count of each solver return status.
    """

    solver: str
    horizon: int
    solve_times: np.ndarray
    iterations: np.ndarray
    statuses: dict[str, int]

    @property
    def solves(self) -> int:
        """Number of QP solves (one per control period)."""
        return int(self.solve_times.size)

    @property
    def solve_time_median_s(self) -> float | None:
        """Median solve time, s (None before the first solve)."""
        return float(np.median(self.solve_times)) if self.solve_times.size else None

    @property
    def solve_time_max_s(self) -> float | None:
        """Longest solve time, s (None before the first solve)."""
        return float(np.max(self.solve_times)) if self.solve_times.size else None

    def to_dict(self) -> dict[str, Any]:
        """The statistics as in ``summary.json``.

        Returns
        -------
        dict
            ``solver`` (``"qp (<plugin>)"``), ``horizon``, ``solves``,
            ``solve_time_median_s``, ``solve_time_max_s`` and ``statuses``.
        """
        return {
            "solver": f"qp ({self.solver})",
            "horizon": self.horizon,
            "solves": self.solves,
            "solve_time_median_s": self.solve_time_median_s,
            "solve_time_max_s": self.solve_time_max_s,
            "statuses": dict(self.statuses),
        }


class CondensedPredictor:
    """Closed-form predictor over ``horizon`` equal segments, and its affine map.

    Parameters
    ----------
    body5 : sequence of 5 float
        Model body (kg m^2, N m s, kg).
    r0 : float
        Spin rate, rad/s (fixed in the closed form).
    force : sequence of 3 float
        Body-fixed force ``f1, f2, f3`` during the horizon, N.
    period : float
        Segment duration, s.
    horizon : int
        Number of segments.

    Attributes
    ----------
    function : casadi.Function
        ``pred(s[10], md[2], U[2 N]) -> X[12, N]``: the state at the end of
        each segment (``s`` is the 12-state without ``r`` and ``theta``).
    c : ndarray, shape (12 N,)
    Js : ndarray, shape (12 N, 10)
    Jd : ndarray, shape (12 N, 2)
    Ju : ndarray, shape (12 N, 2 N)
        ``vec(X) = c + Js s + Jd md + Ju U`` (column-major, node by node).
    """

    def __init__(self, body5, r0: float, force, period: float, horizon: int) -> None:
        self.body5 = tuple(float(v) for v in body5)
        self.r0 = float(r0)
        self.force = tuple(float(v) for v in force)
        self.period = float(period)
        self.horizon = int(horizon)
        s = ca.SX.sym("s", 10)
        md = ca.SX.sym("md", 2)
        u = ca.SX.sym("u", 2 * self.horizon)
        state = [s[0], s[1], self.r0, s[2], s[3], 0.0, s[4], s[5], s[6], s[7], s[8], s[9]]
        nodes = []
        for j in range(self.horizon):
            load = (md[0] + u[2 * j], md[1] + u[2 * j + 1], 0.0, *self.force)
            state = list(analytic.final_state(state, self.body5, [(0.0, self.period, load)]))
            nodes.append(ca.vertcat(*state))
        X = ca.horzcat(*nodes)
        self.function = ca.Function("mpc_predictor", [s, md, u], [X], ["s", "md", "u"], ["X"])
        vec = ca.vec(X)
        affine = ca.Function(
            "mpc_affine",
            [s, md, u],
            [vec, ca.jacobian(vec, s), ca.jacobian(vec, md), ca.jacobian(vec, u)],
        )
        zero = (np.zeros(10), np.zeros(2), np.zeros(2 * self.horizon))
        c, Js, Jd, Ju = (np.array(v, dtype=float) for v in affine(*zero))
        self.c, self.Js, self.Jd, self.Ju = c.ravel(), Js, Jd, Ju
        # Affinity check at a random point (the Jacobians must not change).
        rng = np.random.default_rng(0)
        point = (1e-3 * rng.standard_normal(10), rng.standard_normal(2), rng.standard_normal(2 * self.horizon))
        _c2, Js2, Jd2, Ju2 = (np.array(v, dtype=float) for v in affine(*point))
        for name, a, b in (("state", Js, Js2), ("disturbance", Jd, Jd2), ("torque", Ju, Ju2)):
            if not np.allclose(a, b, rtol=1e-9, atol=1e-12 * max(1.0, float(np.max(np.abs(a))))):
                raise ModelError(f"the closed-form predictor is not affine in the {name}; the MPC QP needs it")
        if not all(np.all(np.isfinite(m)) for m in (self.c, self.Js, self.Jd, self.Ju)):
            raise ModelError("the closed-form predictor is not finite over the MPC horizon")

    def predict(self, s10, md, u) -> np.ndarray:
        """Predicted states from the condensed matrices.

        Parameters
        ----------
        s10 : sequence of 10 float
            Initial state without ``r`` and ``theta`` (rad/s, rad, m/s, m).
        md : sequence of 2 float
            Disturbance torque ``M1, M2``, N m.
        u : sequence of 2 N float
            Control torque of each segment, ``M1, M2`` interleaved, N m.

        Returns
        -------
        ndarray, shape (12, N)
            The state at the end of each segment.
        """
        vec = (
            self.c
            + self.Js @ np.asarray(s10, dtype=float)
            + self.Jd @ np.asarray(md, dtype=float)
            + self.Ju @ np.asarray(u, dtype=float)
        )
        return vec.reshape(self.horizon, 12).T


def _rotate(state12, angle: float) -> np.ndarray:
    """State with its inertial velocity and position turned by ``angle`` about z."""
    s = np.array(state12, dtype=float)
    turn = np.exp(1j * angle)
    w = turn * complex(s[6], s[7])
    xi = turn * complex(s[9], s[10])
    s[6], s[7], s[9], s[10] = w.real, w.imag, xi.real, xi.imag
    return s


class MPCController:
    """Receding-horizon QP on the closed-form predictor (see the module notes).

    Parameters
    ----------
    regulation : Regulation
        Model, weights and drift reference (with its :attr:`~Regulation.model`
        grid at ``period``).
    max_torque : sequence of 2 float
        Torque bound of ``M1``, ``M2``, N m (0: no torquer on that axis).
    period : float
        Control period, s (= segment duration).
    horizon : int
        Segments in the horizon.
    delay : bool, default True
        Account for one period of computation delay.
    solver : str, default "daqp"
        CasADi conic plugin (:data:`MPC_SOLVERS`).
    past_end : {"coast", "hold"}, default "coast"
        The horizon past the end of the run
        (:mod:`spinaxis.controllers.feedback.horizon`): the model coasting
        with the torquers off, or the run's last segment repeated (the
        constant-mass predictor as it was before the horizon was made
        consistent, kept for comparison).

    Attributes
    ----------
    grid : ModelGrid
        The model on the control grid: the time-varying predictor.
    predictor : CondensedPredictor or None
        The constant-mass predictor over a horizon inside the run (None with
        a burn or several forces).
    H : ndarray, shape (2 N, 2 N) or None
        Its constant QP Hessian.
    solve_times : list of float
        Wall time of each QP solve, s.
    statuses : dict
        Count of each solver return status.
    """

    name = "mpc"

    def __init__(
        self,
        regulation: Regulation,
        max_torque,
        period: float,
        horizon: int,
        delay: bool = True,
        solver: str = "daqp",
        past_end: str = "coast",
    ) -> None:
        if solver not in MPC_SOLVERS:
            raise ModelError(f"solver: unknown conic plugin {solver!r}; choose one of {', '.join(MPC_SOLVERS)}")
        self.regulation = regulation
        self.period = float(period)
        self.horizon = int(horizon)
        self.delay = bool(delay)
        self.solver_name = solver
        self.past_end = past_end
        grid = regulation.model
        if grid is None or abs(grid.period - self.period) > 1e-12 * self.period or past_end != grid.past_end:
            reg = regulation
            grid = ModelGrid(reg.body5, reg.state0, reg.schedule, reg.burn, self.period, past_end, reg.outside_domain)
        self.grid = grid
        self._W = np.diag(np.diag(regulation.Q))
        self._w_diag = np.tile(np.diag(regulation.Q), self.horizon)
        self._R_big = np.kron(np.eye(self.horizon), regulation.R)
        self._bound = np.asarray(max_torque, dtype=float).reshape(2)
        forces = {tuple(ld[3:]) for _, _, ld in regulation.schedule}
        self.predictor = None
        self.H = None
        if regulation.burn is None and len(forces) == 1:
            self._build_constant(regulation.schedule[0][2][3:])
        N = self.horizon
        Hs = ca.Sparsity.dense(2 * N, 2 * N)
        self.qp = ca.conic("mpc_qp", solver, {"h": Hs, "a": ca.Sparsity(0, 2 * N)}, dict(MPC_SOLVERS[solver]))
        self._x_prev = None
        self._lam_prev = None
        self.solve_times: list[float] = []
        self.statuses: dict[str, int] = {}
        self.iterations: list[int] = []

    def _build_constant(self, force) -> None:
        """The constant-mass predictor, Hessian and gradient Function, built once."""
        N = self.horizon
        self.predictor = p = CondensedPredictor(self.regulation.body5, self.regulation.r0, force, self.period, N)
        # Selection of the regulated outputs p, q, psi, phi, v1, v2 at every node.
        C = np.zeros((6, 12))
        for row, col in enumerate((0, 1, 3, 4, 6, 7)):
            C[row, col] = 1.0
        # Weights: Q on (p, q, psi, phi, e_w); e_w is in the frame of the estimate's theta,
        # its norm is what the drift weight penalises (a rotation does not change it).
        Cbig = np.kron(np.eye(N), C)
        Wbig = np.kron(np.eye(N), self._W)
        Rbig = np.kron(np.eye(N), self.regulation.R)
        CJ = Cbig @ p.Ju
        self.H = CJ.T @ Wbig @ CJ + Rbig
        self.H = 0.5 * (self.H + self.H.T)
        # Gradient as a CasADi Function of the parameters (s, md, ref): built once.
        s = ca.SX.sym("s", 10)
        md = ca.SX.sym("md", 2)
        ref = ca.SX.sym("ref", 6 * N)
        y0 = ca.DM(Cbig @ p.c) + ca.DM(Cbig @ p.Js) @ s + ca.DM(Cbig @ p.Jd) @ md - ref
        grad = ca.DM(CJ.T @ Wbig) @ y0 + ca.DM(Rbig) @ ca.repmat(md, N, 1)
        self.gradient = ca.Function("mpc_gradient", [s, md, ref], [grad], ["s", "md", "ref"], ["g"])
        self._H_dm = ca.DM(self.H)
        self._ub = np.tile(self._bound, N)

    def _constant_applies(self, k: int) -> bool:
        """Whether the constant-mass predictor holds over the horizon from grid index ``k``."""
        if self.predictor is None:
            return False
        end = (k + self.horizon + int(self.delay)) * self.period
        return self.past_end == "hold" or end <= self.grid.duration + self.grid.tolerance

    def _reference(self, t_first: float, theta: float) -> np.ndarray:
        """Targets of (p, q, psi, phi, v1, v2) at every node, in the frame turned by -theta."""
        N = self.horizon
        ref = np.zeros((N, 6))
        turn = np.exp(-1j * theta)
        for j in range(N):
            w = turn * self.regulation.drift_offset(t_first + (j + 1) * self.period)
            ref[j, 4], ref[j, 5] = w.real, w.imag
        return ref.ravel()

    def command(self, t: float, nav12, disturbance, applied) -> np.ndarray:
        """Torque command computed at ``t`` from the navigation state.

        Parameters
        ----------
        t : float
            Time of the estimate, s (a control time ``k period``).
        nav12 : sequence of 12 float
            The controller's state estimate (never the truth).
        disturbance : sequence of 2 float
            Estimated disturbance torque, N m.
        applied : sequence of 2 float
            Mean control torque committed over ``[t, t + period)``, N m.

        Returns
        -------
        ndarray, shape (2,)
            First torque of the optimal sequence, N m.

        Raises
        ------
        ModelError
            If the QP returns a non-finite solution.
        """
        md = np.asarray(disturbance, dtype=float).reshape(2)
        k = self.grid.index(t)
        if self._constant_applies(k):
            return self._solve(t, *self._constant_qp(t, nav12, md, applied), clip=False)
        return self._solve(t, *self._horizon_qp(t, k, nav12, md, applied), clip=True)

    def _constant_qp(self, t: float, nav12, md, applied):
        """Hessian, gradient and bounds on the constant-mass predictor (rotated to theta = 0)."""
        theta = float(nav12[5])
        local = _rotate(nav12, -theta)
        s10 = local[list(_FREE)]
        t_first = t
        if self.delay:
            # Predict over the committed command (first node of the same condensed map).
            p = self.predictor
            u = np.zeros(2 * self.horizon)
            u[:2] = np.asarray(applied, dtype=float)
            x1 = p.c[:12] + p.Js[:12] @ s10 + p.Jd[:12] @ md + p.Ju[:12] @ u
            x1[2], x1[5] = self.regulation.r0, 0.0
            theta = theta + self.regulation.r0 * self.period
            # Back to the frame of the new theta.
            x1 = _rotate(x1, -self.regulation.r0 * self.period)
            s10 = x1[list(_FREE)]
            t_first = t + self.period
        ref = self._reference(t_first, theta)
        g = np.array(self.gradient(s10, md, ref), dtype=float).ravel()
        return self._H_dm, g, self._ub

    def _horizon_qp(self, t: float, k: int, nav12, md, applied):
        """Hessian, gradient and bounds on the time-varying predictor of :attr:`grid` from index ``k``."""
        N, first = self.horizon, int(self.delay)
        hz = self.grid.horizon(k, N + first)
        s6 = np.asarray(nav12, dtype=float)[list(REGULATED_STATE)]
        rows, cols = slice(6 * first, None), slice(2 * first, None)
        committed = np.zeros(2 * (N + first))
        if first:
            committed[:2] = np.asarray(applied, dtype=float)
        # Predicted nodes with U = 0: the free response, the disturbance and the committed command.
        free = hz.c + hz.Js @ s6 + hz.Jd @ md + hz.Ju @ committed
        ref = np.zeros((N, 6))
        for j, t_node in enumerate(hz.times[first:]):
            w = self.regulation.drift_offset(float(t_node))
            ref[j, 4], ref[j, 5] = w.real, w.imag
        Ju = hz.Ju[rows, cols]
        active = hz.active[first:]
        # Torque cost on the total transverse torque U + M_d + known (thrust) torque, where the torquers act.
        equilibrium = np.repeat(active, 2) * (np.tile(md, N) + hz.known_torque[cols])
        WJ = self._w_diag[:, None] * Ju
        H = Ju.T @ WJ + self._R_big
        g = WJ.T @ (free[rows] - ref.ravel()) + self._R_big @ equilibrium
        return ca.DM(0.5 * (H + H.T)), g, np.tile(self._bound, N) * np.repeat(active, 2)

    def _solve(self, t: float, h, g, ub, *, clip: bool) -> np.ndarray:
        """One warm-started QP solve in the box ``|U| <= ub``; the first torque of the solution.

        ``clip`` moves the shifted start into the box (whose bounds change
        on the time-varying predictor); the constant one's box never changes.
        """
        args = {"h": h, "g": g, "lbx": -ub, "ubx": ub}
        if self._x_prev is not None:
            shifted = np.r_[self._x_prev[2:], self._x_prev[-2:]]
            args["x0"] = np.clip(shifted, -ub, ub) if clip else shifted
            args["lam_x0"] = np.r_[self._lam_prev[2:], self._lam_prev[-2:]]
        start = time.perf_counter()
        sol = self.qp(**args)
        self.solve_times.append(time.perf_counter() - start)
        stats = self.qp.stats()
        status = str(stats.get("return_status", stats.get("success", "")))
        self.statuses[status] = self.statuses.get(status, 0) + 1
        self.iterations.append(int(stats.get("iter_count", 0) or 0))
        x = np.array(sol["x"], dtype=float).ravel()
        if not np.all(np.isfinite(x)):
            raise ModelError(
                f"the MPC QP ({self.solver_name}) returned a non-finite solution at t = {t:g} s (status {status})"
            )
        self._x_prev = x
        self._lam_prev = np.array(sol["lam_x"], dtype=float).ravel()
        return x[:2].copy()

    def summary(self) -> QPStatistics:
        """Solver, horizon and the solve times so far.

        Returns
        -------
        QPStatistics
        """
        return QPStatistics(
            solver=self.solver_name,
            horizon=self.horizon,
            solve_times=np.asarray(self.solve_times, dtype=float),
            iterations=np.asarray(self.iterations, dtype=int),
            statuses=dict(self.statuses),
        )
