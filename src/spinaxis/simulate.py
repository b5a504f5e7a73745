"""Run a scenario through one of the three models and return a Trajectory.

This is the user-level entry point over the kernels:

* ``"analytic"`` - the seed paper's closed forms (:mod:`spinaxis.analytic`);
* ``"numeric"``  - the nonlinear truth model (:mod:`spinaxis.truth`);
* ``"linear"``   - the LTI state-space model (:mod:`spinaxis.linear`).

The kernel modules are imported lazily, so importing :mod:`spinaxis` stays
cheap and does not pull in CasADi.
"""

from __future__ import annotations

import importlib
import math
import warnings
from collections.abc import Iterator
from typing import Any

import numpy as np

from .errors import ModelError, ScenarioError, UnstableSpinWarning
from .scenario import Scenario
from .trajectory import Trajectory

__all__ = [
    "CHUNK",
    "MIN_SAMPLES",
    "MODELS",
    "MODEL_OPTIONS",
    "PER_PERIOD",
    "PER_SEGMENT",
    "simulate",
    "simulate_chunks",
    "validity_grid",
]

#: Samples per piece of :func:`simulate_chunks` (about 100 MiB on the way
#: through a model).
CHUNK = 100_000

#: Model names accepted by :func:`simulate`.
MODELS = ("analytic", "numeric", "linear")

#: The kernel module of each model; every one has ``propagate_schedule(state0,
#: body, schedule, t, **options)`` returning :class:`~spinaxis.quantities.States`.
_KERNELS = {"analytic": "spinaxis.analytic", "numeric": "spinaxis.truth", "linear": "spinaxis.linear"}

#: Keyword options each model accepts (passed through to its kernel).
MODEL_OPTIONS: dict[str, tuple[str, ...]] = {
    "analytic": ("second_order", "intervals"),
    "numeric": ("rtol", "atol", "method", "kinematics"),
    "linear": ("intervals",),
}


def _intervals(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 1 <= value <= 1024:
        raise ModelError(f"intervals: must be an integer from 1 to 1024, got {value!r}")
    return int(value)


def _threshold(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not 0 < value < 1e3:
        raise ModelError(f"validity_threshold: must be a number > 0 (a fraction of the motion), got {value!r}")
    return float(value)


def _is_unstable(body5, r0) -> bool:
    from .analytic import is_unstable

    return bool(is_unstable(body5, r0))


def _time_grid(scenario: Scenario, t: Any) -> np.ndarray:
    """The requested sample times, checked against the scenario's schedule."""
    if t is None:
        return scenario.time_grid()
    grid = np.array(t, dtype=float)
    if grid.ndim != 1 or grid.shape[0] < 1:
        raise ScenarioError("t", f"must be a 1-D array of sample times, got shape {grid.shape}")
    if not np.all(np.isfinite(grid)):
        raise ScenarioError("t", "must be finite")
    if grid[0] < 0.0:
        raise ScenarioError("t", f"must be >= 0, got {grid[0]!r}")
    if np.any(np.diff(grid) < 0.0):
        raise ScenarioError("t", "must be non-decreasing")
    end = scenario.schedule().t_end
    if grid[-1] > end:
        raise ScenarioError("t", f"must not go beyond the end of the loads schedule ({end!r} s), got {grid[-1]!r}")
    return grid


def simulate(
    scenario: Scenario,
    model: str = "analytic",
    t: Any = None,
    *,
    validity_threshold: float | None = None,
    **options: Any,
) -> Trajectory:
    """Propagate a scenario with the chosen model.

    Parameters
    ----------
    scenario : Scenario
        Validated scenario (see :func:`spinaxis.load_scenario`).
    model : {"analytic", "numeric", "linear"}, default "analytic"
        ``"analytic"``: closed-form small-angle solution (docs/theory/seed-model.md; with a
        burn or an axial torque, the adiabatic closed form of
        :mod:`spinaxis.burn`).
        ``"numeric"``: nonlinear equations integrated with ``solve_ivp``.
        ``"linear"``: the state-space form of the linearised model (frozen
        per interval when the body burns or the spin changes).
    t : array_like, shape (N,), optional
        Sample times in s, non-decreasing, within ``[0, end of schedule]``.
        Default: ``scenario.time_grid()``.
    validity_threshold : float, optional
        For the small-angle models (analytic, linear): the fraction of the
        motion above which the estimate of the model's own error flags the
        result (default :data:`spinaxis.validity.THRESHOLD`, 1 %).
    **options
        Model options: ``second_order`` (bool, analytic at constant mass:
        include the second-order axial "cosine loss" term); ``intervals``
        (int, analytic and linear: intervals per thrust-table segment);
        ``rtol``, ``atol``, ``method``, ``kinematics`` (``"euler"`` or
        ``"quaternion"``) for numeric.

    Returns
    -------
    Trajectory
        With ``body`` and ``model`` set. For the analytic and linear models
        ``unstable`` is True when the linearised spin is unstable
        (``a1 a2 < 0``); an :class:`~spinaxis.errors.UnstableSpinWarning` is
        emitted too.  For the analytic model ``meta`` records the
        ``intervals`` used and the burn predictor's ``truncation`` estimate.
        For the small-angle models ``validity`` holds the estimate of their
        own error (:func:`spinaxis.validity.estimate`) from the start of the
        run to the last sample of ``t``, formed on :func:`validity_grid`
        (every k-th sample of ``t`` when they hold it), not on every output
        point; a
        :class:`~spinaxis.errors.ValidityWarning` names each quantity over
        the threshold.

    Raises
    ------
    ModelError
        For an unknown model or option, or from the kernel.
    ScenarioError
        For an invalid ``t``, or an initial tilt beyond the small-angle
        models' limit (:func:`spinaxis.validity.check_initial`).

    Examples
    --------
    >>> import spinaxis
    >>> traj = spinaxis.simulate(spinaxis.default_scenario(), model="analytic")
    >>> len(traj), traj.model
    (2001, 'analytic')
    >>> f"{spinaxis.terminal_metrics(traj)['coning']:.4f} rad/s"  # at burnout
    '0.0034 rad/s'
    """
    _check_model(scenario, model, options)
    run = _Run(scenario, model, options)
    threshold = _validity().THRESHOLD if validity_threshold is None else _threshold(validity_threshold)
    if t is None:
        _check_memory(scenario.steps, "time.steps")
    else:
        _check_memory(np.size(t), "t")
    grid = _time_grid(scenario, t)
    traj = run.trajectory(run.state0, grid)
    if run.small_angle:
        traj.validity = _guard(scenario, run, traj, threshold)
        _validity().warn(traj.validity, stacklevel=2)
    run.warn_unstable(traj)
    return traj


def _guard(scenario: Scenario, run: _Run, traj: Trajectory, threshold: float):
    """The validity estimate of a small-angle run ``traj`` (:func:`spinaxis.validity.of_run`).

    The estimate is smooth: it takes the grid that resolves the motion it
    integrates (:func:`validity_grid`, from the start of the run to the last
    sample of ``traj``), not the samples asked for.
    """
    fine = _validity_grid(scenario, run.schedule, traj.t[-1], PER_PERIOD, CHUNK)
    t, states = _guard_samples(run, traj, fine)
    truncation = traj.meta.get("truncation")
    return _validity().of_run(
        t, states, run.body5, run.schedule, burn=run.burn, truncation=truncation, threshold=threshold
    )


def _guard_samples(run: _Run, traj: Trajectory, fine: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """The closed form on the validity grid ``fine``: the run's own samples where they hold it.

    When the run starts where the schedule does and every ``k``-th of its
    samples (and its last), ``k >= 2``, are no further apart than the step
    of ``fine`` and at least half that step (a uniform grid at least twice
    as fine), those samples are taken; otherwise the kernel runs again on
    ``fine`` (so a run of fewer than twice its samples, such as a scenario's
    own grid of 2001 steps, has the estimate of
    :mod:`spinaxis.montecarlo`'s nominal case, on ``fine`` itself).

    Returns
    -------
    t : ndarray, shape (M,)
        s.
    states : list of 12 ndarray, shape (M,)
        The kernel's state order.
    """
    t = traj.t
    n = fine.size
    step = float(fine[-1] - fine[0]) / (n - 1)
    stride = (t.size - 1) // (n - 1)
    if stride >= 2 and t[0] <= run.schedule[0][0] and step > 0:
        index = np.arange(0, t.size, stride)
        if index[-1] != t.size - 1:
            index = np.append(index, t.size - 1)
        gaps = np.diff(t[index])
        if np.max(gaps) <= step * (1.0 + 1e-12) and np.min(gaps[:-1], initial=step) >= 0.5 * step:
            return t[index], _columns(traj, index)
    return fine, _columns(run.trajectory(run.state0, fine), slice(None))


def _columns(traj: Trajectory, index) -> list[np.ndarray]:
    """The 12 states of ``traj`` at ``index``, in the kernel's order, without stacking the rest."""
    rotation = [traj.p, traj.q, traj.r, traj.psi, traj.phi, traj.theta]
    return (
        [c[index] for c in rotation]
        + [traj.velocity[index, k] for k in range(3)]
        + [traj.position[index, k] for k in range(3)]
    )


def _check_model(scenario: Scenario, model: str, options: dict[str, Any]) -> None:
    if not isinstance(scenario, Scenario):
        raise ModelError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    if model not in MODELS:
        raise ModelError(f"model: unknown model {model!r}; choose one of {', '.join(MODELS)}")
    unknown = sorted(set(options) - set(MODEL_OPTIONS[model]))
    if unknown:
        allowed = ", ".join(MODEL_OPTIONS[model]) or "none"
        raise ModelError(f"model {model!r} does not accept option(s) {', '.join(unknown)} (allowed: {allowed})")


def _validity():
    from . import validity

    return validity


def _check_memory(samples: int, field: str) -> None:
    from .resources import BYTES_PER_SAMPLE, check_memory

    check_memory(
        field,
        float(samples) * BYTES_PER_SAMPLE,
        hint="lower time.steps, or let `spinaxis simulate --out` write the grid in chunks",
    )


class _Run:
    """One model on one scenario: the kernel, its inputs and options, checked once."""

    def __init__(self, scenario: Scenario, model: str, options: dict[str, Any]) -> None:
        self.model = model
        self.state0 = scenario.initial.as_tuple()
        self.small_angle = model != "numeric"
        if self.small_angle:
            _validity().check_initial(self.state0)
        elif options.get("kinematics", "euler") == "euler":
            from .truth import EULER_PSI_LIMIT

            psi = self.state0[3]
            if abs(psi) >= EULER_PSI_LIMIT:
                raise ScenarioError(
                    "initial.angles",
                    f"psi = {np.degrees(psi):.3f} deg is at or beyond the 3-1-2 singularity limit of "
                    f"{np.degrees(EULER_PSI_LIMIT):.0f} deg; use kinematics = 'quaternion' (--kinematics quaternion)",
                )
        self.body = scenario.body
        self.body5 = scenario.body.as_tuple()
        self.schedule = scenario.schedule().kernel()
        self.burn = scenario.burn()
        self.kernel = importlib.import_module(_KERNELS[model])
        self.options = dict(options)
        if "intervals" in self.options:
            self.options["subdivide"] = _intervals(self.options.pop("intervals"))

    def trajectory(self, state, grid, start: float | None = None) -> Trajectory:
        """The model from ``state`` at ``start`` (s; default the schedule's start) over ``grid``."""
        schedule = self.schedule
        if start is not None and start > schedule[0][0]:
            schedule = [(max(a, start), b, load) for a, b, load in schedule if b > start]
        options = dict(self.options)
        report: dict[str, Any] = {}
        if self.model == "analytic":
            options["report"] = report
        with warnings.catch_warnings():
            # simulate() reports instability itself, once.
            warnings.simplefilter("ignore", UnstableSpinWarning)
            states = self.kernel.propagate_schedule(state, self.body5, schedule, grid, burn=self.burn, **options)
        traj = Trajectory.from_states(grid, states, body=self.body, model=self.model)
        traj.meta.update(report)
        return traj

    def warn_unstable(self, traj: Trajectory) -> None:
        """Mark and warn once when the linearised spin is unstable (small-angle models)."""
        if self.small_angle and _is_unstable(self.body5, self.state0[2]):
            traj.unstable = True
            warnings.warn(
                UnstableSpinWarning(
                    f"{self.model} model: the linearised spin is unstable (a1 a2 < 0); the small-angle "
                    "solution grows exponentially and is valid only while the angles stay small"
                ),
                stacklevel=3,
            )


def simulate_chunks(
    scenario: Scenario, model: str = "analytic", *, chunk: int = CHUNK, **options: Any
) -> Iterator[Trajectory]:
    """The scenario's time grid propagated piece by piece, in bounded memory.

    Each piece of at most ``chunk`` samples starts from the last state of
    the piece before (the schedule and the burn keep their absolute times),
    so a grid of any length needs the memory of one piece.  Joined, the
    pieces are :func:`simulate` on the whole grid: the closed forms to
    round-off of their restart, the numeric model to its tolerance.

    Parameters
    ----------
    scenario : Scenario
        Validated scenario; its grid ``linspace(0, duration, steps)`` is
        propagated.
    model : {"analytic", "numeric", "linear"}, default "analytic"
        As in :func:`simulate`.
    chunk : int, optional
        Samples per piece (>= 2).
    **options
        Model options, as in :func:`simulate`.

    Yields
    ------
    Trajectory
        Consecutive pieces (no sample repeated).  They carry no validity
        estimate, which integrates over the whole run: take it from
        :func:`simulate`, which forms it on its own bounded grid
        (:func:`validity_grid`) whatever the samples asked for.

    Raises
    ------
    ModelError, ScenarioError
        As :func:`simulate`.
    """
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 2:
        raise ModelError(f"chunk: must be an integer >= 2, got {chunk!r}")
    _check_model(scenario, model, options)
    run = _Run(scenario, model, options)
    _check_memory(chunk + 1, "chunk")
    steps, duration = scenario.steps, scenario.duration
    spacing = duration / (steps - 1) if steps > 1 else 0.0
    state, start = run.state0, None
    for lo in range(0, steps, chunk):
        hi = min(lo + chunk, steps)
        times = np.arange(lo, hi, dtype=float) * spacing
        if hi == steps:
            times[-1] = duration
        if start is not None:
            times = np.concatenate(([start], times))
        piece = run.trajectory(state, times, start)
        if start is not None:
            piece = Trajectory.from_states(times[1:], piece.states[1:], body=run.body, model=model)
        yield piece
        state, start = piece.state_at(-1), float(times[-1])


#: Samples of the validity estimate per period of the fastest motion it
#: integrates, ``|r| + |Omega|`` (:func:`validity_grid`).  Against the same
#: estimate on a grid 8x finer it was within 1.4 % on 33 seeded constant-mass
#: and burning cases whose estimate is below their motion
#: (``tests/test_simulate.py`` checks 5 % on 12 more).
PER_PERIOD = 16

#: Samples of that grid per segment of a thrust table, so that ignition,
#: burnout and each knot fall between close samples.
PER_SEGMENT = 8

#: Fewest samples of the validity grid (a run shorter than a period).
MIN_SAMPLES = 129


def validity_grid(
    scenario: Scenario, *, end: float | None = None, per_period: int = PER_PERIOD, limit: int = CHUNK
) -> np.ndarray:
    """The grid of the validity estimate: it resolves the motion the estimate integrates, no more.

    The estimate (:func:`spinaxis.validity.estimate`) integrates the dropped
    terms of the closed form along the run; they turn at the spin ``r``,
    the nutation ``Omega`` and their sum and difference
    (docs/theory/seed-model.md, "The small-angle closed forms"), so
    ``per_period`` samples of the period of ``|r| + |Omega|`` resolve them.
    ``r`` is taken at its largest: ``|r0|``, raised by the schedule's
    largest axial torque over the run and, with a burn, by the axial
    momentum ``D3 r`` kept while ``D3`` falls to burnout; ``Omega`` at that
    spin, with the ignition and the burnout inertias.  With a burn each
    segment of the thrust table gets at least :data:`PER_SEGMENT` samples.
    The grid is independent of the samples the user asked for.

    Parameters
    ----------
    scenario : Scenario
        The run.
    end : float, optional
        Last time of the estimate, s (default the scenario's duration).
    per_period : int, optional
        Samples per period of ``|r| + |Omega|``.
    limit : int, optional
        At most this many samples (and at least :data:`MIN_SAMPLES`).

    Returns
    -------
    ndarray
        ``linspace(0, end, n)``, s.
    """
    return _validity_grid(scenario, scenario.schedule().kernel(), end, per_period, limit)


def _validity_grid(scenario: Scenario, schedule, end: float | None, per_period: int, limit: int) -> np.ndarray:
    """:func:`validity_grid` with the scenario's kernel schedule already formed."""
    span = scenario.duration if end is None else float(end)
    wanted = span * _fastest(scenario, schedule, span) / (2 * np.pi) * per_period  # a float: it may overflow
    motor = scenario.propulsion
    if motor is not None:
        knots = motor.times
        lengths = np.diff(knots[knots < span])
        if lengths.size and np.min(lengths) > 0:
            wanted = max(wanted, span / float(np.min(lengths)) * PER_SEGMENT)
    samples = max(MIN_SAMPLES, math.ceil(wanted) + 1) if wanted < limit else limit
    return np.linspace(0.0, span, samples)


def _fastest(scenario: Scenario, schedule, span: float) -> float:
    """``|r| + |Omega|`` at the fastest the run may reach, rad/s (:func:`validity_grid`)."""
    from .analytic import nutation_frequency

    body5 = scenario.body.as_tuple()
    r0 = abs(scenario.initial.as_tuple()[2])
    d3_low = body5[2]
    inertias = [body5[:3]]
    motor = scenario.propulsion
    if motor is not None:
        inertias.append(tuple(motor.inertia_burnout))
        d3_low = min(d3_low, motor.inertia_burnout[2])
    axial = max((abs(float(load[2])) for _, _, load in schedule), default=0.0)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        spin = r0 * body5[2] / d3_low + axial * span / d3_low
        nutation = max(abs(complex(nutation_frequency((*d, *body5[3:]), spin))) for d in inertias)
    fastest = spin + nutation
    return fastest if fastest == fastest else math.inf  # NaN (inf - inf in a huge frequency): the limit
