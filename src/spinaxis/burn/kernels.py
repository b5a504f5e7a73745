r"""The public kernels of the burn predictor: intervals, trajectories, final states, affine maps (numpy, CasADi).

A schedule and a burn are cut into smooth intervals (:func:`intervals`:
between the rows of the thrust table and the breakpoints of the loads).  On
each, :func:`spinaxis.burn.forced.coefficients` computes the slow
coefficients (stage one) and :func:`propagate_interval` the state from the
state at the interval's start (stage two); the end state starts the next
interval, where a jump in the forcing (the thrust tail-off) is the real
excitation of the free modes.  :func:`propagate_schedule` samples the
trajectory, :func:`final_state` chains the intervals vectorised over cases,
and :func:`affine_map` / :func:`affine_final_state` use that the motion is
linear in the transverse state and loads for a given spin history
(``docs/theory/burn.md``, "The adiabatic closed form").

The kernels run inside one ``np.errstate`` (:data:`QUIET`), as
:func:`~spinaxis.burn.forced.coefficients` does for stage one: a phase rate
that vanishes, an unstable spin or a growth that overflows gives an infinite
truncation estimate or a non-finite state, never a ``RuntimeWarning``.
:func:`final_state`, :func:`affine_map` and :func:`affine_final_state`
refuse those (``check=True``, the rule of :func:`spinaxis.guard.closed_form`),
as :func:`spinaxis.analytic.propagate_schedule` and
:func:`spinaxis.analytic.final_state` do; :func:`propagate_schedule` and
:func:`propagate_interval` return them to their callers, which check them.
"""

from __future__ import annotations

import numpy as np

from .. import guard
from ..errors import ModelError
from ..model import time_tolerance
from ..quantities import States
from .forced import Coefficients, coefficients
from .sampler import BLOCK, IntervalSampler, assemble
from .series import ORDER, run_truncation
from .slow import modal_constants, slow_parts

__all__ = [
    "QUIET",
    "AFFINE_STATE",
    "AFFINE_LOAD",
    "COAST_NODES",
    "propagate_interval",
    "intervals",
    "propagate_schedule",
    "final_state",
    "affine_map",
    "affine_final_state",
]


#: The floating-point errors the kernels leave to their results (``np.errstate`` keywords).
QUIET = {"invalid": "ignore", "divide": "ignore", "over": "ignore"}


def propagate_interval(coef: Coefficients, state, t=None, *, positions=True) -> States:
    """The state on an interval from the state at its start (stage two).

    Parameters
    ----------
    coef : Coefficients
        From :func:`spinaxis.burn.forced.coefficients` for the same interval and spin.
    state : sequence of 12
        State at ``coef.a`` (arrays over the cases); ``r`` must be the one
        ``coef`` was built with.
    t : ndarray, optional
        Times inside ``[a, b]``, s, shape (N,): then every output has shape
        ``(N,) + cases`` (the interval's ends must then be scalars).  Default:
        the state at ``b`` only.
    positions : bool, optional
        If False, skip the displacements (None in the result).

    Returns
    -------
    States
    """
    with np.errstate(**QUIET):
        if t is None:
            start = tuple(np.asarray(x, dtype=float) for x in state)
            modal = modal_constants(coef, (start[0], start[1], *start[3:6]))
            slow = slow_parts(coef, modal, start, positions, end=True)
            return assemble(slow.map(lambda v: v[..., 0]), start, modal.d, positions)
        t = np.asarray(t, dtype=float)
        at_times = IntervalSampler(coef, state, positions)
        blocks = [at_times(t[lo : lo + BLOCK]) for lo in range(0, max(t.size, 1), BLOCK)]
    if len(blocks) == 1:
        return blocks[0]
    return States(*(None if v[0] is None else np.concatenate(v) for v in zip(*blocks)))


def intervals(schedule, burn, *, subdivide=1):
    """The smooth intervals of a schedule and a burn, with their loads.

    Parameters
    ----------
    schedule : sequence of (t_start, t_end, load6)
        Contiguous load segments (s; N m, N).
    burn : spinaxis.propulsion.Burn or None
        The motor; its table rows (one table for all cases) are cut points.
    subdivide : int, optional
        Equal parts of each thrust-table segment (>= 1).

    Returns
    -------
    list of (a, b, load6)
        Contiguous intervals covering the schedule, each inside one load
        segment and one thrust-table segment.
    """
    start, end = float(schedule[0][0]), float(schedule[-1][1])
    cuts = {float(t) for seg in schedule for t in seg[:2]}
    if burn is not None:
        table = np.asarray(burn.times, dtype=float)
        if table.ndim != 1:
            raise ModelError("one thrust table is needed here (no per-case burn times)")
        for t0, t1 in zip(table[:-1], table[1:]):
            cuts.update(t0 + (t1 - t0) * k / subdivide for k in range(subdivide + 1))
    tol = time_tolerance(end)
    points = sorted(t for t in cuts if start - tol <= t <= end + tol)
    edges = [start]
    for t in points:
        if t - edges[-1] > tol and end - t > tol:
            edges.append(t)
    edges.append(end)
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        mid = 0.5 * (a + b)
        load = next((seg[2] for seg in schedule if seg[0] <= mid < seg[1]), schedule[-1][2])
        out.append((a, b, tuple(load)))
    return out


def propagate_schedule(state0, body, schedule, t, *, burn=None, subdivide=1, nodes=None) -> States:
    """Closed-form trajectory of a (burning) body over a load schedule.

    Parameters
    ----------
    state0 : sequence of 12
        State at the schedule's start (rad/s, rad, m/s, m); arrays broadcast
        over cases.
    body : sequence of 5
        ``D1, D2, D3, lam, mass`` (at ignition when there is a burn).
    schedule : sequence of (t_start, t_end, load6)
        Contiguous constant-load segments.
    t : array_like, shape (N,)
        Sample times inside the schedule, s, sorted.
    burn : spinaxis.propulsion.Burn, optional
        The motor (``docs/theory/burn.md``, "The equations of motion of a burning body").
    subdivide : int, optional
        Intervals per thrust-table segment.
    nodes : int, optional
        Chebyshev nodes per interval (default: chosen per interval,
        :func:`spinaxis.burn.series.nodes_for`).

    Returns
    -------
    States
        Each component of shape ``(N,) + cases``.
    error : ndarray
        The truncation estimate, a fraction of the run's motion, per case:
        the worst interval's, weighted by its reach against the run's
        (:func:`spinaxis.burn.series.run_truncation`, ``docs/theory/burn.md``,
        eq. (eq-burn-reach)).
    """
    with np.errstate(**QUIET):
        return _propagate_schedule(state0, body, schedule, t, burn, subdivide, nodes)


def _propagate_schedule(state0, body, schedule, t, burn, subdivide, nodes):
    """:func:`propagate_schedule`, inside its ``np.errstate``."""
    t = np.asarray(t, dtype=float)
    parts = intervals(schedule, burn, subdivide=subdivide)
    state = tuple(np.asarray(x, dtype=float) for x in state0)
    cases = np.broadcast_shapes(*(np.shape(x) for x in (*state, *body)))
    out = [np.empty(t.shape + cases) for _ in range(12)]
    error, reach = np.zeros(cases), np.zeros(cases)
    for k, (a, b, load) in enumerate(parts):
        last = k == len(parts) - 1
        sel = (t >= a) & ((t < b) | last) if k else (t < b) | last
        if _coasting(burn, load, a, b, schedule):
            coef = coefficients(state[2], body, load, burn, a, b, nodes=COAST_NODES, order=0)
        else:
            coef = coefficients(state[2], body, load, burn, a, b, nodes=nodes)
        error = np.fmax(error, coef.error)
        reach = np.fmax(reach, coef.reach)
        at_times = None
        if np.any(sel):
            at_times = IntervalSampler(coef, state)
            for block in _blocks(np.flatnonzero(sel)):
                if isinstance(block, slice):
                    at_times(t[block], [o[block] for o in out])  # written in place (views)
                else:
                    values = at_times(t[block])
                    for i in range(12):
                        out[i][block] = np.broadcast_to(values[i], (len(values[i]),) + cases)
        if not last:
            new = propagate_interval(coef, state) if at_times is None else at_times.end()
            state = tuple(np.asarray(v) for v in new)
    return States(*out), run_truncation(error, reach)


def _blocks(index):
    """Index sets of at most :data:`BLOCK` samples covering ``index``.

    Sorted times make each interval's samples contiguous: the blocks are then
    slices (views, no gather)."""
    if index[-1] - index[0] == index.size - 1:
        return [slice(lo, min(lo + BLOCK, index[-1] + 1)) for lo in range(index[0], index[-1] + 1, BLOCK)]
    return [index[lo : lo + BLOCK] for lo in range(0, index.size, BLOCK)]


def _case_intervals(schedule, burn, subdivide):
    """Intervals with per-case ends, for thrust tables that differ per case."""
    table = np.asarray(burn.times, dtype=float)
    start, end = float(schedule[0][0]), float(schedule[-1][1])
    cases = table.shape[1:]
    # Each cut once: the schedule's edges, the table's rows, the subdivisions.
    bounds = sorted({float(t) for seg in schedule for t in seg[:2]})
    cuts = [np.full(cases, t) for t in bounds] + list(table)
    for t0, t1 in zip(table[:-1], table[1:]):
        cuts.extend(t0 + (t1 - t0) * k / subdivide for k in range(1, subdivide))
    edges = np.sort(np.clip(np.stack(cuts), start, end), axis=0)
    starts = np.array([seg[0] for seg in schedule])
    loads = np.array([seg[2] for seg in schedule], dtype=float)
    tol = time_tolerance(end)
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        if not np.any(b - a > tol):
            continue  # empty in every case (a cut shared by all)
        index = np.clip(np.searchsorted(starts, 0.5 * (a + b), side="right") - 1, 0, len(schedule) - 1)
        out.append((a, b, tuple(loads[index, k] for k in range(6))))
    return out


#: Chebyshev nodes of a coast interval (past burnout, no axial torque): its
#: coefficients are constant, so every series is its leading term and the
#: phases are linear in time, which three nodes integrate exactly.
COAST_NODES = 3


def _coasting(burn, load, a, b, schedule) -> bool:
    """Whether ``[a, b]`` is a coast in every case where it is not empty: past burnout, no axial torque.

    There the body, the loads and the spin are constant (no thrust and no
    propellant flow, so no jet damping either; ``docs/theory/burn.md``), and
    the adiabatic series reduce to the seed paper's constant-coefficient
    closed form (eqs. (3) to (29); ``docs/theory/seed-model.md``):
    :data:`COAST_NODES` nodes and no derivative terms give it to round-off.
    In a dispersion study the last interval of each case is such a coast
    after its own burnout, or empty when the burn outlasts the run.
    """
    if burn is None or not np.all(np.asarray(load[2]) == 0.0):
        return False
    tol = time_tolerance(float(schedule[-1][1]))
    a, b = np.asarray(a), np.asarray(b)
    return bool(np.all((a >= np.asarray(burn.times)[-1] - tol) | (b - a <= tol)))


def final_state(
    state0,
    body,
    schedule,
    *,
    burn=None,
    positions=True,
    subdivide=1,
    nodes=None,
    order=ORDER,
    estimate=True,
    check=True,
    threshold=None,
):
    """State at the end of a schedule, vectorised over cases (stage one and two).

    Parameters
    ----------
    state0 : sequence of 12
        State at the schedule's start; arrays broadcast over cases.
    body : sequence of 5
        ``D1, D2, D3, lam, mass`` (at ignition with a burn); arrays allowed.
    schedule : sequence of (t_start, t_end, load6)
        Contiguous load segments; load components may be case arrays.
    burn : spinaxis.propulsion.Burn, optional
        The motor; its fields may be case arrays, its table ``(K, cases)``
        when the burn time is dispersed.
    positions : bool, optional
        If False, skip the displacements (None in the result).
    subdivide : int, optional
        Intervals per thrust-table segment.
    nodes : int, optional
        Chebyshev nodes per interval (default: chosen per interval,
        :func:`spinaxis.burn.series.nodes_for`).
    order : int, optional
        Terms of each adiabatic series after the leading one (default
        :data:`spinaxis.burn.series.ORDER`); a dispersion study takes 2, with 5 nodes and no
        estimate (:data:`spinaxis.montecarlo.motor.PREDICTOR`, where its accuracy is measured).
    estimate : bool, optional
        If False, skip the truncation estimate (the returned error is zero,
        infinite where the spin is unstable).
    check : bool, optional
        Apply the closed forms' rule (:func:`spinaxis.guard.closed_form`):
        refuse a diverging series (the truncation estimate at
        :data:`spinaxis.guard.SERIES_LIMIT`, naming ``initial.rates[2]``)
        or a non-finite state with a :class:`~spinaxis.errors.ModelError`;
        flag the truncation estimate above ``threshold`` with a
        :class:`~spinaxis.errors.ValidityWarning`.
        False returns both as they are, for a caller that must skip the rule
        for speed and checks the cases itself (the Monte Carlo,
        :mod:`spinaxis.montecarlo.screen`).
    threshold : float, optional
        Flag threshold of the check (default :data:`spinaxis.validity.THRESHOLD`).

    Returns
    -------
    States
        The final state, each component of the cases' shape.
    error : ndarray
        The truncation estimate, a fraction of the run's motion, per case:
        the worst interval's, weighted by its reach against the run's
        (:func:`spinaxis.burn.series.run_truncation`; see
        :class:`spinaxis.burn.forced.Coefficients`).

    Raises
    ------
    ModelError
        With ``check``: a diverging series or a non-finite state.
    """
    with np.errstate(**QUIET):
        out, error = _final_state(state0, body, schedule, burn, positions, subdivide, nodes, order, estimate)
    if check:
        out = guard.schedule_end(out, truncation=error, threshold=threshold)
    return out, error


def _final_state(state0, body, schedule, burn, positions, subdivide, nodes, order, estimate):
    """:func:`final_state`, inside its ``np.errstate``."""
    per_case = burn is not None and np.ndim(burn.times) > 1
    parts = _case_intervals(schedule, burn, subdivide) if per_case else intervals(schedule, burn, subdivide=subdivide)
    state = tuple(np.asarray(x, dtype=float) for x in state0)
    if not positions:
        state = (*state[:9], np.zeros(()), np.zeros(()), np.zeros(()))
    error, reach = np.zeros(()), np.zeros(())
    for a, b, load in parts:
        coast = _coasting(burn, load, a, b, schedule)
        coef = coefficients(
            state[2],
            body,
            load,
            burn,
            a,
            b,
            nodes=COAST_NODES if coast else nodes,
            order=0 if coast else order,
            positions=positions,
            estimate=estimate,
        )
        new = propagate_interval(coef, state, positions=positions)
        moving = np.asarray(coef.half_length) > 0
        if not positions:
            new = (*new[:9], state[9], state[10], state[11])
        state = tuple(np.where(moving, n, s) for n, s in zip(new, state))
        error = np.fmax(error, np.where(moving, coef.error, 0.0))
        reach = np.fmax(reach, np.where(moving, coef.reach, 0.0))
    if not positions:
        state = (*state[:9], None, None, None)
    return States(*state), run_truncation(error, reach)


#: Affine state components: for a given spin history the closed form is linear in these
#: (``docs/theory/burn.md``, eqs. (eq-burn-constants) to (eq-burn-axial-displacement)).
AFFINE_STATE = (0, 1, 3, 4, 6, 7, 8, 9, 10, 11)
#: Affine load components: the transverse torques and forces.
AFFINE_LOAD = (0, 1, 3, 4)


def affine_map(state0, body, schedule, slots, *, burn=None, positions=True, subdivide=1, nodes=None, check=True):
    """The final state as an exact affine map of chosen transverse inputs.

    Parameters
    ----------
    state0 : sequence of 12 floats
        Initial state (the values of the slots are ignored).
    body : sequence of 5 floats
        ``D1, D2, D3, lam, mass`` (at ignition with a burn).
    schedule : sequence of (t_start, t_end, load6)
        Load segments (the values of the slots are ignored).
    slots : sequence of tuple
        The inputs: ``("state", k)`` with ``k`` in :data:`AFFINE_STATE`, or
        ``("load", j, k)`` for component ``k`` in :data:`AFFINE_LOAD` of
        segment ``j``.
    burn, positions, subdivide, nodes
        As for :func:`final_state`.
    check : bool, optional
        Refuse a diverging series (naming ``initial.rates[2]``) or a
        non-finite map (:func:`spinaxis.guard.closed_form`, without the
        validity flag: the columns are not states of a run; the spin history,
        which decides the series, does not depend on the slots).  False
        skips the check for speed.

    Returns
    -------
    base : ndarray, shape (12,)
        The final state with every slot at zero (NaN for skipped positions).
    jacobian : ndarray, shape (12, len(slots))
        ``final(e_k) - final(0)`` per slot; ``final = base + jacobian @
        values``, exactly unless the slots mix a transverse force with an
        input the attitude depends on (see Notes).

    Raises
    ------
    ModelError
        For a slot the motion is not linear in; with ``check``, a diverging
        series or a non-finite map.

    Notes
    -----
    The axial velocity and displacement hold ``Im(conj(f) Gamma)``
    (``docs/theory/burn.md``, eq. (eq-burn-axial-velocity)): a transverse
    force slot (``f1``, ``f2``) times the attitude, which the slots ``p, q,
    psi, phi, M1, M2`` move.  With slots of both kinds ``v3`` and ``x3`` miss
    that product (measured on the default burn of ``tests/test_burn.py``
    with a ``psi`` or ``M1`` slot and an ``f1`` slot: 1e-8 of ``x3``); the
    other components are exact.
    """
    for slot in slots:
        if slot[0] == "state" and slot[1] not in AFFINE_STATE:
            raise ModelError(f"the closed form is not linear in state component {slot[1]}; it must be a number")
        if slot[0] == "load" and slot[2] not in AFFINE_LOAD:
            raise ModelError("the closed form is linear in M1, M2, f1 and f2 only: M3 and f3 must be numbers")
    size = 1 + len(slots)
    unit = {slot: np.eye(size)[1 + n] for n, slot in enumerate(slots)}

    def column(value, key):
        return unit[key] if key in unit else np.full(size, float(value))

    state = [column(v, ("state", k)) for k, v in enumerate(state0)]
    sched = [
        (a, b, tuple(column(v, ("load", j, k)) for k, v in enumerate(load))) for j, (a, b, load) in enumerate(schedule)
    ]
    out, error = final_state(
        state, body, sched, burn=burn, positions=positions, subdivide=subdivide, nodes=nodes, check=False
    )
    if check:
        # The columns share one spin history: the worst of each component over them is checked, so an
        # error names no column as a case.
        with np.errstate(invalid="ignore"):
            worst = [None if v is None else np.max(np.abs(np.asarray(v, dtype=float))) for v in out]
        guard.closed_form(worst, truncation=np.max(error), spin=state0[2], flag="ignore")
    values = np.stack([np.full(size, np.nan) if v is None else np.asarray(v, dtype=float) for v in out])
    return values[:, 0], values[:, 1:] - values[:, :1]


def affine_final_state(state0, body, schedule, *, burn=None, positions=True, subdivide=1, nodes=None, check=True):
    """:func:`~spinaxis.burn.kernels.final_state` with CasADi symbols in its affine inputs.

    The burning motion is linear in the transverse state (``p, q, psi,
    phi``, velocity, position) and in the transverse loads (``M1, M2, f1,
    f2``) for a given spin history, so :func:`affine_map` at the symbolic
    entries is exact, and the result is ``base + J u`` in CasADi.

    Parameters
    ----------
    state0, body, schedule, burn, positions, subdivide, nodes
        As for :func:`final_state`; CasADi symbols are allowed in the affine
        components of ``state0`` and of each load; ``r``, ``theta``, ``M3``,
        ``f3``, the body and the times must be numbers.
    check : bool, optional
        Check the numeric affine map behind the expression, as
        :func:`affine_map` does (a symbolic result cannot be checked).

    Returns
    -------
    States
        CasADi expressions (floats where nothing symbolic enters).
    """
    import casadi as ca

    from .. import backend as bk

    if any(bk.is_casadi(x) for seg in schedule for x in seg[:2]) or any(bk.is_casadi(x) for x in body):
        raise ModelError("with a burn or a changing spin, the schedule times and the body must be numbers")
    symbols = [(("state", k), v) for k, v in enumerate(state0) if bk.is_casadi(v)]
    symbols += [(("load", j, k), v) for j, seg in enumerate(schedule) for k, v in enumerate(seg[2]) if bk.is_casadi(v)]
    numeric_state = [0.0 if bk.is_casadi(v) else v for v in state0]
    numeric_schedule = [(a, b, tuple(0.0 if bk.is_casadi(v) else v for v in load)) for a, b, load in schedule]
    base, jac = affine_map(
        numeric_state,
        body,
        numeric_schedule,
        [slot for slot, _ in symbols],
        burn=burn,
        positions=positions,
        subdivide=subdivide,
        nodes=nodes,
        check=check,
    )
    if not symbols:
        return States(*(None if not positions and k >= 9 else float(base[k]) for k in range(12)))
    u = ca.vertcat(*(value for _, value in symbols))
    parts = [base[k] + ca.mtimes(ca.DM(jac[k : k + 1, :]), u) for k in range(12)]
    return States(*(None if not positions and k >= 9 else parts[k] for k in range(12)))
