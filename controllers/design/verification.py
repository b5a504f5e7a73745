"""A designed profile on the truth model: terminal metrics per body, and the controlled scenario.

The profile (control torques only) is added to the scenario's disturbance
loads by :func:`spinaxis.model.overlay` and run on the nonlinear truth model
(:func:`spinaxis.truth.propagate_schedule`, with the burn of each case) for
every case of the problem (the nominal body and, in a robust design, each
corner of the dispersion box, at each of its times).  The metrics are those
of :func:`spinaxis.trajectory.metrics_from_state` with the body at the
case's time, held in a :class:`TerminalMetrics`.

With a dispersed burn time, :func:`interval_check` flies the profile at
burn-time errors spread across the whole ``+-level sigma`` interval, not
only at the samples the design holds (docs/guide/burn.md, "Robust over the
burn-time interval"), so that the worst case reported is the interval's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import astuple, dataclass, fields

import numpy as np

from spinaxis import analytic, truth
from spinaxis.errors import ModelError
from spinaxis.progress import Progress, report
from spinaxis.quantities import METRIC_NAMES
from spinaxis.scenario import Scenario
from spinaxis.trajectory import metrics_from_state

from .problem import Corner, DesignProblem, _burn_label, robust_cases

__all__ = [
    "INTERVAL_POINTS",
    "IntervalCheck",
    "interval_check",
    "TerminalMetrics",
    "terminal_metrics",
    "truth_final_states",
    "evaluate_profile",
    "misses",
    "controlled_scenario",
    "compare_trajectories",
]


@dataclass(frozen=True)
class TerminalMetrics:
    """The five terminal metrics of one run (:func:`spinaxis.trajectory.metrics_from_state`).

    Attributes
    ----------
    coning : float
        ``sqrt(p^2 + q^2)`` at the end, rad/s.
    nutation : float
        Nutation angle, rad.
    pointing : float
        Angle of the spin axis from its initial direction, rad.
    drift : float
        Transverse velocity change ``|(v1, v2)(T) - (v1, v2)(0)|``, m/s.
    vpe : float
        Velocity pointing error, rad.

    Examples
    --------
    >>> m = TerminalMetrics(1e-6, 2e-4, 3e-5, 4e-4, 5e-7)
    >>> m.drift, m["coning"], list(m.to_dict())
    (0.0004, 1e-06, ['coning', 'nutation', 'pointing', 'drift', 'vpe'])
    """

    coning: float
    nutation: float
    pointing: float
    drift: float
    vpe: float

    @classmethod
    def from_mapping(cls, values: Mapping[str, float]) -> TerminalMetrics:
        """The metrics of a ``{name: value}`` mapping (the five names).

        Parameters
        ----------
        values : mapping
            At least the keys of :data:`spinaxis.quantities.METRIC_NAMES`.

        Returns
        -------
        TerminalMetrics
        """
        return cls(**{name: float(values[name]) for name in METRIC_NAMES})

    @classmethod
    def worst(cls, metrics: Sequence[TerminalMetrics]) -> TerminalMetrics:
        """The largest value of each metric over several runs.

        Parameters
        ----------
        metrics : sequence of TerminalMetrics
            One or more.

        Returns
        -------
        TerminalMetrics
        """
        return cls(*np.max(np.array([astuple(m) for m in metrics]), axis=0).tolist())

    def __getitem__(self, name: str) -> float:
        """The metric called ``name`` (loops over tolerance names read it so)."""
        if name not in METRIC_NAMES:
            raise KeyError(name)
        return getattr(self, name)

    def to_dict(self) -> dict[str, float]:
        """The metrics as a dict (the JSON form).

        Returns
        -------
        dict
            ``{name: value}`` in :data:`spinaxis.quantities.METRIC_NAMES` order.
        """
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


def terminal_metrics(problem: DesignProblem, finals) -> list[TerminalMetrics]:
    """Terminal metrics of every case from its final state.

    Parameters
    ----------
    problem : DesignProblem
        Its initial state and cases (the body at each case's time).
    finals : sequence of ndarray, shape (12,)
        Final state per case.

    Returns
    -------
    list of TerminalMetrics
    """
    return [
        TerminalMetrics.from_mapping(metrics_from_state(problem.state0, final, case.final_body))
        for final, case in zip(finals, problem.cases)
    ]


def truth_final_states(
    problem: DesignProblem, profile, progress: Progress | None = None, stage: str = "corners", **options
) -> list:
    """Truth-model final state of every case under a control profile.

    The cases of one corner (its burnout and the end of its horizon) share
    one run, sampled at their times.

    Parameters
    ----------
    problem : DesignProblem
    profile : array_like, shape (n, 4)
        Control rows ``t_start, t_end, M1, M2`` (s, s, N m, N m), added to
        the disturbance (:meth:`DesignProblem.schedule`); empty for the
        uncontrolled run.
    progress : callable, optional
        ``progress(stage, done, total)`` after each corner of a robust
        problem (``done`` counts the cases; not called for a single case).
    stage : str, default "corners"
        The stage name reported.
    **options
        Passed to :func:`spinaxis.truth.propagate_schedule` (``rtol``, ``atol``...).

    Returns
    -------
    list of ndarray, shape (12,)
        One per case, in the order of ``problem.cases``.
    """
    rows = np.reshape(np.asarray(profile, dtype=float), (-1, 4))
    finals: list = [None] * len(problem.cases)
    done = 0
    for members in _corner_groups(problem):
        last = max(members, key=lambda b: problem.cases[b].time)
        case = problem.cases[last]
        times = sorted({problem.cases[b].time for b in members})
        t_eval = np.array([0.0, *times])
        schedule = problem.schedule(last, rows)
        states = truth.propagate_schedule(problem.state0, case.body, schedule, t_eval, burn=case.burn(), **options)
        stacked = np.asarray(states.stack())
        for b in members:
            finals[b] = stacked[1 + times.index(problem.cases[b].time)]
        done += len(members)
        if problem.robust:
            report(progress, stage, done, len(problem.cases))
    return finals


def _corner_groups(problem: DesignProblem) -> list[list[int]]:
    """Indices of the cases of each corner (same body and motor), in the order of the cases."""
    groups: dict[tuple, list[int]] = {}
    for b, case in enumerate(problem.cases):
        groups.setdefault((case.corner, case.body, case.motor), []).append(b)
    return list(groups.values())


def evaluate_profile(problem: DesignProblem, profile, model: str = "numeric", **options) -> list[TerminalMetrics]:
    """Terminal metrics of a control profile at every case of a problem.

    Use it to check a profile against bodies it was not designed for, for
    example a nominal design at the corners of a robust problem, or a
    constant-mass design on a burning plant.

    Parameters
    ----------
    problem : DesignProblem
        Its cases (bodies, burns and times), initial state and disturbance
        are used.
    profile : OptimisationResult or array_like, shape (n, 4)
        Rows ``t_start, t_end, M1, M2``.
    model : {"numeric", "analytic"}, default "numeric"
        Truth model (:func:`spinaxis.truth.propagate_schedule`) or closed
        form (:func:`spinaxis.analytic.final_state`, with the burn).
    **options
        Truth-model options (``rtol``, ``atol``...).

    Returns
    -------
    list of TerminalMetrics
        One per case.

    Raises
    ------
    ModelError
        An unknown ``model``.
    """
    rows = np.asarray(getattr(profile, "profile", profile), dtype=float)
    if model == "numeric":
        finals = truth_final_states(problem, rows, **options)
    elif model == "analytic":
        finals = [
            np.array(analytic.final_state(problem.state0, case.body, problem.schedule(b, rows), burn=case.burn()))
            for b, case in enumerate(problem.cases)
        ]
    else:
        raise ModelError(f"model: must be 'numeric' or 'analytic', got {model!r}")
    return terminal_metrics(problem, finals)


def misses(problem: DesignProblem, metrics: Sequence[TerminalMetrics]) -> list[tuple[float, str, str, float]]:
    """The tolerances a set of per-body metrics misses, worst first.

    Parameters
    ----------
    problem : DesignProblem
        Its tolerances and body labels.
    metrics : sequence of TerminalMetrics
        One per body.

    Returns
    -------
    list of (ratio to the tolerance, metric, body label, value)
    """
    out = []
    for label, m in zip(problem.labels, metrics):
        for name, tol in problem.tolerances.items():
            if not m[name] <= tol:
                out.append((m[name] / tol, name, label, m[name]))
    return sorted(out, reverse=True)


#: Fewest burn-time errors strictly inside ``+-level sigma`` that :func:`interval_check` flies.
INTERVAL_POINTS = 25


@dataclass(frozen=True)
class IntervalCheck:
    """Truth-model metrics of a profile across the burn-time interval.

    Attributes
    ----------
    burn_times : ndarray, shape (n + 2,)
        Relative burn-time errors flown: ``n`` inside ``+-level sigma`` and
        the two ends, increasing.
    interior : int
        ``n``, the errors strictly inside the interval.
    cases : tuple of Case
        The runs' cases: per corner of the other dispersed factors
        (``"nominal"`` without them) and per burn-time error, its burnout
        and the end of its horizon (:func:`~spinaxis.controllers.design.problem.robust_cases`).
    metrics : tuple of TerminalMetrics
        One per case, on the truth model.
    tolerances : dict
        The requested tolerances ``{metric: value}``.
    """

    burn_times: np.ndarray
    interior: int
    cases: tuple
    metrics: tuple
    tolerances: dict

    @property
    def worst_metrics(self) -> TerminalMetrics:
        """The largest truth-model value of each metric over the interval."""
        return TerminalMetrics.worst(self.metrics)

    def worst(self, name: str) -> dict:
        """Where metric ``name`` is largest over the interval.

        Parameters
        ----------
        name : str
            A metric name (:data:`spinaxis.quantities.METRIC_NAMES`).

        Returns
        -------
        dict
            ``value`` (the metric's unit), ``burn_time`` (relative error),
            ``time`` (s, when the metric is taken) and ``body`` (the case's label).
        """
        k = int(np.argmax([m[name] for m in self.metrics]))
        case = self.cases[k]
        return {
            "value": float(self.metrics[k][name]),
            "burn_time": case.burn_time,
            "time": case.time,
            "body": case.label,
        }

    @property
    def misses(self) -> list[tuple[str, float, float]]:
        """The tolerances the interval's worst case misses: ``(metric, worst value, tolerance)``, worst ratio first."""
        worst = self.worst_metrics
        out = [(name, worst[name], tol) for name, tol in self.tolerances.items() if not worst[name] <= tol]
        return sorted(out, key=lambda item: item[1] / item[2], reverse=True)

    @property
    def met(self) -> bool:
        """True when the worst case over the interval meets every tolerance."""
        return not self.misses

    def curve(self, name: str, corner: str = "nominal") -> tuple[np.ndarray, np.ndarray]:
        """A metric against the burn-time error, the worse of each error's two times.

        Parameters
        ----------
        name : str
            A metric name.
        corner : str, default "nominal"
            The corner of the other dispersed factors.

        Returns
        -------
        burn_times, values : ndarray
            Relative burn-time errors and the metric there (its unit).
        """
        values: dict[float, float] = {}
        for case, m in zip(self.cases, self.metrics):
            if case.corner == corner:
                values[case.burn_time] = max(values.get(case.burn_time, 0.0), m[name])
        errors = np.array(sorted(values))
        return errors, np.array([values[e] for e in errors])

    def to_dict(self) -> dict:
        """The ``summary["robust"]["interval"]`` block.

        Returns
        -------
        dict
            ``interior``, ``burn_time`` (the ends of the interval),
            ``worst`` (:meth:`worst` per tolerance), ``met``, ``misses``
            and ``points``: per case its ``body``, ``burn_time``, ``time``
            and metrics.
        """
        return {
            "interior": int(self.interior),
            "burn_time": [float(self.burn_times[0]), float(self.burn_times[-1])],
            "worst": {name: self.worst(name) for name in self.tolerances},
            "met": self.met,
            "misses": [{"metric": n, "worst": v, "tolerance": t} for n, v, t in self.misses],
            "points": [
                {"body": c.label, "corner": c.corner, "burn_time": c.burn_time, "time": c.time, **m.to_dict()}
                for c, m in zip(self.cases, self.metrics)
            ],
        }


def _base_corner(label: str) -> str:
    """The corner of the other dispersed factors of a label (``"D1- burn+1.5%"`` -> ``"D1-"``)."""
    rest = " ".join(part for part in label.split(" ") if not part.startswith("burn"))
    return rest or "nominal"


def interval_check(
    problem: DesignProblem, profile, points: int | None = None, progress: Progress | None = None, **options
) -> IntervalCheck | None:
    """Fly a profile on the truth model across the whole burn-time interval.

    The design holds the tolerances at burn-time samples
    (:func:`~spinaxis.controllers.design.problem.burn_time_samples`); this
    flies it at ``points`` errors evenly inside ``+-level sigma`` (and at
    the two ends), for the nominal body and for each corner of the other
    dispersed factors, each checked at its burnout and at the end of its
    horizon like the design's cases.

    Parameters
    ----------
    problem : DesignProblem
        A problem whose ``[control.robust] burn_time`` is > 0.
    profile : OptimisationResult or array_like, shape (n, 4)
        Control rows ``t_start, t_end, M1, M2`` (s, s, N m, N m).
    points : int, optional
        Errors strictly inside the interval (>= :data:`INTERVAL_POINTS`);
        default the larger of :data:`INTERVAL_POINTS` and the number of
        the design's burn-time intervals, so the check is at least as fine
        as the design.
    progress : callable, optional
        ``progress("interval", done, total)`` after each run.
    **options
        Passed to :func:`spinaxis.truth.propagate_schedule`.

    Returns
    -------
    IntervalCheck or None
        None when the burn time is not dispersed.

    Raises
    ------
    ModelError
        ``points`` below :data:`INTERVAL_POINTS`.
    """
    robust = None if problem.settings is None else problem.settings.robust
    if robust is None or not robust.burn_time > 0.0:
        return None
    bases: dict[str, object] = {}
    for case in problem.cases:
        if case.burn_time is not None:
            base = _base_corner(case.corner)
            if base not in bases or case.burn_time == 0.0:
                bases[base] = case
    if points is None:
        design_errors = {case.burn_time for case in problem.cases if case.burn_time is not None}
        points = max(INTERVAL_POINTS, len(design_errors) - 1)
    if isinstance(points, bool) or not isinstance(points, int) or points < INTERVAL_POINTS:
        raise ModelError(f"points: must be an integer >= {INTERVAL_POINTS}, got {points!r}")
    half = robust.level * robust.burn_time
    errors = np.linspace(-half, half, points + 2)
    cases = []
    for base, ref in bases.items():
        for e in errors:
            motor = ref.motor.with_burn_time((1.0 + e) / (1.0 + ref.burn_time) - 1.0)
            label = _burn_label(float(e)) if base == "nominal" else f"{base} {_burn_label(float(e))}"
            corner = Corner(label, ref.body, motor, float(e))
            cases += robust_cases([corner], problem.state0, problem.disturbance, problem.duration)
    dense = dataclasses.replace(problem, cases=tuple(cases))
    rows = np.asarray(getattr(profile, "profile", profile), dtype=float)
    finals = truth_final_states(dense, rows, progress=progress, stage="interval", **options)
    metrics = terminal_metrics(dense, finals)
    cases = [dataclasses.replace(c, corner=_base_corner(c.corner)) for c in cases]
    return IntervalCheck(errors, points, tuple(cases), tuple(metrics), dict(problem.tolerances))


def controlled_scenario(scenario: Scenario, result) -> Scenario:
    """The scenario with the designed control added to its loads.

    Parameters
    ----------
    scenario : Scenario
        The scenario that was optimised.
    result : OptimisationResult
        Its ``profile`` is added.

    Returns
    -------
    Scenario
        Same body, motor, initial state and time grid; loads = disturbance
        plus control as a :class:`~spinaxis.model.Schedule` (so
        :func:`spinaxis.simulate` runs it with any model, the burn
        included).
    """
    schedule = scenario.schedule().overlay(np.asarray(result.profile, dtype=float))
    return Scenario(
        scenario.body, schedule, scenario.initial, scenario.duration, scenario.steps, propulsion=scenario.propulsion
    )


def compare_trajectories(scenario: Scenario, result, model: str = "numeric", t=None, **options):
    """Time histories with and without the designed control (for the figures).

    Parameters
    ----------
    scenario : Scenario
        The scenario that was optimised.
    result : OptimisationResult
        The design.
    model : {"numeric", "analytic", "linear"}, default "numeric"
        Model of :func:`spinaxis.simulate` (the truth model by default).
    t : array_like, optional
        Sample times (default: the scenario's grid).
    **options
        Passed to :func:`spinaxis.simulate`.

    Returns
    -------
    controlled, uncontrolled : Trajectory
    """
    from spinaxis.simulate import simulate

    controlled = simulate(controlled_scenario(scenario, result), model=model, t=t, **options)
    uncontrolled = simulate(scenario, model=model, t=t, **options)
    return controlled, uncontrolled
