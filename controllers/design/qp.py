r"""The convex QP path: the condensed problem solved by a CasADi conic solver.

For fixed segment times the closed-form final state is exactly affine in
the torques (:func:`~spinaxis.controllers.design.predictors.condensed_map`), so with
the effort cost the design problem is the convex program

.. math::

    \min_z \tfrac12 z^T H z \quad \text{s.t.} \quad
    |e_c(x_T)| \le 1 \ \forall c, \quad x_T = c_b + J_b D z + \delta_b, \quad
    -1 \le z \le 1, \quad A z \le b,

with ``H`` diagonal (the effort weights), one residual pair ``e_c`` per
terminal tolerance and body (:func:`~spinaxis.controllers.design.problem.terminal_residuals`:
affine in ``x_T`` for coning, drift and nutation, so those constraints are
second-order cones; ``(sin psi cos phi, sin phi)`` for pointing, a cone to
``O(angle^2)``) and linear rows ``A z <= b`` for the impulse budget.

The tolerances are quadratic, not linear, so this is not a single QP: it
is solved by sequential quadratic programming with the exact Hessian of
the Lagrangian, each subproblem a QP handed to ``casadi.conic`` (default
plugin ``daqp``).  The constraints are linearised in the norm form
``sqrt(|e|^2 + eps^2) <= sqrt(1 + eps^2)`` (equivalent to ``|e|^2 <= 1``),
whose linearisation reaches the boundary in one step where the squared form
only halves the residual per iteration; an l1 merit function with
backtracking keeps the iteration globally convergent.  Typically 3 to 6 QP
solves reach the optimum to 1e-10.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .transcription import Transcription

__all__ = ["CondensedQP", "condensed_qp", "sequential_qp", "DAQP_STATUS"]

#: Meaning of the return codes of the daqp plugin.
DAQP_STATUS = {
    1: "optimal",
    2: "soft optimal",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "nonconvex",
    -6: "overdetermined initial active set",
}

#: Smoothing of the norm form of the tolerance constraints (scaled units).
_EPS = 1e-6


@dataclass
class CondensedQP:
    """The condensed design problem as plain matrices (scaled variables ``x``).

    Attributes
    ----------
    hessian : ndarray, shape (n,)
        Diagonal of ``H`` (cost ``0.5 x' H x``).
    lbx, ubx : ndarray, shape (n,)
        Bounds.
    A : ndarray, shape (m, n)
        Linear rows (slacks and impulse budget); ``lba <= A x <= uba``.
    lba, uba : ndarray, shape (m,)
    blocks : list of dict
        One per body: ``c`` (12,), ``G`` (12, n) with ``x_T = c + G x``
        (``G`` = ``J D`` padded with zeros for the slacks), ``residual``: a
        CasADi function ``x_T -> (e, de/dx_T, hessian of w.e)`` for the
        body's constrained metrics, ``names``: their metric names, and
        ``label``.
    """

    hessian: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    A: np.ndarray
    lba: np.ndarray
    uba: np.ndarray
    blocks: list


def condensed_qp(tr: Transcription) -> CondensedQP:
    """The matrices of a condensed, effort-cost transcription.

    Parameters
    ----------
    tr : Transcription
        From :func:`~spinaxis.controllers.design.transcription.transcribe` in segments
        mode with ``condensed=True``.

    Returns
    -------
    CondensedQP

    Raises
    ------
    ValueError
        If the transcription is not condensed or not an effort problem.
    """
    problem = tr.problem
    if not tr.condensed or problem.cost != "effort":
        raise ValueError("the QP path needs a condensed segments problem with the effort cost")
    n_all = tr.n_base
    n = tr.n_decision
    hessian = 2.0 * np.asarray(tr.weights, dtype=float)[:n_all]
    rows, lba, uba = [], [], []
    if n_all > n:  # slacks: z - s <= 0, -z - s <= 0, budget
        eye = np.eye(n)
        rows += [np.hstack([eye, -eye]), np.hstack([-eye, -eye])]
        lba += [-np.inf] * 2 * n
        uba += [0.0] * 2 * n
        if problem.impulse_budget is not None:
            widths = np.repeat(np.diff(problem.edges), len(problem.axes))
            rows.append(np.concatenate([np.zeros(n), widths * tr.torque_scale])[None, :] / problem.impulse_budget)
            lba.append(-np.inf)
            uba.append(1.0)
    A = np.vstack(rows) if rows else np.zeros((0, n_all))
    tolerances = problem.design_tolerances
    blocks = []
    for b, ((c, J), label) in enumerate(zip(tr.maps, problem.labels)):
        xT = ca.SX.sym("xT", 12)
        pairs = problem.residuals([xT[i] for i in range(12)], b, tolerances)
        if not pairs:
            continue
        e = ca.vertcat(*[ca.vertcat(*pair) for pair in pairs.values()])
        w = ca.SX.sym("w", e.shape[0])
        hess = ca.hessian(ca.dot(w, e), xT)[0]
        fun = ca.Function("residual", [xT, w], [e, ca.jacobian(e, xT), hess])
        G = np.zeros((12, n_all))
        G[:, :n] = J * tr.torque_scale
        blocks.append({"c": np.asarray(c, dtype=float), "G": G, "residual": fun, "names": list(pairs), "label": label})
    return CondensedQP(
        hessian,
        tr.lbx[:n_all].copy(),
        tr.ubx[:n_all].copy(),
        A,
        np.array(lba, dtype=float),
        np.array(uba, dtype=float),
        blocks,
    )


def _cones(qp: CondensedQP, x: np.ndarray, offsets, weights=None):
    """Values ``v_c`` (<= 0 feasible), gradients and (with weights) the Hessian term."""
    values, grads, names = [], [], []
    hess = np.zeros((x.shape[0], x.shape[0])) if weights is not None else None
    root1 = math.sqrt(1.0 + _EPS**2)
    at = 0
    for b, block in enumerate(qp.blocks):
        xT = block["c"] + block["G"] @ x + (0.0 if offsets is None else offsets[b])
        m = len(block["names"])
        e, de, _ = block["residual"](xT, np.zeros(2 * m))
        e, de = np.array(e, dtype=float).ravel(), np.array(de, dtype=float)
        hx = np.zeros((12, 12))
        wcurv = np.zeros(2 * m)
        for i in range(m):
            ei, Ji = e[2 * i : 2 * i + 2], de[2 * i : 2 * i + 2]
            norm = math.sqrt(float(ei @ ei) + _EPS**2)
            gx = Ji.T @ ei / norm
            values.append(norm - root1)
            grads.append(block["G"].T @ gx)
            names.append((block["names"][i], block["label"]))
            if weights is not None and weights[at + i] != 0.0:
                wcurv[2 * i : 2 * i + 2] = weights[at + i] * ei / norm
                hx += weights[at + i] * ((Ji.T @ Ji) / norm - np.outer(gx, gx) / norm)
        if weights is not None and np.any(wcurv):
            _, _, curv = block["residual"](xT, wcurv)
            hx += np.array(curv, dtype=float)
            hess += block["G"].T @ hx @ block["G"]
        at += m
    return np.array(values), (np.array(grads) if grads else np.zeros((0, x.shape[0]))), names, hess


#: Facets of the inscribed polygon of the phase-1 QP.
_POLYGON_SIDES = 16

#: Proximal weight of the variables without curvature (the slacks of an
#: impulse budget), relative to the largest effort weight (at least 1).
_PROXIMAL_RTOL = 1e-4


def _proximal(hessian: np.ndarray, curved: float = 0.0) -> np.ndarray:
    """Diagonal added to the effort Hessian in the QP subproblems.

    Variables without curvature get a proximal term: it changes the steps,
    not the fixed point (the KKT conditions of the problem), and keeps the
    plugin's QPs strictly convex.

    Parameters
    ----------
    hessian : ndarray, shape (n,)
        Diagonal of the effort Hessian (:attr:`CondensedQP.hessian`).
    curved : float, optional
        Added to the variables that have curvature.

    Returns
    -------
    ndarray, shape (n,)
        ``curved`` where ``hessian > 0``, else :data:`_PROXIMAL_RTOL` times
        ``max(1, max(hessian))``.
    """
    return np.where(hessian > 0.0, curved, _PROXIMAL_RTOL * float(np.max(hessian, initial=1.0)))


def _polygon_start(qp: CondensedQP, x: np.ndarray, offsets, solver_for, inscribed: bool = True):
    """Phase 1 of :func:`sequential_qp`: polygon QP and multiplier estimates.

    The inscribed polygon (vertices on the unit circle) is a conservative
    QP; the circumscribed one (facets tangent to it) contains the disk, so
    its infeasibility proves that the linearised problem is infeasible.
    """
    angles = 2.0 * np.pi * np.arange(_POLYGON_SIDES) / _POLYGON_SIDES
    normals = np.column_stack([np.cos(angles), np.sin(angles)])
    apothem = math.cos(math.pi / _POLYGON_SIDES) if inscribed else 1.0
    rows, upper, owners, scales = [], [], [], []
    cone = 0
    for b, block in enumerate(qp.blocks):
        xT = block["c"] + block["G"] @ x + (0.0 if offsets is None else offsets[b])
        e, de, _ = block["residual"](xT, np.zeros(2 * len(block["names"])))
        e, de = np.array(e, dtype=float).ravel(), np.array(de, dtype=float)
        for i in range(len(block["names"])):
            Ei = de[2 * i : 2 * i + 2] @ block["G"]  # e_i(x + d) ~ e_i + Ei d
            facet = normals @ Ei
            scale = np.maximum(np.linalg.norm(facet, axis=1), 1e-300)
            rows.append(facet / scale[:, None])
            upper.append((apothem - normals @ e[2 * i : 2 * i + 2]) / scale)
            scales.append(scale)
            owners.append(cone)
            cone += 1
    m_lin = qp.A.shape[0]
    A = np.vstack(rows + ([qp.A] if m_lin else []))
    uba = np.concatenate(upper + ([qp.uba - qp.A @ x] if m_lin else []))
    lba = np.concatenate([-np.inf * np.ones(_POLYGON_SIDES * cone)] + ([qp.lba - qp.A @ x] if m_lin else []))
    solver = solver_for(A.shape[0])
    H = np.diag(qp.hessian + _proximal(qp.hessian, curved=1e-12))
    sol = solver(h=H, g=qp.hessian * x, a=A, lba=lba, uba=uba, lbx=qp.lbx - x, ubx=qp.ubx - x)
    stats = solver.stats()
    if not stats.get("success", False):
        return x, np.zeros(cone), False, stats.get("return_status")
    d = np.array(sol["x"], dtype=float).ravel()
    lam = np.maximum(np.array(sol["lam_a"], dtype=float).ravel()[: _POLYGON_SIDES * cone], 0.0)
    lam = lam / (np.concatenate(scales) if scales else np.ones(0))
    mu = np.array([np.linalg.norm(lam[_POLYGON_SIDES * c : _POLYGON_SIDES * (c + 1)] @ normals) for c in range(cone)])
    return np.clip(x + d, qp.lbx, qp.ubx), mu, True, stats.get("return_status")


def sequential_qp(
    qp: CondensedQP,
    *,
    x0=None,
    mu0=None,
    offsets=None,
    qp_solver: str = "daqp",
    qp_options: dict | None = None,
    tol: float = 1e-10,
    max_iter: int = 50,
) -> dict:
    """Solve a :class:`CondensedQP` by sequential QP through ``casadi.conic``.

    Parameters
    ----------
    qp : CondensedQP
    x0 : array_like, optional
        Initial scaled variables (default 0).
    mu0 : array_like, optional
        Multipliers of the tolerance constraints at ``x0`` (a warm start).
        Without them a first QP with every disk replaced by its inscribed
        polygon (linearised at ``x0``) supplies the starting point and the
        multipliers, so that the full-step iteration starts inside its
        region of quadratic convergence.
    offsets : sequence of array_like, optional
        Terminal offsets per body (12 each).
    qp_solver : str, default "daqp"
        CasADi conic plugin for the subproblems.
    qp_options : dict, optional
        Plugin options (the plugin is silenced by the caller's defaults).
    tol : float, default 1e-10
        Convergence on the step (scaled variables) and on the constraints.
    max_iter : int, default 50
        Largest number of QP subproblems.

    Returns
    -------
    dict
        ``x``, ``f`` (scaled cost), ``g_terminal`` (the squared residuals
        ``|e|^2`` per tolerance and body), ``g_linear`` (``A x``),
        ``names`` (metric and body of each terminal row), ``lam_x``,
        ``lam_g`` (cone multipliers, then linear rows), ``status``,
        ``success``, ``iterations`` (QP solves, phase 1 included),
        ``solve_time_s``.
    """
    run = _SequentialQP(qp, offsets, qp_solver, qp_options)
    n = qp.hessian.shape[0]
    run.evaluate(np.zeros(n) if x0 is None else np.clip(np.asarray(x0, dtype=float), qp.lbx, qp.ubx))
    if mu0 is not None and run.m_cone:
        run.mu = np.maximum(np.asarray(mu0, dtype=float).ravel()[: run.m_cone], 0.0)
    elif run.m_cone and not run.phase_one():
        return run.finish()
    for it in range(1, max_iter + 1):
        run.solves = it + run.phase1
        if run.step(it, tol):
            break
    return run.finish()


def _plugin_status(qp_solver: str, code) -> str:
    """`` (meaning)`` of a daqp return code, else ``""``."""
    return f" ({DAQP_STATUS[code]})" if qp_solver == "daqp" and code in DAQP_STATUS else ""


class _SequentialQP:
    """The state and the steps of :func:`sequential_qp` on one problem.

    Parameters
    ----------
    qp : CondensedQP
    offsets : sequence of array_like or None
        Terminal offsets per body.
    qp_solver : str
        CasADi conic plugin.
    qp_options : dict or None
        Plugin options.
    """

    def __init__(self, qp: CondensedQP, offsets, qp_solver: str, qp_options: dict | None):
        self.start = time.perf_counter()
        self.qp, self.offsets = qp, offsets
        self.qp_solver, self.qp_options = qp_solver, qp_options
        n = qp.hessian.shape[0]
        self.n = n
        # The proximal term is in the subproblems only (see _proximal).
        self.H0 = np.diag(qp.hessian + _proximal(qp.hessian))
        self.m_cone, self.m_lin = sum(len(block["names"]) for block in qp.blocks), qp.A.shape[0]
        self.solver = self.conic("subproblem", self.m_cone + self.m_lin)
        self.mu = np.zeros(self.m_cone)
        self.lam_lin = np.zeros(self.m_lin)
        self.lam_x = np.zeros(n)
        self.status, self.success = "iteration limit", False
        self.phase1 = 0
        self.solves = 0

    def conic(self, name: str, rows: int):
        """A dense conic solver of the plugin with ``rows`` linear rows."""
        a = ca.DM.ones(rows, self.n).sparsity() if rows else ca.Sparsity(0, self.n)
        return ca.conic(
            name,
            self.qp_solver,
            {"h": ca.DM.ones(self.n, self.n).sparsity(), "a": a},
            dict(self.qp_options or {}, error_on_fail=False),
        )

    def evaluate(self, x: np.ndarray) -> None:
        """Move to ``x``: the cone values and gradients there."""
        self.x = x
        self.values, self.grads, self.names, _ = _cones(self.qp, x, self.offsets)

    def phase_one(self) -> bool:
        """One QP with each disk ``|e| <= 1`` replaced by its inscribed polygon.

        The residuals are linearised at the current point; the answer lands
        near the optimum with usable multipliers, so the SQP then converges
        in a few steps.  When the inscribed QP is infeasible the
        circumscribed one is tried; its infeasibility proves the linearised
        problem infeasible.

        Returns
        -------
        bool
            False when the problem is infeasible (the status says so).
        """
        start_x = self.x
        x, mu, ok, _ = _polygon_start(self.qp, start_x, self.offsets, lambda m: self.conic("polygon", m))
        self.phase1 = 1
        if not ok:
            self.phase1 = 2
            x, mu, ok, code = _polygon_start(
                self.qp, start_x, self.offsets, lambda m: self.conic("polygon", m), inscribed=False
            )
            if not ok:
                self.status = (
                    "infeasible (circumscribed-polygon QP, tolerances linearised at the start: "
                    f"{self.qp_solver} status {code}{_plugin_status(self.qp_solver, code)})"
                )
                self.solves = 2
                return False
        self.mu = mu
        self.evaluate(x)
        return True

    def step(self, it: int, tol: float) -> bool:
        """One full SQP step (exact Hessian of the Lagrangian); True when done.

        Full steps: phase 1 (or the warm start) starts inside the region of
        quadratic convergence of the exact-Hessian iteration.
        """
        qp, x, m_cone = self.qp, self.x, self.m_cone
        _, _, _, curv = _cones(qp, x, self.offsets, self.mu)
        H = self.H0 + (curv if curv is not None else 0.0)
        H = 0.5 * (H + H.T) + 1e-12 * np.eye(self.n)
        # Rows normalised to unit gradient, so that the plugin's feasibility
        # tolerance is a distance in the scaled variables (the raw cone
        # gradients reach 1e3 to 1e6).
        norms = np.maximum(np.linalg.norm(self.grads, axis=1), 1e-300) if m_cone else np.zeros(0)
        A = np.vstack([self.grads / norms[:, None], qp.A]) if self.m_lin else self.grads / norms[:, None]
        uba = np.concatenate([-self.values / norms, qp.uba - qp.A @ x]) if self.m_lin else -self.values / norms
        lba = (
            np.concatenate([-np.inf * np.ones(m_cone), qp.lba - qp.A @ x]) if self.m_lin else -np.inf * np.ones(m_cone)
        )
        sol = self.solver(h=H, g=qp.hessian * x, a=A, lba=lba, uba=uba, lbx=qp.lbx - x, ubx=qp.ubx - x)
        stats = self.solver.stats()
        if not stats.get("success", False):
            code = stats.get("return_status")
            self.status = f"QP subproblem {it} failed: {self.qp_solver} status {code}" + _plugin_status(
                self.qp_solver, code
            )
            return True
        d = np.array(sol["x"], dtype=float).ravel()
        lam_a = np.array(sol["lam_a"], dtype=float).ravel()
        self.mu = np.maximum(lam_a[:m_cone], 0.0) / norms
        self.evaluate(np.clip(x + d, qp.lbx, qp.ubx))
        self.lam_lin = lam_a[m_cone:]
        self.lam_x = np.array(sol["lam_x"], dtype=float).ravel()
        if float(np.max(np.abs(d), initial=0.0)) <= tol and float(np.max(self.values, initial=-1.0)) <= tol:
            self.status, self.success = "Solve_Succeeded", True
            return True
        return False

    def finish(self) -> dict:
        """The result dict of :func:`sequential_qp` at the current point."""
        qp, x = self.qp, self.x
        root1 = math.sqrt(1.0 + _EPS**2)
        squared = (self.values + root1) ** 2 - _EPS**2
        lin = qp.A @ x if qp.A.shape[0] else np.zeros(0)
        return {
            "x": x,
            "f": 0.5 * float(x @ (qp.hessian * x)),
            "g_terminal": squared,
            "g_linear": lin,
            "names": self.names,
            "lam_x": self.lam_x,
            "lam_g": np.concatenate([self.mu, self.lam_lin]),
            "status": self.status,
            "success": self.success,
            "iterations": self.solves,
            "solve_time_s": time.perf_counter() - self.start,
        }
