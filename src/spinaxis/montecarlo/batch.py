"""The trajectory estimates of a batch of burning cases, in one evaluation.

The validity count (:mod:`spinaxis.montecarlo.screen`) confirms a candidate
by its own trajectory estimate: the closed form on the study's validity
grid, then :func:`spinaxis.validity.estimate`.  A burning case goes through
the burn predictor (:func:`spinaxis.burn.propagate_schedule`, docs/theory/burn.md), which
takes one thrust table: confirmed one by one, each case paid the fixed cost
of every interval's coefficients (small numpy calls on the Chebyshev nodes),
about four fifths of its confirmation.  :func:`burn_fractions` does the same
for a batch of cases with one coefficient evaluation per interval and per
group of cases:

* **intervals**: each case has its own cuts (its burnout moves with its
  burn time): the schedule's edges and the case's thrust-table rows,
  sorted per case, so interval ``k`` of every case is its ``k``-th smooth
  piece, as in :func:`spinaxis.burn.final_state` (an interval empty in a
  case is skipped there);
* **the settings of one case**: a case's interval is a coast (past its own
  burnout, no axial torque: :data:`spinaxis.burn.COAST_NODES`, no series
  terms) or takes the Chebyshev nodes :func:`spinaxis.burn.nodes_for` gives
  its length and its slowest rate, exactly as the predictor chooses them
  for that case alone; the cases of an interval are grouped by these
  settings and each group is one call of :func:`spinaxis.burn.coefficients`;
* **samples**: each case samples its own grid times from its slice of the
  group's coefficients with :func:`spinaxis.burn.propagate_interval` (the
  sampler takes scalar interval ends), :data:`SAMPLES` times per call;
* **estimate**: the thrust force, inertias and mass of every case at every
  grid time from the cases' :class:`~spinaxis.propulsion.Burn` at once,
  then one :func:`spinaxis.validity.estimate` over the batch.

The numbers are those of :func:`spinaxis.montecarlo.screen.case_validity`
case by case, to round-off: the same intervals, nodes, series and grid,
evaluated over an array of cases instead of one
(``tests/test_montecarlo_validity.py`` compares them).  A case whose series
diverges (truncation estimate at :data:`spinaxis.guard.SERIES_LIMIT`) or
whose trajectory is not finite is infinitely far out of the domain, as
:func:`~spinaxis.montecarlo.screen.case_validity` reports it.
"""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any

import numpy as np

from ..model import time_tolerance
from ..propulsion import Burn
from ..validity import QUANTITIES
from ..validity import estimate as validity_estimate
from .plan import Plan, validity_times
from .sampling import CaseInputs, case_inputs

__all__ = ["burn_fractions", "burn_trajectories"]

_FORCES = ("f1", "f2", "f3")

#: Grid times sampled per call of the burn predictor's sampler (:func:`_sample`).
#: Measured on 50 cases of the default burn: 0.20 s at 512, 0.17 s at 1024,
#: 0.34 s at 2048 (where the sampler's product goes to OpenBLAS threads).
SAMPLES = 1024


def _cases(value: Any, n: int) -> np.ndarray:
    """A case array of shape (n,) (a float broadcast)."""
    return np.array(np.broadcast_to(np.asarray(value, dtype=float), (n,)))


def _pick_burn(burn: Burn | None, index: np.ndarray, n: int) -> Burn | None:
    """The burn of cases ``index`` of a batch of ``n`` (the case axis is last; a 1-D table is shared)."""
    if burn is None:
        return None
    changes = {}
    for field in fields(burn):
        value = getattr(burn, field.name)
        if field.name in ("times", "thrust"):
            table = np.asarray(value, dtype=float)
            changes[field.name] = table[:, index] if table.ndim == 2 else table
        elif isinstance(value, tuple):
            changes[field.name] = tuple(_pick(v, index, n) for v in value)
        else:
            changes[field.name] = _pick(value, index, n)
    return replace(burn, **changes)


def _pick(value: Any, index: np.ndarray, n: int) -> Any:
    """Cases ``index`` of a per-case array of shape (n,); a float as it is."""
    if np.ndim(value) == 0:
        return value
    return np.broadcast_to(np.asarray(value, dtype=float), (n,))[index]


def _case_coefficients(coef: Any, k: int, n: int) -> Any:
    """Case ``k`` of the :class:`spinaxis.burn.Coefficients` of ``n`` cases.

    The interval ends, half-lengths and truncation estimates are arrays over
    the cases; a nodal array is ``(n, nodes)`` per case, and one without the
    case axis (``(nodes,)``) is shared and kept."""

    def take(value, per_case):
        if isinstance(value, tuple) and hasattr(value, "_fields"):  # the named parts of a forced response
            return type(value)(*(take(v, False) for v in value))
        if isinstance(value, np.ndarray) and value.ndim >= (1 if per_case else 2) and value.shape[0] == n:
            return value[k]
        return value

    return replace(
        coef, **{field.name: take(getattr(coef, field.name), field.name in _PER_CASE) for field in fields(coef)}
    )


#: The fields of :class:`spinaxis.burn.Coefficients` without a node axis.
_PER_CASE = ("a", "b", "half_length", "error")


def _intervals(cases: CaseInputs, n: int) -> list[tuple[np.ndarray, np.ndarray, tuple]]:
    """The smooth pieces of every case, in order: ``(a, b, load)`` with per-case arrays.

    The cuts of a case are the schedule's edges and its thrust-table rows,
    clipped to the run and sorted per case; the load of a piece is that of
    the schedule segment holding its midpoint (per case, with the case's
    load deviations)."""
    schedule = cases.schedule
    start, end = float(schedule[0][0]), float(schedule[-1][1])
    cuts = [np.full(n, float(t)) for t in sorted({float(t) for seg in schedule for t in seg[:2]})]
    if cases.burn is not None:
        table = np.asarray(cases.burn.times, dtype=float)
        cuts += [_cases(row, n) for row in table]
    edges = np.sort(np.clip(np.stack(cuts), start, end), axis=0)
    starts = np.array([float(seg[0]) for seg in schedule])
    loads = np.stack([np.stack([_cases(v, n) for v in seg[2]]) for seg in schedule])  # (segments, 6, n)
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        segment = np.clip(np.searchsorted(starts, 0.5 * (a + b), side="right") - 1, 0, len(schedule) - 1)
        out.append((a, b, tuple(loads[segment, k, np.arange(n)] for k in range(6))))
    return out


def _groups(cases: CaseInputs, r_a: np.ndarray, a, b, load, n: int) -> dict[tuple, np.ndarray]:
    """The cases moving on ``[a, b]``, grouped by ``(coast, nodes)`` as each alone would take them.

    A case is a coast on a piece that starts at or after its burnout without
    an axial torque; otherwise its nodes are :func:`spinaxis.burn.nodes_for`
    its half-length and its slowest rate at the start, ``min(|Omega|, |r|)``
    with ``Omega = ((D3 - D1) r + lam) / D1`` of the body at ignition (the
    predictor's default for one case)."""
    from .. import burn as adiabatic

    end = float(cases.schedule[-1][1])
    tol = time_tolerance(end)
    h = 0.5 * (b - a)
    moving = b - a > tol
    burnout = _cases(np.asarray(cases.burn.times)[-1], n) if cases.burn is not None else np.full(n, np.inf)
    coast = (np.asarray(load[2]) == 0.0) & (a >= burnout - tol) & (cases.burn is not None)
    d1, d3, lam = (_cases(x, n) for x in (cases.body[0], cases.body[2], cases.body[3]))
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.fmin(np.abs(((d3 - d1) * r_a + lam) / d1), np.abs(r_a))
    groups: dict[tuple, list[int]] = {}
    for k in np.flatnonzero(moving):
        key = (True, adiabatic.COAST_NODES) if coast[k] else (False, adiabatic.nodes_for(h[k], rate[k]))
        groups.setdefault(key, []).append(int(k))
    return {key: np.array(members) for key, members in groups.items()}


def burn_trajectories(cases: CaseInputs, t: np.ndarray, n: int) -> tuple[list[np.ndarray], np.ndarray]:
    """The burn predictor's trajectories of a batch of cases on the times ``t``.

    Parameters
    ----------
    cases : CaseInputs
        Kernel inputs of the batch of a burning or spin-changing study, arrays of shape (n,)
        (:func:`spinaxis.montecarlo.case_inputs`).
    t : ndarray, shape (N,)
        Sample times, s, sorted, inside the schedule.
    n : int
        Cases in the batch.

    Returns
    -------
    states : list of 12 ndarray, shape (N, n)
        The state of every case at every time (rad/s, rad, m/s, m), as
        :func:`spinaxis.burn.propagate_schedule` gives it for each case alone
        (module notes).
    truncation : ndarray, shape (n,)
        The predictor's truncation estimate of each case, a fraction of its
        motion (:func:`spinaxis.burn.series.run_truncation`, as
        :func:`spinaxis.burn.propagate_schedule` reports it).
    """
    from .. import burn as adiabatic

    t = np.asarray(t, dtype=float)
    end = float(cases.schedule[-1][1])
    tol = time_tolerance(end)
    state = [_cases(x, n) for x in cases.state0]
    body = tuple(_cases(x, n) for x in cases.body)
    out = [np.empty((t.size, n)) for _ in range(12)]
    error, reach = np.zeros(n), np.zeros(n)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for a, b, load in _intervals(cases, n):
            last = b >= end - tol
            for key, index in _groups(cases, state[2], a, b, load, n).items():
                coast, nodes = key
                coef = adiabatic.coefficients(
                    state[2][index],
                    tuple(x[index] for x in body),
                    tuple(x[index] for x in load),
                    _pick_burn(cases.burn, index, n),
                    a[index],
                    b[index],
                    nodes=nodes,
                    order=0 if coast else adiabatic.ORDER,
                )
                error[index] = np.fmax(error[index], coef.error)
                reach[index] = np.fmax(reach[index], coef.reach)
                start = [s[index] for s in state]
                for j, k in enumerate(index):
                    one = _case_coefficients(coef, j, index.size)
                    _sample(adiabatic, one, [s[j] for s in start], t, a[k], b[k], last[k], out, k)
                new = adiabatic.propagate_interval(coef, start)
                for i in range(12):
                    state[i][index] = new[i]
    return out, adiabatic.run_truncation(error, reach)


def _sample(adiabatic, coef, start, t, a, b, last, out, k) -> None:
    """Write the states of case ``k`` at the grid times inside ``[a, b)`` (``[a, b]`` on the last piece).

    At most :data:`SAMPLES` times per call: the sampler's product ``(times,
    nodes) @ (nodes, columns)`` then stays below the size at which OpenBLAS
    spreads a product over threads, which on a loaded machine costs many
    times the product itself (docs/benchmarks.md, "The burn")."""
    sel = np.flatnonzero((t >= a) & ((t < b) | last))
    for lo in range(0, sel.size, SAMPLES):
        part = sel[lo : lo + SAMPLES]
        values = adiabatic.propagate_interval(coef, start, t[part])
        for i in range(12):
            out[i][part, k] = values[i]


def burn_fractions(plan: Plan, deltas: dict[str, np.ndarray]) -> np.ndarray:
    """The trajectory estimates of a batch of burning cases, shape (cases, 3).

    Parameters
    ----------
    plan : Plan
        The study (``plan.changing``).
    deltas : dict of str to ndarray
        The cases' deviations, one value per case.

    Returns
    -------
    ndarray, shape (cases, 3)
        Fractions of the motion of rates, attitude and velocity
        (:data:`spinaxis.validity.QUANTITIES`), as
        :func:`spinaxis.montecarlo.screen.case_validity` gives them case by
        case (the small-angle estimate plus the truncation); infinite for a
        case whose series diverges or whose trajectory overflows.
    """
    from ..burn.accuracy import fractions as truncation_fractions
    from ..burn.accuracy import reported_error
    from ..guard import SERIES_LIMIT
    from ..model import loads_at

    n = max(np.size(v) for v in deltas.values()) if deltas else 1
    cases = case_inputs(plan, {name: np.asarray(v, dtype=float) for name, v in deltas.items()})
    t = validity_times(plan)
    states, truncation = burn_trajectories(cases, t, n)
    nominal = loads_at(plan.schedule, t)
    force = [nominal[:, 3 + k][:, None] + np.asarray(deltas.get(name, 0.0)) for k, name in enumerate(_FORCES)]
    inertia, mass = [_cases(d, n) for d in cases.body[:3]], _cases(cases.body[4], n)
    if cases.burn is not None:
        now = _burn_grid(cases.burn).at(t[:, None])
        force = [f + g for f, g in zip(force, now.force)]
        inertia, mass = list(now.inertia), now.mass
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        estimate = validity_estimate(
            t, states, inertia, force, mass, lam=_cases(cases.body[3], n), threshold=plan.validity_threshold
        )
        # The error each case reports: its small-angle estimate plus its truncation, as
        # spinaxis.validity.of_run forms it for one case.
        reported = reported_error(estimate, truncation_fractions(t, states, truncation, force, mass))
    fractions = np.stack([np.broadcast_to(np.asarray(reported[q], dtype=float), (n,)) for q in QUANTITIES], 1)
    finite = np.all(np.isfinite(np.stack(states)), axis=(0, 1))
    bad = ~(truncation < SERIES_LIMIT) | ~finite
    fractions[bad] = np.inf
    return fractions


def _burn_grid(burn: Burn) -> Burn:
    """The burn with a per-case table as ``(K, 1, cases)``: its state at times ``(N, 1)`` is then ``(N, cases)``."""
    table = np.asarray(burn.times, dtype=float)
    if table.ndim < 2:
        return burn
    return replace(burn, times=table[:, None, :], thrust=np.asarray(burn.thrust, dtype=float)[:, None, :])
