"""Robustness to the burn time: what a robust design achieves as the dispersion grows.

A solid motor's burn time varies with its grain temperature at constant
total impulse (docs/theory/burn.md, "The equations of motion of a burning
body": burn-time dispersion), and a profile designed for
the nominal burn keeps little of its reduction when the burn ends earlier
or later.  ``[control.robust] burn_time`` holds the tolerances at burn-time
errors sampled across ``+-level`` sigma, finer than the nutation phase at
burnout turns (:func:`~spinaxis.controllers.design.problem.burn_time_samples`),
each checked at its own burnout and at the end of its horizon, and the
verification flies the design between the samples too
(:func:`~spinaxis.controllers.design.verification.interval_check`).

:func:`burn_time_trade` runs that robust design for several dispersions
and collects, per dispersion, a :class:`TradePoint`: whether the requested
tolerances are met over the whole interval, the worst coning and drift
over it on the truth model, the effort and the effort of the nominal
design.  Where a tolerance cannot be met, the point keeps the error (which
names the tolerance and the best achievable value) and the design is
repeated with that tolerance relaxed to the best achievable value, so that
the point still says what a robust design achieves and at what effort.  A
design that holds its tolerances at the burn-time samples but misses one
between them (by a few per cent, docs/guide/burn.md) is reported as it is,
with that miss as its last failure.  The effort of points whose tolerances
were relaxed differently is not comparable from one point to the next.
A wider interval contains the narrower ones, so the best worst case grows
with the dispersion (docs/guide/burn.md, "Robust over the burn-time interval").

Call it from a notebook or a script::

    from spinaxis import default_scenario
    from spinaxis.controllers.design.robustness import burn_time_trade
    from spinaxis.controllers.design.plots import trade_figure

    points = burn_time_trade(default_scenario())          # 0.1 %, 0.3 %, 1 %, 3 %
    trade_figure(points, "trade.png")
    [p.to_dict() for p in points]                         # the table
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from spinaxis.errors import ScenarioError
from spinaxis.progress import Progress, report
from spinaxis.scenario import Scenario

from .diagnostics import interval_miss
from .errors import OptimisationError
from .optimise import OptimisationResult, optimise
from .problem import COST_UNITS, design_problem

__all__ = [
    "TRADE_DISPERSIONS",
    "RELAX_FACTOR",
    "BurnComparison",
    "TradeFailure",
    "TradePoint",
    "burn_comparison",
    "burn_time_trade",
    "evaluate_nominal",
]

#: Relative 1-sigma burn-time dispersions of the default trade study.
TRADE_DISPERSIONS = (0.001, 0.003, 0.01, 0.03)
#: A tolerance that cannot be met is relaxed to its best achievable value
#: times this factor (and divided by ``1 - margin``) for the next attempt.
RELAX_FACTOR = 1.05


@dataclass(frozen=True)
class TradeFailure:
    """One tolerance a robust design could not meet.

    Attributes
    ----------
    tolerance : str or None
        The metric the error names.
    requested : float or None
        The tolerance asked for, in the metric's unit.
    best : float or None
        The best achievable value the error gives (the worst truth-model
        value for a truth-model miss, at the cases or over the burn-time
        interval), in the metric's unit.
    message : str
        The one-line error.
    """

    tolerance: str | None
    requested: float | None
    best: float | None
    message: str

    def to_dict(self) -> dict[str, Any]:
        """The failure as plain values.

        Returns
        -------
        dict
            ``tolerance``, ``requested``, ``best`` and ``message``.
        """
        return {"tolerance": self.tolerance, "requested": self.requested, "best": self.best, "message": self.message}


@dataclass(frozen=True)
class TradePoint:
    """What a robust design achieves at one burn-time dispersion.

    Attributes
    ----------
    dispersion : float
        Relative 1-sigma burn-time dispersion.
    level : float
        Sigma level of the corners.
    burnouts : tuple of 2 float
        Burnout of the early and the late corner, s.
    met : bool
        True when the requested tolerances hold on the truth model at every
        case and across the burn-time interval.
    requested : dict
        The tolerances asked for, ``{metric: value}``.
    tolerances : dict
        The tolerances of the reported design: the requested ones, or the
        relaxed ones after a failure (empty when no design was found).
    coning : float or None
        Worst truth-model coning over the cases and the burn-time interval,
        rad/s (None without a design).
    drift : float or None
        Worst truth-model drift over the cases and the interval, m/s.
    pointing : float or None
        Worst truth-model pointing over the cases and the interval, rad.
    cost : float or None
        Cost of the design (effort in N^2 m^2 s, or impulse in N m s).
    nominal_cost : float or None
        Cost of the design for the nominal burn alone, same unit.
    cost_kind : str
        ``"effort"`` or ``"fuel"``.
    cost_unit : str
        Unit of :attr:`cost` (:data:`~spinaxis.controllers.design.problem.COST_UNITS`).
    failures : tuple of TradeFailure
        The tolerances that could not be met, in the order they failed.
    result : OptimisationResult or None
        The reported design (not compared).
    """

    dispersion: float
    level: float
    burnouts: tuple[float, float]
    met: bool
    requested: dict
    tolerances: dict
    coning: float | None
    drift: float | None
    pointing: float | None
    cost: float | None
    nominal_cost: float | None
    cost_kind: str
    cost_unit: str
    failures: tuple[TradeFailure, ...] = ()
    result: OptimisationResult | None = field(default=None, compare=False, repr=False)

    @property
    def robustness_cost(self) -> float | None:
        """:attr:`cost` over :attr:`nominal_cost` (None when either is missing)."""
        if self.cost is None or not self.nominal_cost:
            return None
        return self.cost / self.nominal_cost

    def to_dict(self) -> dict[str, Any]:
        """The point as plain values (one row of the trade table).

        Returns
        -------
        dict
            Every attribute but :attr:`result`, plus ``robustness_cost``.
        """
        return {
            "dispersion": self.dispersion,
            "level": self.level,
            "burnouts": list(self.burnouts),
            "met": self.met,
            "requested": dict(self.requested),
            "tolerances": dict(self.tolerances),
            "coning": self.coning,
            "drift": self.drift,
            "pointing": self.pointing,
            "cost": self.cost,
            "nominal_cost": self.nominal_cost,
            "robustness_cost": self.robustness_cost,
            "cost_kind": self.cost_kind,
            "cost_unit": self.cost_unit,
            "failures": [f.to_dict() for f in self.failures],
        }


def burn_time_trade(
    scenario: Scenario,
    dispersions: Sequence[float] = TRADE_DISPERSIONS,
    *,
    level: float = 3.0,
    attempts: int = 3,
    progress: Progress | None = None,
    **control: Any,
) -> list[TradePoint]:
    """Robust designs for several burn-time dispersions (the trade study).

    Parameters
    ----------
    scenario : Scenario
        A scenario with ``[propulsion]``; its ``[control]`` section (or the
        defaults) sets the tolerances, segments and bounds.  Other
        ``[control.robust]`` dispersions (inertia) are kept and combined.
    dispersions : sequence of float, default :data:`TRADE_DISPERSIONS`
        Relative 1-sigma burn-time dispersions (each > 0, ``level *
        dispersion < 1``).
    level : float, default 3.0
        Sigma level of the corners.
    attempts : int, default 3
        Designs with relaxed tolerances tried after a failure, per point.
    progress : callable, optional
        ``progress("trade", done, total)`` after each dispersion.
    **control
        Keys of ``[control]`` for every design (``segments``, ``solver``,
        ``terminal``...).

    Returns
    -------
    list of TradePoint
        One per dispersion, in the given order.

    Raises
    ------
    ScenarioError
        No ``[propulsion]`` (``propulsion``), an empty list of dispersions,
        or a bad dispersion (``control.robust.burn_time``).
    """
    if scenario.propulsion is None:
        raise ScenarioError("propulsion", "the burn-time trade study needs a burn: the scenario has no [propulsion]")
    if not len(dispersions):
        raise ScenarioError("control.robust.burn_time", "the trade study needs at least one dispersion")
    base = design_problem(scenario, **control)
    robust = {} if base.settings.robust is None else base.settings.robust.model_dump()
    points = []
    for k, dispersion in enumerate(dispersions):
        if not float(dispersion) > 0.0:
            raise ScenarioError("control.robust.burn_time", f"each dispersion must be > 0, got {dispersion!r}")
        settings = {**robust, "burn_time": float(dispersion), "level": float(level)}
        points.append(_point(scenario, settings, base, attempts, control))
        report(progress, "trade", k + 1, len(dispersions))
    return points


def _point(scenario: Scenario, robust: dict, base, attempts: int, control: dict) -> TradePoint:
    """One dispersion: the robust design, relaxing a tolerance after each failure."""
    requested = dict(base.tolerances)
    tolerances = dict(requested)
    failures: list[TradeFailure] = []
    result = None
    for _ in range(attempts + 1):
        try:
            attempt = optimise(scenario, **{**control, "robust": robust, "terminal": tolerances})
        except OptimisationError as exc:
            missed = exc
        else:
            result, missed = attempt, interval_miss(attempt)
            if missed is not None:
                # Held at the samples, missed between them: reported as it is, not designed again.
                failures.append(_failure(missed, requested))
            break
        failures.append(_failure(missed, requested))
        relaxed = _relaxed(tolerances, missed, base.margin)
        if relaxed is None:
            break
        tolerances = relaxed
    if result is not None:
        tolerances = dict(result.problem.tolerances)
    motor = scenario.propulsion
    burnouts = tuple(motor.with_burn_time(s * robust["level"] * robust["burn_time"]).burnout for s in (-1.0, 1.0))
    worst = None if result is None else result.worst_verified
    return TradePoint(
        dispersion=robust["burn_time"],
        level=robust["level"],
        burnouts=burnouts,
        met=result is not None and not failures and result.met is not False,
        requested=requested,
        tolerances={} if result is None else dict(tolerances),
        coning=None if worst is None else worst.coning,
        drift=None if worst is None else worst.drift,
        pointing=None if worst is None else worst.pointing,
        cost=None if result is None else result.cost,
        nominal_cost=None if result is None else result.nominal_cost,
        cost_kind=base.cost,
        cost_unit=COST_UNITS[base.cost],
        failures=tuple(failures),
        result=result,
    )


def _best(exc: OptimisationError) -> float | None:
    """The best achievable value an error gives, or the worst truth-model value of a truth-model miss."""
    if exc.best is None and exc.result is not None and exc.tolerance is not None:
        return exc.result.worst_verified[exc.tolerance]
    return exc.best


def _failure(exc: OptimisationError, requested: dict) -> TradeFailure:
    """The failure of one attempt, with the best value it reports (the worst value of an interval miss)."""
    return TradeFailure(exc.tolerance, requested.get(exc.tolerance), _best(exc), str(exc))


def _relaxed(tolerances: dict, exc: OptimisationError, margin: float) -> dict | None:
    """The tolerances with the one that failed set just above its best value (None: nothing to relax)."""
    name, best = exc.tolerance, _best(exc)
    if name is None or name not in tolerances or best is None or not best > 0.0:
        return None
    value = max(best * RELAX_FACTOR / (1.0 - margin), tolerances[name] * RELAX_FACTOR)
    if name in ("pointing", "nutation"):
        value = min(value, 1.5)  # the section requires angles below pi/2
    return {**tolerances, name: value}


@dataclass(frozen=True)
class BurnComparison:
    """Three designs of one burn, each flown on the burning truth model across the burn-time interval.

    Attributes
    ----------
    designs : tuple of str
        ``"constant-mass design"`` (designed on
        :func:`spinaxis.propulsion.constant_mass` of the scenario),
        ``"burn-aware design"`` (the nominal design on the burn) and
        ``"robust design"`` (the best robust design of the burn-time
        interval, :func:`burn_time_trade` at one dispersion).
    nominal : dict
        ``{design: TerminalMetrics}`` at the nominal burn.
    intervals : dict
        ``{design: IntervalCheck}`` across ``+-level`` sigma of burn time
        (:func:`~spinaxis.controllers.design.verification.interval_check`).
    worst_metrics : dict
        ``{design: TerminalMetrics}``: the largest value of each metric over
        the interval (for the robust design, over its samples too).
    runs : dict
        ``{label: Trajectory}`` of the nominal burn on the truth model:
        uncontrolled and each design.
    tolerances : dict
        ``{metric: tolerance}`` requested.
    robust : TradePoint
        The robust design's point: its relaxed tolerances and failures.
    dispersion, level : float
        The burn-time dispersion (relative 1-sigma) and the interval's level.
    effort : dict
        ``{design: cost}`` in the problem's cost unit.
    tail_off : tuple of 2 float
        Start and end of the nominal tail-off, s.
    """

    designs: tuple
    nominal: dict
    intervals: dict
    worst_metrics: dict
    runs: dict
    tolerances: dict
    robust: TradePoint
    dispersion: float
    level: float
    effort: dict
    tail_off: tuple

    def worst(self, design: str, name: str) -> float:
        """Largest value of metric ``name`` of a design over the burn-time interval.

        Parameters
        ----------
        design : str
            One of :attr:`designs`.
        name : str
            A metric name (``"coning"``, ``"drift"``...).

        Returns
        -------
        float
        """
        return float(self.worst_metrics[design][name])

    def met(self, design: str) -> bool:
        """Whether a design meets the requested coning and drift tolerances over the whole interval.

        Parameters
        ----------
        design : str
            One of :attr:`designs`.

        Returns
        -------
        bool
        """
        return all(self.worst(design, k) <= self.tolerances[k] for k in ("coning", "drift") if k in self.tolerances)

    def curves(self) -> dict:
        """Coning and drift of each design against the burn-time error (the interval figure's data).

        Returns
        -------
        dict
            ``{design: {"burn_time": [...], "coning": [...], "drift": [...]}}``:
            relative errors and the worse value of each error's burnout and
            end of horizon, rad/s and m/s (:meth:`IntervalCheck.curve`).
        """
        out = {}
        for design, check in self.intervals.items():
            errors, coning = check.curve("coning")
            _, drift = check.curve("drift")
            out[design] = {"burn_time": errors.tolist(), "coning": coning.tolist(), "drift": drift.tolist()}
        return out

    def to_dict(self) -> dict[str, Any]:
        """Plain values (no trajectories).

        Returns
        -------
        dict
            ``designs``, ``nominal`` and ``worst`` (metric dicts per design),
            ``met`` (per design), ``curves`` (:meth:`curves`),
            ``tolerances``, ``robust`` (:meth:`TradePoint.to_dict`),
            ``dispersion``, ``level``, ``effort`` and ``tail_off``.
        """
        return {
            "designs": list(self.designs),
            "nominal": {k: v.to_dict() for k, v in self.nominal.items()},
            "worst": {k: v.to_dict() for k, v in self.worst_metrics.items()},
            "met": {k: self.met(k) for k in self.designs},
            "curves": self.curves(),
            "tolerances": dict(self.tolerances),
            "robust": self.robust.to_dict(),
            "dispersion": self.dispersion,
            "level": self.level,
            "effort": dict(self.effort),
            "tail_off": list(self.tail_off),
        }


def burn_comparison(
    scenario: Scenario,
    nominal: OptimisationResult | None = None,
    *,
    dispersion: float = 0.01,
    level: float = 3.0,
    point: TradePoint | None = None,
) -> BurnComparison:
    """What the burn changes for a design: constant-mass, burn-aware and robust designs on the burning truth.

    Every design is flown on the truth model across ``+-level`` sigma of
    burn time (:func:`~spinaxis.controllers.design.verification.interval_check`);
    the robust one is the best robust design of that interval
    (:func:`burn_time_trade`, its tolerances relaxed where they cannot be met).

    Parameters
    ----------
    scenario : Scenario
        A scenario with ``[propulsion]``.
    nominal : OptimisationResult, optional
        Its burn-aware design, when already computed.
    dispersion : float, default 0.01
        Relative 1-sigma burn-time dispersion.
    level : float, default 3.0
        Sigma level of the interval.
    point : TradePoint, optional
        The robust design's point (:func:`burn_time_trade` of ``scenario``
        at ``dispersion`` and ``level``), when already computed.

    Returns
    -------
    BurnComparison

    Raises
    ------
    ScenarioError
        Without ``[propulsion]``, or a ``point`` of another dispersion or
        level (``control.robust.burn_time``).
    OptimisationError
        No robust design was found.
    """
    from spinaxis.propulsion import constant_mass
    from spinaxis.simulate import simulate

    from .verification import compare_trajectories, controlled_scenario, interval_check

    if scenario.propulsion is None:
        raise ScenarioError("propulsion", "comparing designs on a burn needs a burn: the scenario has no [propulsion]")
    if point is None:
        point = burn_time_trade(scenario, (dispersion,), level=level)[0]
    elif (point.dispersion, point.level) != (float(dispersion), float(level)):
        raise ScenarioError(
            "control.robust.burn_time",
            f"the robust point is at {point.dispersion!r} ({point.level!r} sigma), "
            f"not {dispersion!r} ({level!r} sigma)",
        )
    if point.result is None:
        raise OptimisationError(
            "no robust design of the burn-time interval: " + "; ".join(f.message for f in point.failures)
        )
    robust = point.result
    designs = {
        "constant-mass design": optimise(constant_mass(scenario)),
        "burn-aware design": nominal if nominal is not None else optimise(scenario),
        "robust design": robust,
    }
    # The robust design carries its own check of the same interval: it is not flown again.
    intervals = {
        name: robust.interval if result is robust else interval_check(robust.problem, result.profile)
        for name, result in designs.items()
    }
    at_nominal = evaluate_nominal(scenario, designs)
    worst = {name: check.worst_metrics for name, check in intervals.items()}
    worst["robust design"] = robust.worst_verified
    _, uncontrolled = compare_trajectories(scenario, designs["burn-aware design"])
    runs = {"uncontrolled": uncontrolled}
    for name, result in designs.items():
        runs[name] = simulate(controlled_scenario(scenario, result), model="numeric")
    times = scenario.propulsion.times
    problem = design_problem(scenario)
    return BurnComparison(
        designs=tuple(designs),
        nominal=at_nominal,
        intervals=intervals,
        worst_metrics=worst,
        runs=runs,
        tolerances=dict(problem.tolerances),
        robust=point,
        dispersion=float(dispersion),
        level=float(level),
        effort={name: float(result.cost) for name, result in designs.items()},
        tail_off=(float(times[-2]), float(times[-1])),
    )


def evaluate_nominal(scenario: Scenario, designs: dict) -> dict:
    """Truth-model terminal metrics of each design at the nominal burn.

    Parameters
    ----------
    scenario : Scenario
        A scenario with ``[propulsion]``.
    designs : dict
        ``{name: OptimisationResult}``.

    Returns
    -------
    dict
        ``{name: TerminalMetrics}``.
    """
    from .verification import evaluate_profile

    problem = design_problem(scenario)
    return {name: evaluate_profile(problem, result.profile)[0] for name, result in designs.items()}
