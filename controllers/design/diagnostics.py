"""Why a solve failed: the one-line :class:`OptimisationError` of the optimiser.

:func:`check` accepts a solve when the solver converged, every terminal
tolerance holds at its point (evaluated on the predictor itself) and every
other row is within its bounds.  Otherwise :func:`failure` names the
tolerance to blame, in this order:

1. a tolerance that cannot be met even alone within the torque bounds and
   the budget (segments mode: a small NLP minimising that residual,
   :func:`best_value`), with the best achievable value;
2. else, with several tolerances, the one closest to feasible once the
   others hold (the one to relax);
3. else the tolerance the last iterate misses most, or "did not converge"
   when the last iterate meets them all.

:func:`phase_hint` adds a note when the control segments last a multiple of
half a spin period.  :func:`verification_error` is the error of a profile
whose truth-model metrics miss a tolerance, :func:`interval_miss` that of a
robust design whose worst case over the burn-time interval misses one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from spinaxis.quantities import METRIC_UNITS

from .errors import OptimisationError
from .problem import DesignProblem
from .solvers import IPOPT_OPTIONS, ipopt_succeeded
from .transcription import Transcription

__all__ = [
    "FEASIBILITY_SLACK",
    "check",
    "failure",
    "constraint_rows",
    "best_value",
    "phase_hint",
    "metric_from_scaled",
    "verification_error",
    "interval_miss",
]

#: Slack on a scaled constraint ``|e|^2 <= 1`` accepted as met by the solver.
FEASIBILITY_SLACK = 1e-6

#: Slack on the other constraint rows (slacks, ordering, budget, lifted).
_ROW_SLACK = 1e-7


def metric_from_scaled(name: str, design_tol: float, value: float) -> float:
    """Physical metric from its squared scaled residual ``|e|^2``.

    Parameters
    ----------
    name : str
        Metric name (:data:`spinaxis.quantities.METRIC_NAMES`).
    design_tol : float
        The design tolerance the residual is scaled by (unit of the metric).
    value : float
        ``|e|^2`` (:func:`~spinaxis.controllers.design.problem.terminal_residuals`).

    Returns
    -------
    float
        The metric, in :data:`spinaxis.quantities.METRIC_UNITS`.
    """
    root = math.sqrt(max(value, 0.0))
    if name == "pointing":
        return math.asin(min(1.0, math.sin(design_tol) * root))
    if name == "nutation":
        return math.atan(math.tan(design_tol) * root)
    return design_tol * root


def constraint_rows(tr: Transcription, out: dict) -> list[tuple[str, str, float]]:
    """Every tolerance at the solver's point, from the predictor itself.

    Not from the lifted variables, which may disagree with the predictor
    when the solve failed.

    Parameters
    ----------
    tr : Transcription
    out : dict
        A :func:`~spinaxis.controllers.design.solvers.solve_transcription` result.

    Returns
    -------
    list of (metric, body label, ``|e|^2``)
    """
    problem = tr.problem
    if not np.all(np.isfinite(out["x"])):
        return [(lab[1], lab[2], math.inf) for lab in tr.labels if lab[0] == "terminal"]
    finals = tr.final_states(tr.physical(out["x"]))
    offsets = out.get("offsets")
    rows = []
    for b, (final, label) in enumerate(zip(finals, problem.labels)):
        if offsets is not None:
            final = final + np.asarray(offsets[b], dtype=float)
        for name, (e1, e2) in problem.residuals(final, b).items():
            rows.append((name, label, float(e1 * e1 + e2 * e2)))
    return rows


def best_value(tr: Transcription, name: str, others: bool = False) -> tuple[float, str, bool]:
    """Smallest achievable ``|e|^2`` of one metric (worst body).

    Within the bounds and the budget, and with the other tolerances met
    when ``others``: the transcription's rows with the chosen tolerance rows
    replaced by ``|e|^2 <= t`` and ``t`` minimised.

    Parameters
    ----------
    tr : Transcription
    name : str
        The metric.
    others : bool, default False
        Keep the other tolerance rows.

    Returns
    -------
    value : float
        Best ``|e|^2`` at the worst body.
    body : str
        Label of that body.
    ok : bool
        Whether the small NLP converged.
    """
    rows = [i for i, lab in enumerate(tr.labels) if lab[0] == "terminal" and lab[1] == name]
    kinds = ("slack", "order", "budget", "lifted")
    keep = [
        i for i, lab in enumerate(tr.labels) if lab[0] in kinds or (others and lab[0] == "terminal" and lab[1] != name)
    ]
    g = tr.nlp["g"]
    t = type(tr.nlp["x"]).sym("t")
    x = ca.vertcat(tr.nlp["x"], t)
    cons = [g[i] for i in keep] + [g[i] - t for i in rows]
    nlp = {"x": x, "f": t, "g": ca.vertcat(*cons), "p": tr.nlp["p"]}
    S = ca.nlpsol("diagnose", "ipopt", nlp, dict(IPOPT_OPTIONS, **{"ipopt.max_iter": 500}))
    lbg = np.r_[tr.lbg[keep], -np.inf * np.ones(len(rows))]
    ubg = np.r_[tr.ubg[keep], np.zeros(len(rows))]
    start = np.r_[tr.x0, float(np.max(np.r_[tr.ubg[rows], 1.0]))]
    sol = S(x0=start, lbx=np.r_[tr.lbx, 0.0], ubx=np.r_[tr.ubx, np.inf], lbg=lbg, ubg=ubg, p=tr.parameters())
    gv = np.array(sol["g"], dtype=float).ravel()[len(keep) :] + float(np.array(sol["x"])[-1, 0])
    worst = int(np.argmax(gv))
    return float(gv[worst]), tr.labels[rows[worst]][2], ipopt_succeeded(S.stats())


def phase_hint(problem: DesignProblem) -> str:
    """Hint when the control segments last a multiple of half a spin period.

    A body-fixed torque held for ``k pi / r0`` turns through ``k`` half
    revolutions: for even ``k`` (whole spin periods) its inertial impulse
    is zero, for odd ``k`` every segment's impulse lies on the same
    inertial line, so a single torquer cannot steer the transverse motion
    in every direction.

    Parameters
    ----------
    problem : DesignProblem

    Returns
    -------
    str
        ``"; note: ..."``, or ``""`` when the segments are not such a multiple.
    """
    if problem.mode != "segments" or problem.r0 == 0.0:
        return ""
    half = math.pi / abs(problem.r0)
    width = problem.duration / problem.segments
    k = round(width / half)
    if k < 1 or abs(width / half - k) >= 0.05:
        return ""
    if k % 2 == 0:
        return (
            f"; note: each segment lasts {width:.4g} s, about {k // 2} spin period(s) ({2 * half:.4g} s), so a "
            "constant body-fixed torque gives almost no inertial impulse: choose another number of segments"
        )
    if len(problem.axes) == 1:
        return (
            f"; note: each segment lasts {width:.4g} s, about {k} half spin period(s) ({half:.4g} s), so the "
            "impulses of a single torquer all lie on one inertial line: choose another number of segments"
        )
    return ""


def check(tr: Transcription, out: dict, stage: str = "") -> None:
    """Accept a solve, or raise the diagnosed :class:`OptimisationError`.

    Parameters
    ----------
    tr : Transcription
    out : dict
        A :func:`~spinaxis.controllers.design.solvers.solve_transcription` result.
    stage : str, optional
        Where the solve happened, for the message (``"in truth-model correction 1"``).

    Raises
    ------
    OptimisationError
        The solver failed, a tolerance is missed, another row is violated,
        or the point is not finite.
    """
    rows = constraint_rows(tr, out)
    feasible = all(v <= 1.0 + FEASIBILITY_SLACK for _, _, v in rows)
    other = [
        lab
        for lab, v, lo, hi in zip(tr.labels, out["g"], tr.lbg, tr.ubg)
        if lab[0] != "terminal" and not (lo - _ROW_SLACK <= v <= hi + _ROW_SLACK)
    ]
    if not out["success"] or not feasible or other or not np.all(np.isfinite(out["x"])):
        raise failure(tr, out, stage)


def failure(tr: Transcription, out: dict, stage: str = "") -> OptimisationError:
    """The diagnosed error of a failed solve (module notes), with the phase hint.

    Parameters
    ----------
    tr : Transcription
    out : dict
        The failed solve.
    stage : str, optional
        Where the solve happened, for the message.

    Returns
    -------
    OptimisationError
        One line naming the solver status and, when known, the tolerance.
    """
    diagnosis = _Diagnosis(tr, out, stage)
    error = diagnosis.error()
    hint = phase_hint(tr.problem)
    if hint and error.tolerance is not None:
        return OptimisationError(str(error) + hint, status=error.status, tolerance=error.tolerance, best=error.best)
    return error


@dataclass
class _Diagnosis:
    """The steps of :func:`failure`, on one failed solve."""

    tr: Transcription
    out: dict
    stage: str = ""

    def __post_init__(self) -> None:
        problem = self.tr.problem
        self.rows = constraint_rows(self.tr, self.out)
        self.names = list(dict.fromkeys(r[0] for r in self.rows))
        self.limits = f"max_torque = {list(problem.max_torque)} N m on axes {list(problem.axes)}"
        if problem.impulse_budget is not None:
            self.limits += f", impulse_budget = {problem.impulse_budget:g} N m s"
        where = f" {self.stage}" if self.stage else ""
        self.head = f"optimisation failed{where} ({self.out['solver']} status {self.out['status']})"

    def error(self) -> OptimisationError:
        """The first diagnosis that applies (module notes)."""
        if not self.rows:
            return OptimisationError(f"{self.head}; no terminal tolerance is set", status=self.out["status"])
        if self.tr.problem.mode == "segments":
            found = self._infeasible_alone() or self._infeasible_together()
            if found is not None:
                return found
        return self._last_iterate()

    def _error(self, name: str, text: str, best: float | None = None) -> OptimisationError:
        return OptimisationError(f"{self.head}: {text}", status=self.out["status"], tolerance=name, best=best)

    def _tolerance(self, name: str) -> str:
        return f"the {name} tolerance {self.tr.problem.tolerances[name]:g} {METRIC_UNITS[name]}"

    def _physical(self, name: str, scaled: float) -> float:
        return metric_from_scaled(name, self.tr.problem.design_tolerances[name], scaled)

    def _value(self, name: str, scaled: float) -> str:
        return f"{self._physical(name, scaled):.3g} {METRIC_UNITS[name]}"

    def _missed(self, others: bool) -> list[tuple[float, str, str]]:
        """``(best |e|^2, metric, body)`` of every metric that cannot reach 1."""
        missed = []
        for name in self.names:
            best, body, ok = best_value(self.tr, name, others=others)
            if ok and best > 1.0 + FEASIBILITY_SLACK:
                missed.append((best, name, body))
        return missed

    def _infeasible_alone(self) -> OptimisationError | None:
        missed = self._missed(others=False)
        if not missed:
            return None
        best, name, body = max(missed)
        return self._error(
            name,
            f"{self._tolerance(name)} cannot be met{_on(body)} with {self.limits}; "
            f"the best achievable {name} is {self._value(name, best)}",
            self._physical(name, best),
        )

    def _infeasible_together(self) -> OptimisationError | None:
        # Each is feasible alone: name the one that is closest to feasible
        # once the others hold (the one to relax).
        if len(self.names) < 2:
            return None
        missed = self._missed(others=True)
        if not missed:
            return None
        best, name, body = min(missed)
        rest = ", ".join(n for n in self.names if n != name)
        return self._error(
            name,
            f"{self._tolerance(name)} cannot be met together with the {rest} tolerance(s){_on(body)} with "
            f"{self.limits}; with those met, the best achievable {name} is {self._value(name, best)}",
            self._physical(name, best),
        )

    def _last_iterate(self) -> OptimisationError:
        name, body, value = max(self.rows, key=lambda r: r[2])
        if value > 1.0 + FEASIBILITY_SLACK:
            together = " together with the other tolerances" if len(self.names) > 1 else ""
            return self._error(
                name,
                f"{self._tolerance(name)} could not be met{together}{_on(body)} with {self.limits} "
                f"(the last iterate has {name} {self._value(name, value)})",
            )
        return OptimisationError(
            f"{self.head}: the solver did not converge, although the last iterate meets every tolerance "
            f"(tightest: {name}{_on(body)}); try a warm start, other segments or pulses, or looser tolerances",
            status=self.out["status"],
        )


def _on(body: str) -> str:
    """`` for the <body> body`` unless it is the nominal one."""
    return "" if body == "nominal" else f" for the {body} body"


def verification_error(problem: DesignProblem, miss, predicted, status: str, used: int, result) -> OptimisationError:
    """The error of a profile whose truth-model metrics miss a tolerance.

    Parameters
    ----------
    problem : DesignProblem
    miss : tuple
        ``(ratio, metric, body label, verified value)``, the worst miss.
    predicted : sequence of TerminalMetrics
        Closed-form metrics per body.
    status : str
        Solver status of the last solve.
    used : int
        Truth-model corrections made.
    result : OptimisationResult
        The partial result, attached to the error.

    Returns
    -------
    OptimisationError
        With status ``"verification_failed"``.
    """
    _, name, label, value = miss
    unit = METRIC_UNITS[name]
    return OptimisationError(
        f"optimisation failed (truth-model check after {used} correction(s), solver status "
        f"{status}): the {name} tolerance {problem.tolerances[name]:g} {unit} is not met on the "
        f"truth model{_on(label)} (verified {value:.3g} {unit}, "
        f"predicted {predicted[problem.labels.index(label)][name]:.3g} "
        f"{unit}); raise control.margin or relax the tolerance",
        status="verification_failed",
        tolerance=name,
        result=result,
    )


def interval_miss(result):
    """The error of a robust design whose worst case over the burn-time interval misses a tolerance.

    Parameters
    ----------
    result : OptimisationResult

    Returns
    -------
    OptimisationError or None
        Naming the metric most over its tolerance, its worst value and the
        burn-time error where it occurs (exit status 3 on the command
        line); None when the interval is not checked or meets the tolerances.
    """
    interval = result.interval
    if interval is None or interval.met:
        return None
    name, value, tol = interval.misses[0]
    where = interval.worst(name)
    return OptimisationError(
        f"the robust design misses the {name} tolerance {tol:.3g} {METRIC_UNITS[name]} over the burn-time "
        f"interval: worst {name} {value:.3g} {METRIC_UNITS[name]} at a burn-time error of "
        f"{where['burn_time']:+.3%} (t = {where['time']:.4g} s)",
        status=result.status,
        tolerance=name,
        result=result,
        best=value,
    )
