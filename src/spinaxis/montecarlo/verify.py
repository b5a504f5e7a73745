"""Truth spot-check: a few cases of a study re-run on the nonlinear truth model.

``verify=K`` picks ``K`` cases with a stream of their own
(:func:`verify_indices`), propagates each with
:func:`spinaxis.truth.propagate_schedule` (:func:`truth_case`; the burning
truth of docs/theory/burn.md with ``[propulsion]``) and reports, per metric,
the largest difference from the closed form together with the error it
predicts: the small-angle error, second order in the attitude excursion
(docs/theory/seed-model.md, "Accuracy to expect against the truth model"),
plus, where the burn predictor ran, its truncation at the study's settings
(:data:`~spinaxis.montecarlo.motor.PREDICTOR_ACCURACY`).  The report is a
:class:`VerifyReport`, whose :meth:`~VerifyReport.to_dict` is the ``verify``
block of ``stats.json``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ..errors import ModelError
from ..progress import Progress, report
from ..quantities import METRIC_NAMES
from ..trajectory import metrics_from_state
from .executor import Executor, LocalExecutor
from .motor import PREDICTOR_ACCURACY, end_body
from .plan import Plan, check_integer
from .sampling import case_scalars


class Cases(Protocol):
    """What the truth spot-check reads of a Monte Carlo result
    (:class:`~spinaxis.montecarlo.result.MonteCarloResult`)."""

    plan: Plan
    metrics: dict


__all__ = [
    "VERIFY_SAMPLES",
    "TruthCase",
    "MetricCheck",
    "VerifyReport",
    "verify_indices",
    "truth_case",
    "verify_cases",
]

#: Samples of the truth trajectory used to measure the small-angle scale.
VERIFY_SAMPLES = 401

#: Entropy tag that separates the stream choosing the verified cases from
#: the chunk streams.
_VERIFY_TAG = 0x5645524946


def verify_indices(plan: Plan, count: int) -> list[int]:
    """The cases chosen for the truth spot-check (deterministic in the seed).

    Parameters
    ----------
    plan : Plan
        The study.
    count : int
        Number of cases wanted (at most ``plan.cases`` are returned).

    Returns
    -------
    list of int
        Sorted distinct case numbers, drawn from a stream separate from the
        chunk streams.
    """
    count = min(check_integer(count, "verify", 0), plan.cases)
    rng = np.random.default_rng(np.random.SeedSequence([plan.seed, _VERIFY_TAG]))
    return sorted(int(k) for k in rng.choice(plan.cases, size=count, replace=False))


@dataclass(frozen=True)
class TruthCase:
    """One case of a study on the truth model.

    Parameters
    ----------
    case : int
        Case number.
    metrics : dict of str to float
        Truth terminal metrics (:data:`spinaxis.quantities.METRIC_UNITS`).
    angle_scale : float
        ``eps = max_t |Gamma(t)|``, the largest attitude excursion on
        :data:`VERIFY_SAMPLES` samples, rad.
    rate_scale : float
        ``max_t |(p, q)| / |r0|``, rad.
    dv3 : float
        Axial velocity gained, m/s.
    r0 : float
        Magnitude of the initial spin rate, rad/s.
    accuracy : tuple of 2 float, default (0, 0)
        Truncation of the closed form beyond the small-angle error, as
        fractions of the motion of the rates and of the attitude: the burn
        predictor's :data:`~spinaxis.montecarlo.motor.PREDICTOR_ACCURACY`,
        zero for the constant-mass closed form (exact to round-off).
    """

    case: int
    metrics: dict[str, float]
    angle_scale: float
    rate_scale: float
    dv3: float
    r0: float
    accuracy: tuple[float, float] = (0.0, 0.0)

    def expected_error(self) -> dict[str, float]:
        """Error of the small-angle closed form predicted for this case.

        The closed form drops terms of second order in the attitude excursion
        ``eps`` (docs/theory/seed-model.md, "Accuracy to expect against the
        truth model": the angles agree to second order, and the axial
        velocity lacks the cosine loss).  With ``eps``
        the larger of the angle and rate scales: angles and nutation
        ``eps^2`` rad; coning ``|r0| eps^2`` rad/s; drift ``|dv3| eps^2`` m/s
        (a second-order tilt of the thrust, integrated); vpe ``eps^2`` rad
        (drift error over ``dv3``).  The truncation ``accuracy = (a_r,
        a_g)`` adds ``a_r`` times the rate scale to coning (times ``|r0|``)
        and nutation, and ``a_g`` times the angle scale to pointing, vpe and
        drift (times ``|dv3|``: an attitude error tilts the thrust).

        Returns
        -------
        dict of str to float
            Metric -> predicted error, in the metric's unit.
        """
        eps2 = max(self.angle_scale, self.rate_scale) ** 2
        rates = eps2 + self.accuracy[0] * self.rate_scale
        attitude = eps2 + self.accuracy[1] * self.angle_scale
        return {
            "coning": self.r0 * rates,
            "nutation": rates,
            "pointing": attitude,
            "drift": abs(self.dv3) * attitude,
            "vpe": attitude,
        }


def truth_case(plan: Plan, index: int, rtol: float = 1e-10, atol: float = 1e-12) -> TruthCase:
    """Terminal metrics of one case on the nonlinear truth model.

    With a motor the truth integrates the burn (docs/theory/burn.md), and the nutation is
    measured with the inertias at ``t = duration``
    (:func:`~spinaxis.montecarlo.motor.end_body`), as in the study.

    Parameters
    ----------
    plan : Plan
        The study.
    index : int
        Case number.
    rtol, atol : float
        Tolerances of :func:`spinaxis.truth.propagate_schedule` (DOP853).

    Returns
    -------
    TruthCase
    """
    from .. import truth

    state0, body5, schedule, burn = case_scalars(plan, index)
    t_eval = np.linspace(0.0, plan.duration, VERIFY_SAMPLES)
    states = truth.propagate_schedule(state0, body5, schedule, t_eval, rtol=rtol, atol=atol, burn=burn).stack()
    values = metrics_from_state(states[0], states[-1], end_body(body5, burn, plan.duration))
    r0 = abs(float(state0[2]))
    return TruthCase(
        case=int(index),
        metrics={name: float(values[name]) for name in METRIC_NAMES},
        angle_scale=float(np.max(np.hypot(states[:, 3], states[:, 4]))),
        rate_scale=float(np.max(np.hypot(states[:, 0], states[:, 1])) / r0) if r0 > 0 else math.inf,
        dv3=float(states[-1, 8] - states[0, 8]),
        r0=r0,
        accuracy=PREDICTOR_ACCURACY if plan.changing else (0.0, 0.0),
    )


def _ratio(diff: float, scale: float) -> float:
    """``diff / |scale|``; 0 when both vanish, infinite for a difference over a zero (or NaN) scale."""
    if abs(scale) > 0:
        return diff / abs(scale)
    return 0.0 if diff == 0 else math.inf


@dataclass(frozen=True)
class MetricCheck:
    """Closed form against truth for one metric, over the checked cases.

    Parameters
    ----------
    max_abs_difference : float
        Largest ``|closed - truth|``, unit of the metric.
    max_rel_difference : float
        Largest ``|closed - truth| / |truth|``.
    expected : float
        Largest predicted small-angle error (:meth:`TruthCase.expected_error`),
        unit of the metric.
    ratio : float
        Largest ``difference / expected``: order one or less when the closed
        form is as accurate as the theory says.
    worst_case : int
        Case with the largest absolute difference.
    """

    max_abs_difference: float
    max_rel_difference: float
    expected: float
    ratio: float
    worst_case: int

    @classmethod
    def compare(cls, name: str, closed: np.ndarray, runs: list[TruthCase]) -> MetricCheck:
        """The check of metric ``name`` over the truth runs.

        Parameters
        ----------
        name : str
            Metric name.
        closed : ndarray, shape (cases,)
            The closed-form metric of every case of the study.
        runs : list of TruthCase
            The truth runs (at least one).

        Returns
        -------
        MetricCheck
        """
        diffs, rels, expected, ratios = [], [], [], []
        for run in runs:
            truth_value = run.metrics[name]
            diff = abs(float(closed[run.case]) - truth_value)
            bound = run.expected_error()[name]
            diffs.append(diff)
            rels.append(_ratio(diff, truth_value))
            expected.append(bound)
            ratios.append(_ratio(diff, bound))
        return cls(max(diffs), max(rels), max(expected), max(ratios), runs[int(np.argmax(diffs))].case)


@dataclass(frozen=True)
class VerifyReport:
    """The truth spot-check of a study.

    Parameters
    ----------
    cases : tuple of int
        The checked case numbers (:func:`verify_indices`).
    metrics : dict of str to MetricCheck
        One check per metric, in :data:`spinaxis.quantities.METRIC_NAMES`
        order; empty when no case was checked.
    truth_s_per_case : float
        Wall time of one truth run, s.
    """

    cases: tuple[int, ...]
    metrics: dict[str, MetricCheck]
    truth_s_per_case: float

    def metric(self, name: str) -> MetricCheck:
        """The check of one metric.

        Parameters
        ----------
        name : str
            Metric name, e.g. ``"vpe"``.

        Returns
        -------
        MetricCheck

        Raises
        ------
        ModelError
            If the metric was not checked.
        """
        if name not in self.metrics:
            raise ModelError(f"metric: {name!r} was not checked; checked: {', '.join(self.metrics) or 'none'}")
        return self.metrics[name]

    @property
    def worst_ratio(self) -> float:
        """Largest ``difference / expected`` over the metrics (0 if none)."""
        return max((check.ratio for check in self.metrics.values()), default=0.0)

    def to_dict(self) -> dict[str, Any]:
        """The ``verify`` block of ``stats.json``.

        Returns
        -------
        dict
            ``cases``; ``max_abs_difference``, ``max_rel_difference``,
            ``expected``, ``ratio``, ``worst_case``, each metric -> value;
            ``truth_s_per_case``.
        """
        out: dict[str, Any] = {"cases": list(self.cases)}
        for key in ("max_abs_difference", "max_rel_difference", "expected", "ratio", "worst_case"):
            out[key] = {name: getattr(check, key) for name, check in self.metrics.items()}
        out["truth_s_per_case"] = self.truth_s_per_case
        return out


def _truth_runs(plan: Plan, indices: list[int], executor: Executor, progress: Progress | None) -> list[TruthCase]:
    """:func:`truth_case` of every index on the executor, in index order."""
    runs: list[TruthCase | None] = [None] * len(indices)
    report(progress, "verify", 0, len(indices))
    done = 0
    for position, run in executor.map(truth_case, [(plan, k) for k in indices]):
        runs[position] = run
        done += 1
        report(progress, "verify", done, len(indices))
    return runs


def verify_cases(
    result: Cases,
    count: int,
    *,
    progress: Progress | None = None,
    executor: Executor | None = None,
) -> VerifyReport:
    """Re-run ``count`` cases of a result on the truth model and compare.

    Parameters
    ----------
    result : MonteCarloResult
        Closed-form study to check.
    count : int
        Number of cases (chosen by :func:`verify_indices`).
    progress : callable, optional
        ``progress("verify", done, total)`` after each truth run.
    executor : Executor, optional
        Runs the truth runs as independent tasks (default: one thread in
        this process).

    Returns
    -------
    VerifyReport
    """
    plan = result.plan
    indices = verify_indices(plan, count)
    t_start = time.perf_counter()
    runs = _truth_runs(plan, indices, executor or LocalExecutor(), progress)
    elapsed = time.perf_counter() - t_start
    checks = {name: MetricCheck.compare(name, result.metrics[name], runs) for name in METRIC_NAMES} if runs else {}
    return VerifyReport(tuple(indices), checks, elapsed / max(1, len(indices)))
