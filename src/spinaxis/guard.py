"""The one rule every closed-form entry point applies to its result.

The closed forms (:mod:`spinaxis.analytic`, :mod:`spinaxis.burn`) return a
number wherever their arithmetic does, also outside the small-angle domain
where that number means nothing.  :func:`closed_form` is the rule all of
them call on a numeric result (:func:`spinaxis.analytic.propagate`,
:func:`~spinaxis.analytic.propagate_schedule`,
:func:`~spinaxis.analytic.final_state`, :func:`spinaxis.burn.final_state`,
:func:`~spinaxis.burn.affine_map`, :func:`~spinaxis.burn.affine_final_state`
and the Monte Carlo's kernel):

1. **refused**, with a :class:`~spinaxis.errors.ModelError` naming the
   field: a burn predictor whose adiabatic series diverges (its truncation
   estimate, the last kept term of the series over the first, reaches
   :data:`spinaxis.guard.SERIES_LIMIT`; docs/theory/burn.md, "The
   adiabatic closed form"), and any non-finite component;
2. **flagged**, with a :class:`~spinaxis.errors.ValidityWarning`: a
   truncation estimate above the validity threshold
   (:data:`spinaxis.validity.THRESHOLD`, the series' own error as a
   fraction of its leading term), or, where a caller passes the two ends of
   the run, an endpoint bound of the dropped small-angle terms
   (:func:`spinaxis.validity.endpoint_bound`) above it (the ukf's process
   model, which raises on it).  The final-state entry points
   (:func:`schedule_end`) do not: from two ends alone that bound is far
   above the error of sound results.  Where the whole trajectory exists,
   :func:`spinaxis.simulate.simulate` forms the trajectory estimate
   (:func:`spinaxis.validity.estimate`) and flags it itself.

Callers that must skip the rule for speed pass ``check=False`` to the entry
point (documented there) and apply the rule, or their own count of the
cases, where it matters: the Monte Carlo screens its cases
(:mod:`spinaxis.montecarlo.screen`) and refuses a nominal case the rule
refuses; the optimiser checks its design at the numeric solution.  A
predictor that must stay in its domain raises on a flag too
(``flag="raise"``: the ukf's process model in a burn), and the closed loop
and the ukf then refuse or fall back to the truth model as
``loop.outside_domain`` / ``estimator.outside_domain`` say.  CasADi
expressions cannot be checked symbolically: the affine map behind them is
checked instead (the spin history, which decides the series, does not
depend on the symbolic inputs).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from .errors import ModelError, ValidityWarning
from .quantities import STATE_NAMES, States

__all__ = ["SERIES_LIMIT", "SPIN_FIELD", "closed_form", "schedule_end", "series", "finite", "truncation_message"]

#: Truncation estimate of the burn predictor (last kept term of its adiabatic
#: series over the first, :mod:`spinaxis.burn`) at which the series is taken
#: to diverge and the result is refused: on the default burn (transverse
#: rates 0.01, 0.005 rad/s) it is 4.0e-5 at 6.28 rad/s of spin, 0.042 at 0.3
#: rad/s and 0.62 at 0.1 rad/s (accepted and flagged), 1.4 at 0.07 rad/s and
#: 15 at 0.03 rad/s (refused).
SERIES_LIMIT = 1.0

#: The field a diverging series is blamed on: the spin of the initial state
#: (the series needs the nutation fast against the burn's changes).
SPIN_FIELD = "initial.rates[2]"


def _where(bad: np.ndarray) -> str:
    """`` (case k of n)`` for a per-case array with an offending case, else ``""``."""
    if bad.ndim == 0 or bad.size <= 1:
        return ""
    k = int(np.flatnonzero(bad.ravel())[0])
    return f" (case {k} of {bad.size}, {int(np.sum(bad))} cases)"


def series(truncation: Any, spin: Any, *, field: str = SPIN_FIELD) -> float:
    """Refuse a burn predictor whose adiabatic series diverges.

    Parameters
    ----------
    truncation : float or ndarray
        The predictor's truncation estimate per case (last kept term of its
        adiabatic series over the first; docs/theory/burn.md, "The adiabatic
        closed form"); NaN counts as diverged.
    spin : float or ndarray
        The spin the series was built on, rad/s (named in the message).
    field : str, optional
        The input field the spin comes from.

    Returns
    -------
    float
        The worst truncation estimate (below :data:`spinaxis.guard.SERIES_LIMIT`).

    Raises
    ------
    ModelError
        Naming ``field`` where the estimate reaches the limit.
    """
    estimate = np.asarray(truncation, dtype=float)
    bad = ~(estimate < SERIES_LIMIT)
    if np.any(bad):
        worst = float(np.max(np.where(np.isnan(estimate), np.inf, estimate)))
        rates = np.abs(np.broadcast_to(np.asarray(spin, dtype=float), estimate.shape)) if estimate.ndim else spin
        slowest = float(np.min(np.abs(np.asarray(rates, dtype=float)[bad] if estimate.ndim else rates)))
        raise ModelError(
            f"the burning closed form does not hold here: its adiabatic series diverges (last term {worst:.3g} "
            f"times the first) because the nutation is too slow for the burn's changes (spin r = {slowest:.3g} "
            f"rad/s, {field}){_where(bad)}; use the numeric model (--model numeric)"
        )
    return float(np.max(estimate)) if estimate.size else 0.0


def truncation_message(worst: float, threshold: float) -> str | None:
    """The flag of a truncation estimate above the threshold, or None.

    Parameters
    ----------
    worst : float
        The worst truncation estimate (a fraction of the series' leading term).
    threshold : float
        Flag threshold, a fraction.

    Returns
    -------
    str or None
    """
    if not worst > threshold:
        return None
    return f"burn series truncation estimate {worst * 100:.3g} % of its leading term"


def finite(out: Any) -> States:
    """The 12 outputs (None allowed), refused if any holds an inf or NaN.

    Parameters
    ----------
    out : sequence of 12
        A closed-form state (arrays over times or cases; None for skipped
        displacements).

    Returns
    -------
    States

    Raises
    ------
    ModelError
        Naming the first non-finite component: a non-finite input, or an
        unstable spin integrated for so long that it overflowed.
    """
    arrays = States(*out)
    present = [arr for arr in arrays if arr is not None]
    if all(np.ndim(arr) == 0 for arr in present) and math.isfinite(sum(abs(float(arr)) for arr in present)):
        return arrays  # one case of numbers: no array reductions (a tenth of their cost)
    for name, arr in zip(STATE_NAMES, arrays):
        if arr is None:
            continue
        if not np.isfinite(np.sum(arr)):  # one reduction; the sum of finite values stays finite here
            bad = ~np.isfinite(np.asarray(arr, dtype=float))
            if np.any(bad):
                raise ModelError(
                    f"the closed form overflowed in {name}{_where(bad)}: an input is not finite, or the spin is "
                    "unstable and the horizon too long for a small-angle solution"
                )
    return arrays


def closed_form(
    out: Any,
    *,
    truncation: Any = None,
    start: Any = None,
    body: Any = None,
    duration: float | None = None,
    threshold: float | None = None,
    spin: Any = None,
    field: str = SPIN_FIELD,
    flag: str = "warn",
    quantities: tuple[str, ...] | None = None,
    stacklevel: int = 2,
) -> States:
    """Apply the rule of the module notes to one closed-form result.

    Parameters
    ----------
    out : sequence of 12
        The result (numbers or arrays; None for skipped displacements).
    truncation : float or ndarray, optional
        The burn predictor's truncation estimate per case; None for the
        constant-coefficient closed form (nothing to truncate).
    start : sequence of 12, optional
        The state at the start of the run: with ``body`` and ``duration``,
        the endpoint bound of the small-angle terms is formed
        (:func:`spinaxis.validity.endpoint_bound`).
    body : sequence of 5, optional
        ``D1, D2, D3, lam, mass`` (at ignition with a burn).
    duration : float, optional
        Length of the run, s.
    threshold : float, optional
        Flag threshold, a fraction (default :data:`spinaxis.validity.THRESHOLD`).
    spin : float or ndarray, optional
        The spin the series was built on, rad/s, for the message (default
        ``start[2]``, else the final spin).
    field : str, optional
        The input field a diverging series is blamed on.
    flag : {"warn", "raise", "ignore"}, optional
        What a flagged result does: emit a
        :class:`~spinaxis.errors.ValidityWarning` (default), raise a
        :class:`~spinaxis.errors.ModelError` (a caller whose predictor must
        stay in its domain: the ukf), or nothing (refusal only: a caller
        that counts its flagged cases itself).
    quantities : tuple of str, optional
        The quantities of the endpoint bound that may flag (default all of
        :data:`spinaxis.validity.QUANTITIES`; a caller that carries no
        velocity passes ``("rates", "attitude")``).
    stacklevel : int, optional
        Of the warning, counted from the caller of this function.

    Returns
    -------
    States
        ``out``, checked.

    Raises
    ------
    ModelError
        A diverging series (naming ``field``) or a non-finite component; a
        flagged result with ``flag="raise"``.
    """
    from . import validity

    if flag not in ("warn", "raise", "ignore"):
        raise ModelError(f"flag: must be 'warn', 'raise' or 'ignore', got {flag!r}")

    limit = validity.THRESHOLD if threshold is None else float(threshold)
    worst = 0.0
    if truncation is not None:
        if spin is None:
            spin = out[2] if start is None else start[2]
        worst = series(truncation, spin, field=field)
    states = finite(out)
    if flag == "ignore":
        return states
    series_flag = truncation_message(worst, limit)
    parts = [] if series_flag is None else [series_flag]
    flagged: tuple[str, ...] = ()
    if start is not None and body is not None and duration is not None:
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            bound = validity.endpoint_bound(start, states, body, duration, threshold=limit)
        flagged = tuple(name for name in bound.quantities() if quantities is None or name in quantities)
        parts += [f"{name} bound {float(np.max(getattr(bound, name))) * 100:.3g} % of its motion" for name in flagged]
    if parts:
        message = (
            "the small-angle closed form is leaving its domain: "
            + "; ".join(parts)
            + f" (threshold {limit * 100:g} %); check with --model numeric"
        )
        if flag == "raise":
            raise ModelError(message)
        names = flagged + (() if series_flag is None else ("series",))
        warnings.warn(ValidityWarning(message, names), stacklevel=stacklevel + 1)
    return states


def schedule_end(out: Any, *, truncation: Any = None, threshold=None) -> States:
    """:func:`closed_form` of the final state of a schedule: refusal and the truncation's flag.

    The endpoint bound is not formed here: from the two ends alone it is no
    estimate of a final state's error (an attitude that comes back near its
    start makes any error a large fraction of that change: 7.6 times the
    motion on an ordinary uncontrolled design case), so it would flag sound
    results; the trajectory estimate flags them where a trajectory exists.

    Parameters
    ----------
    out : sequence of 12
        The state at the end of the schedule.
    truncation : float or ndarray, optional
        The burn predictor's truncation estimate per case.
    threshold : float, optional
        Flag threshold (default :data:`spinaxis.validity.THRESHOLD`).

    Returns
    -------
    States
        ``out``, checked; a warning points at the caller of the entry point
        that called this function.
    """
    return closed_form(out, truncation=truncation, threshold=threshold, stacklevel=3)
