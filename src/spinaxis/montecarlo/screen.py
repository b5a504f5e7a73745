r"""How many cases of a study leave the small-angle domain: the validity count.

Every closed-form result carries an estimate of its own error against the
nonlinear motion (:mod:`spinaxis.validity`), as a fraction of the motion of
the rates, the attitude and the velocity; a case is *flagged* when one of
them passes the threshold (:data:`spinaxis.validity.THRESHOLD`, 1 %).  That
estimate integrates along a trajectory that resolves the spin, while a
study evaluates each case at ``t = duration`` only: a trajectory for each
of a million cases would cost a thousand times the study.  The count takes
three steps.

1. **Nominal.**  The trajectory estimate of the nominal case (no deviation)
   on the plan's validity grid, ``linspace(0, duration,
   plan.validity_samples)`` (the spin-resolving grid of
   :func:`spinaxis.simulate.validity_grid`), and the endpoint bound
   (:func:`spinaxis.validity.endpoint_bound`) of its two ends
   (:class:`Screen`).
2. **Screen**, in every chunk, from the states at the two ends that the
   study computes anyway: the *scaled estimate* of a case is, per quantity,
   the nominal estimate times ``endpoint_bound(case) /
   endpoint_bound(nominal)``.  Where the nominal bound of a quantity is zero
   or not finite (a symmetric nominal body has no rate term: the bound is
   0), it cannot be scaled, and the case is a candidate as soon as its own
   bound is not zero.  The cases whose scaled estimate passes
   :data:`SCREEN_FRACTION` of the threshold (a third), or whose initial tilt
   is beyond :data:`spinaxis.validity.TILT_LIMIT`, are *candidates*; the
   others count as not flagged.
3. **Confirmation.**  Each candidate's own trajectory estimate
   (:func:`case_validity`: :func:`spinaxis.analytic.propagate_schedule`,
   the burn predictor with a motor, on the validity grid, then
   :func:`spinaxis.validity.of_run`), when there are at most
   :data:`CONFIRM_CASES` (200) candidates: the count is then exact
   (``method = "trajectory"``).  With more candidates, a uniform sample of
   :data:`CONFIRM_CASES` of them is confirmed and the count is estimated
   from it, with its 95 % Wilson range (``method = "sampled"``).  Each chunk
   hands on its candidates in a random order of its own stream, with their
   deviations (:func:`chunk_candidates`), and :func:`choose` takes the first
   ``k_i`` of chunk ``i``, the ``k_i`` drawn from the multivariate
   hypergeometric law of the chunks' counts: a uniform sample of all the
   candidates, without drawing any chunk again.  The cases are estimated
   :data:`BATCH_CASES` at a time, burning ones too
   (:mod:`spinaxis.montecarlo.batch`).

Why the unconfirmed candidates are sampled rather than counted by their
scaled estimate: the endpoint bound follows the trajectory estimate only
loosely.  On 2000 cases of the default burn and of the constant-mass
example (their default dispersions, seed 5), the ratio of the estimate to
the bound spread over 3 to 6 decades per quantity (correlation of their
logarithms 0.36 to 0.68), and the scaled estimate passed the threshold on
every case, where the cases' own estimates flagged 1.15 % (burn) and none
(constant mass).  Counting by it would have called nearly every case
flagged; a sample of the candidates estimates the count without that bias.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ModelError
from ..progress import Progress, report
from ..validity import QUANTITIES, TILT_LIMIT, Validity, endpoint_bound, endpoint_rates, of_run
from ..validity import estimate as validity_estimate
from .executor import Executor
from .plan import Plan, validity_times
from .sampling import CaseInputs, case_inputs

__all__ = [
    "BATCH_CASES",
    "CONFIRM_CASES",
    "SCREEN_FRACTION",
    "Screen",
    "ValidityCount",
    "case_validity",
    "Confirmation",
    "Candidates",
    "chunk_candidates",
    "choose",
    "confirm",
    "count_flagged",
    "validity_times",
]

#: Largest number of candidates confirmed by their own trajectory estimate;
#: beyond it a sample of this size is confirmed.  A trajectory estimate costs
#: far more than a closed-form case (burning confirmations are batched,
#: :mod:`spinaxis.montecarlo.batch`), so the size bounds the confirmation to a
#: fraction of the closed-form run of a million cases (the timings are in
#: docs/benchmarks.md, "The Monte Carlo").
CONFIRM_CASES = 200

#: A case is a candidate when its scaled estimate passes this fraction of
#: the threshold.
SCREEN_FRACTION = 1.0 / 3.0

#: Cases whose trajectory estimates are evaluated together (their
#: trajectories take ``validity_samples`` x 12 x 8 bytes each).
BATCH_CASES = 50

_FORCES = ("f1", "f2", "f3")

#: Entropy tag that separates the stream choosing the confirmed sample from
#: the chunk streams and the spot-check's.
_SAMPLE_TAG = 0x56414C4944

#: Two-sided 95 % normal quantile, for the Wilson range of a sampled count.
_Z95 = 1.959963984540054


def case_validity(plan: Plan, cases: CaseInputs) -> Validity:
    """The trajectory estimate of a case's closed form (its own error estimate).

    Parameters
    ----------
    plan : Plan
        The study (its validity grid and threshold).
    cases : CaseInputs
        Kernel inputs of one case, floats (:func:`spinaxis.montecarlo.case_inputs`).

    Returns
    -------
    Validity
        Fractions of the motion of rates, attitude and velocity
        (:func:`spinaxis.validity.of_run`), ``method = "trajectory"``;
        infinite when the closed form overflows on the grid (an unstable
        spin over a long run: certainly outside the domain) or its series
        diverges.  With the burn predictor the fractions include its
        truncation, as :func:`spinaxis.simulate.simulate` reports it
        (:func:`spinaxis.validity.of_run` with ``truncation``).
    """
    from .. import analytic, guard

    t = validity_times(plan)
    report: dict[str, Any] = {}
    try:
        # The study reports unstable spins and flagged cases itself, once: the rule refuses only here.
        with np.errstate(over="ignore", invalid="ignore"):
            states = analytic.propagate_schedule(
                cases.state0, cases.body, cases.schedule, t, burn=cases.burn, warn=False, check=False, report=report
            )
        truncation = float(report.get("truncation", 0.0))
        states = guard.closed_form(states, truncation=truncation, spin=cases.state0[2], flag="ignore")
    except ModelError:  # the inputs were checked: the closed form overflowed or its series diverges
        return Validity(math.inf, math.inf, math.inf, threshold=plan.validity_threshold)
    return of_run(
        t,
        states,
        cases.body,
        cases.schedule,
        burn=cases.burn,
        truncation=report.get("truncation"),
        threshold=plan.validity_threshold,
    )


def _scalar(value: Any) -> float:
    return float(np.asarray(value, dtype=float))


@dataclass(frozen=True)
class Screen:
    """The nominal case's estimates that scale every case's endpoint bound.

    Parameters
    ----------
    nominal : tuple of 3 float
        Trajectory estimate of the nominal case, fractions of the motion of
        rates, attitude, velocity (:data:`spinaxis.validity.QUANTITIES`).
    bound : tuple of 3 float
        Endpoint bound of the nominal case, the same quantities.
    threshold : float
        Flag threshold, fraction of the motion.
    """

    nominal: tuple[float, float, float]
    bound: tuple[float, float, float]
    threshold: float

    @classmethod
    def of_nominal(cls, plan: Plan, cases: CaseInputs, final: Any) -> Screen:
        """The screen of a study from its nominal case.

        Parameters
        ----------
        plan : Plan
            The study.
        cases : CaseInputs
            Kernel inputs of the nominal case (floats).
        final : sequence of 12
            Its closed-form state at ``t = duration``, as the chunks compute it.

        Returns
        -------
        Screen
        """
        estimate = case_validity(plan, cases)
        bound = endpoint_bound(cases.state0, final, cases.body, plan.duration)
        return cls(
            nominal=tuple(_scalar(getattr(estimate, q)) for q in QUANTITIES),
            bound=tuple(_scalar(np.ravel(getattr(bound, q))[0]) for q in QUANTITIES),
            threshold=plan.validity_threshold,
        )

    def scaled(self, state0: Any, final: Any, body: Any, duration: float) -> np.ndarray:
        """Per case, the largest scaled estimate over the quantities.

        Parameters
        ----------
        state0, final : sequence of 12
            States of the cases at the start and at ``t = duration`` (arrays
            over the cases, or floats).
        body : sequence of 5
            ``D1, D2, D3, lam, mass`` of the cases at the start.
        duration : float
            Length of the run, s.

        Returns
        -------
        ndarray, shape (n,)
            Fraction of the motion; ``inf`` where the nominal bound cannot
            scale the case's (module notes).  Never NaN.
        """
        bound = endpoint_bound(state0, final, body, duration)
        n = max(np.size(state0[0]), np.size(final[0]), 1)
        worst = np.zeros(n)
        for k, name in enumerate(QUANTITIES):
            worst = np.fmax(worst, self._scale(k, getattr(bound, name), n))
        return worst

    def _scale(self, k: int, case: Any, n: int) -> np.ndarray:
        """Quantity ``k`` of the cases' endpoint bounds as a scaled estimate, shape (n,)."""
        case = np.broadcast_to(np.asarray(case, dtype=float), (n,))
        nominal, reference = self.nominal[k], self.bound[k]
        if reference > 0.0 and math.isfinite(reference):
            with np.errstate(invalid="ignore", over="ignore"):
                value = nominal * (case / reference)
        else:
            value = np.where(case > 0.0, np.inf, nominal)
        return np.where(np.isnan(value), np.inf, value)

    def candidates(self, state0: Any, final: Any, body: Any, duration: float) -> np.ndarray:
        """Which cases need their own trajectory estimate.

        Parameters
        ----------
        state0, final : sequence of 12
            States of the cases at the start and at ``t = duration``.
        body : sequence of 5
            ``D1, D2, D3, lam, mass`` of the cases at the start.
        duration : float
            Length of the run, s.

        Returns
        -------
        ndarray of bool, shape (n,)
            Scaled estimate above :data:`SCREEN_FRACTION` of the threshold,
            or an initial tilt beyond :data:`spinaxis.validity.TILT_LIMIT`.

        Notes
        -----
        The rates are scaled first, from their own bound
        (:func:`spinaxis.validity.endpoint_rates`), and the whole endpoint
        bound is formed only for the cases they leave: with a symmetric
        nominal body every asymmetric case is a candidate on its rates
        alone (module notes), and the attitude and velocity bounds of those
        cases could not change the verdict.
        """
        limit = SCREEN_FRACTION * self.threshold
        n = max(np.size(state0[0]), np.size(final[0]), 1)
        tilt = np.hypot(np.asarray(state0[3], dtype=float), np.asarray(state0[4], dtype=float))
        out = np.array(np.broadcast_to(tilt > TILT_LIMIT, (n,)))
        out |= self._scale(0, endpoint_rates(state0, final, body, duration), n) > limit
        rest = np.flatnonzero(~out)
        if rest.size:

            def pick(value):
                return value if np.ndim(value) == 0 else np.broadcast_to(np.asarray(value, dtype=float), (n,))[rest]

            parts = [tuple(pick(x) for x in group[:9]) for group in (state0, final)]
            out[rest] = self.scaled(*parts, tuple(pick(x) for x in body), duration) > limit
        return out


@dataclass(frozen=True)
class Confirmation:
    """One case's own trajectory estimate.

    Parameters
    ----------
    case : int
        Case number.
    fractions : tuple of 3 float
        Estimated error over the motion of rates, attitude, velocity.
    """

    case: int
    fractions: tuple[float, float, float]


def _batch_fractions(plan: Plan, deltas: dict[str, np.ndarray]) -> np.ndarray | None:
    """The trajectory estimates of a batch of constant-mass cases in one
    vectorised evaluation, shape (cases, 3); None if the closed form
    overflows on one of them (the caller then takes them one by one).

    The same numbers as :func:`case_validity` case by case: the closed form
    broadcasts over the cases, and the force of a case at each sample is the
    nominal load of :func:`spinaxis.model.loads_at` plus the case's bias, as
    :func:`spinaxis.montecarlo.case_inputs` adds it to every segment."""
    from .. import analytic
    from ..model import loads_at

    cases = case_inputs(plan, deltas)
    t = validity_times(plan)
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            # The estimate reads no displacement: skip it (a third of the trajectory).
            states = analytic.propagate_schedule(
                cases.state0, cases.body, cases.schedule, t, warn=False, positions=False
            )
    except ModelError:
        return None
    nominal = loads_at(plan.schedule, t)
    force = [nominal[:, 3 + k][:, None] + np.asarray(deltas.get(name, 0.0)) for k, name in enumerate(_FORCES)]
    n = max(np.size(v) for v in deltas.values()) if deltas else 1
    estimate = validity_estimate(
        t, states, cases.body[:3], force, cases.body[4], lam=cases.body[3], threshold=plan.validity_threshold
    )
    return np.stack([np.broadcast_to(np.asarray(getattr(estimate, q), dtype=float), (n,)) for q in QUANTITIES], 1)


def _case_fractions(plan: Plan, deltas: dict[str, np.ndarray], k: int) -> list[float]:
    """:func:`case_validity` of case ``k`` of the deviations, as three fractions."""
    estimate = case_validity(plan, case_inputs(plan, {name: float(values[k]) for name, values in deltas.items()}))
    return [_scalar(getattr(estimate, q)) for q in QUANTITIES]


def confirm(plan: Plan, cases: tuple[int, ...], deltas: dict[str, np.ndarray]) -> list[Confirmation]:
    """The trajectory estimates of some cases (a task).

    They are evaluated :data:`BATCH_CASES` at a time: a constant-mass study
    in one evaluation of the closed form, which broadcasts over the cases
    (one by one if it overflows on one of them); a burning or spin-changing
    one with :func:`spinaxis.montecarlo.batch.burn_fractions`, one
    coefficient evaluation per interval for the batch although each case has
    its own thrust table.

    Parameters
    ----------
    plan : Plan
        The study.
    cases : tuple of int
        Case numbers.
    deltas : dict of str to ndarray
        Their deviations, one value per case (:func:`spinaxis.montecarlo.sample_chunk`).

    Returns
    -------
    list of Confirmation
        In the order of ``cases``.
    """
    from ..resources import reuse_freed_memory
    from .batch import burn_fractions

    reuse_freed_memory()  # as for the chunks (spinaxis.montecarlo.run_chunk)
    fractions = np.empty((len(cases), len(QUANTITIES)))
    for first in range(0, len(cases), BATCH_CASES):
        part = {name: values[first : first + BATCH_CASES] for name, values in deltas.items()}
        batch = burn_fractions(plan, part) if plan.changing else _batch_fractions(plan, part)
        if batch is None:
            batch = [_case_fractions(plan, part, k) for k in range(len(cases[first : first + BATCH_CASES]))]
        fractions[first : first + BATCH_CASES] = batch
    return [Confirmation(int(case), tuple(float(x) for x in row)) for case, row in zip(cases, fractions)]


@dataclass(frozen=True)
class Candidates:
    """The candidates of one chunk, and the sample of them it hands on.

    Parameters
    ----------
    count : int
        Cases of the chunk that the screen passed on.
    cases : ndarray of int
        At most :data:`CONFIRM_CASES` of them (all when there are no more),
        in a random order drawn from the chunk's own stream
        (:func:`chunk_candidates`); case numbers.
    deltas : dict of str to ndarray
        Their deviations, in the same order.
    """

    count: int
    cases: np.ndarray
    deltas: dict[str, np.ndarray]


def chunk_candidates(plan: Plan, index: int, candidate: np.ndarray, deltas: dict[str, np.ndarray]) -> Candidates:
    """The candidates of chunk ``index`` and a uniform sample of them.

    Parameters
    ----------
    plan : Plan
        The study.
    index : int
        Chunk number.
    candidate : ndarray of bool, shape (n,)
        Which cases of the chunk the screen passed on.
    deltas : dict of str to ndarray
        The chunk's deviations.

    Returns
    -------
    Candidates
        The sample is the candidates in the order of a permutation drawn from
        ``SeedSequence([seed, tag], spawn_key=(index,))``, cut at
        :data:`CONFIRM_CASES`: its first ``k`` cases are a uniform sample of
        ``k`` candidates, whatever ``k``.
    """
    local = np.flatnonzero(candidate)
    rng = np.random.default_rng(np.random.SeedSequence([plan.seed, _SAMPLE_TAG], spawn_key=(index,)))
    chosen = local[rng.permutation(local.size)[:CONFIRM_CASES]]
    start, _ = plan.chunk_bounds(index)
    return Candidates(int(local.size), start + chosen, {name: values[chosen] for name, values in deltas.items()})


@dataclass(frozen=True)
class ValidityCount:
    """The validity count of a study (the ``validity`` block of ``stats.json``).

    Parameters
    ----------
    threshold : float
        Flag threshold, fraction of the motion.
    method : {"trajectory", "sampled"}
        ``"trajectory"``: every candidate confirmed, the count is exact;
        ``"sampled"``: estimated from a sample of the candidates.
    flagged : int
        Cases whose own error estimate passes the threshold (exact, or the
        estimate from the sample).
    flagged_range : tuple of 2 int
        95 % range of ``flagged`` (``(flagged, flagged)`` when exact).
    candidates : int
        Cases the screen passed on to a trajectory estimate.
    confirmed : int
        Cases whose trajectory estimate was computed.
    flagged_cases : tuple of int
        The confirmed cases that are flagged.
    quantities : dict of str to int
        Confirmed flagged cases per quantity (``rates``, ``attitude``,
        ``velocity``).
    nominal : dict of str to float
        The nominal case's trajectory estimate per quantity.
    wall_time_s : float
        Wall time of the nominal estimate and the confirmations, s (not in
        ``stats.json``, which does not depend on the machine).
    """

    threshold: float
    method: str
    flagged: int
    flagged_range: tuple[int, int]
    candidates: int
    confirmed: int
    flagged_cases: tuple[int, ...]
    quantities: dict[str, int]
    nominal: dict[str, float]
    wall_time_s: float = field(default=0.0, compare=False)

    def message(self, cases: int) -> str:
        """One line for the warning and the summary.

        Parameters
        ----------
        cases : int
            Cases of the study.

        Returns
        -------
        str
        """
        names = ", ".join(name for name, count in self.quantities.items() if count) or "none"
        text = (
            f"{self.flagged} of {cases} cases leave the small-angle domain: their own error estimate passes "
            f"{self.threshold * 100:g} % of the motion ({names})"
        )
        if self.method == "sampled":
            low, high = self.flagged_range
            text += f"; estimated from {self.confirmed} of {self.candidates} candidates, 95 % range {low} to {high}"
        return text

    def to_dict(self) -> dict[str, Any]:
        """The ``validity`` block of ``stats.json``.

        Returns
        -------
        dict
            ``threshold``, ``method``, ``flagged``, ``flagged_range``,
            ``candidates``, ``confirmed``, ``confirm_cap``
            (:data:`CONFIRM_CASES`), ``flagged_cases``, ``quantities``,
            ``nominal`` and ``screen`` (how candidates were chosen).
        """
        return {
            "threshold": self.threshold,
            "method": self.method,
            "flagged": self.flagged,
            "flagged_range": list(self.flagged_range),
            "candidates": self.candidates,
            "confirmed": self.confirmed,
            "confirm_cap": CONFIRM_CASES,
            "flagged_cases": list(self.flagged_cases),
            "quantities": dict(self.quantities),
            "nominal": dict(self.nominal),
            "screen": (
                "nominal trajectory estimate x endpoint bound(case) / endpoint bound(nominal), "
                f"candidates above {SCREEN_FRACTION:.3g} of the threshold"
            ),
        }


def choose(plan: Plan, chunks: list[Candidates]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The candidates whose trajectory estimate is computed, and their deviations.

    Parameters
    ----------
    plan : Plan
        The study (its seed).
    chunks : list of Candidates
        One per chunk, in chunk order.

    Returns
    -------
    cases : ndarray of int
        Every candidate when there are at most :data:`CONFIRM_CASES`; else
        that many, a uniform sample without replacement of all the
        candidates: each chunk gives the first ``k_i`` of its sample, with
        ``(k_i)`` drawn from the multivariate hypergeometric law of the
        chunks' counts, from a stream of the seed of its own.  Increasing.
    deltas : dict of str to ndarray
        Their deviations, in the same order.
    """
    counts = np.array([chunk.count for chunk in chunks], dtype=np.int64)
    if counts.sum() <= CONFIRM_CASES:
        take = counts
    else:
        rng = np.random.default_rng(np.random.SeedSequence([plan.seed, _SAMPLE_TAG]))
        take = rng.multivariate_hypergeometric(counts, CONFIRM_CASES)
    cases = np.concatenate([chunk.cases[:k] for chunk, k in zip(chunks, take)] + [np.zeros(0, dtype=np.int64)])
    order = np.argsort(cases, kind="stable")
    names = chunks[0].deltas if chunks else {}
    deltas = {name: np.concatenate([chunk.deltas[name][:k] for chunk, k in zip(chunks, take)])[order] for name in names}
    return cases[order], deltas


def _wilson(flagged: int, confirmed: int, candidates: int) -> tuple[int, int]:
    """95 % Wilson range of the flagged candidates, from ``flagged`` of ``confirmed`` in a sample."""
    share = flagged / confirmed
    z2 = _Z95**2 / confirmed
    centre = (share + z2 / 2.0) / (1.0 + z2)
    half = _Z95 * math.sqrt(share * (1.0 - share) / confirmed + z2 / (4.0 * confirmed)) / (1.0 + z2)
    low = max(flagged, math.floor((centre - half) * candidates))
    high = min(candidates - (confirmed - flagged), math.ceil((centre + half) * candidates))
    return low, high


def count_flagged(
    plan: Plan,
    screen: Screen,
    chunks: list[Candidates],
    *,
    executor: Executor,
    progress: Progress | None = None,
) -> ValidityCount:
    """Confirm the chosen candidates and count the flagged cases.

    Parameters
    ----------
    plan : Plan
        The study.
    screen : Screen
        Its nominal estimates.
    chunks : list of Candidates
        The candidates of every chunk, in chunk order.
    executor : Executor
        Runs the confirmations, :data:`BATCH_CASES` cases per task.
    progress : callable, optional
        ``progress("validity", done, total)`` after each task.

    Returns
    -------
    ValidityCount
    """
    t_start = time.perf_counter()
    chosen, deltas = choose(plan, chunks)
    total = sum(chunk.count for chunk in chunks)
    batches = [slice(i, i + BATCH_CASES) for i in range(0, chosen.size, BATCH_CASES)]
    items = [(plan, tuple(int(k) for k in chosen[b]), {n: v[b] for n, v in deltas.items()}) for b in batches]
    fractions = np.zeros((chosen.size, len(QUANTITIES)))
    report(progress, "validity", 0, int(chosen.size))
    done = 0
    for position, confirmations in executor.map(confirm, items):
        first = position * BATCH_CASES
        fractions[first : first + len(confirmations)] = [c.fractions for c in confirmations]
        done += len(confirmations)
        report(progress, "validity", done, int(chosen.size))
    over = ~(fractions <= screen.threshold)  # a NaN estimate counts as flagged
    flagged_rows = np.flatnonzero(np.any(over, axis=1))
    flagged = int(flagged_rows.size)
    exact = chosen.size == total
    if exact:
        estimate, flagged_range = flagged, (flagged, flagged)
    else:
        estimate = round(flagged / chosen.size * total)
        flagged_range = _wilson(flagged, int(chosen.size), total)
    return ValidityCount(
        threshold=screen.threshold,
        method="trajectory" if exact else "sampled",
        flagged=int(estimate),
        flagged_range=flagged_range,
        candidates=int(total),
        confirmed=int(chosen.size),
        flagged_cases=tuple(int(chosen[k]) for k in flagged_rows),
        quantities={name: int(np.sum(over[:, k])) for k, name in enumerate(QUANTITIES)},
        nominal=dict(zip(QUANTITIES, screen.nominal)),
        wall_time_s=time.perf_counter() - t_start,
    )
