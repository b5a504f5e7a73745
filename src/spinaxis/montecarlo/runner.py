"""Running a Monte Carlo study: every chunk through the closed form.

A chunk is drawn (:func:`spinaxis.montecarlo.sample_chunk`), propagated to
``t = duration`` and measured with
:func:`spinaxis.trajectory.metrics_from_state` (:func:`run_chunk`).  A
constant-mass body at constant spin takes one vectorised call of
:func:`spinaxis.analytic.final_state`: the closed form broadcasts over the
parameters of the cases.  A burning body (``[propulsion]``,
docs/theory/burn.md) or a spin changed by an axial torque takes the
adiabatic burn predictor :func:`spinaxis.burn.final_state`, one call per
:data:`~spinaxis.montecarlo.motor.SUB_CASES` cases with the settings
:data:`~spinaxis.montecarlo.motor.PREDICTOR`, and its nutation is measured
with the body as it is at the end (:func:`~spinaxis.montecarlo.motor.end_body`).

:func:`run_plan` hands the chunks to an executor and gathers their metrics
in case order, so the statistics, computed once on the gathered metrics, do
not depend on where or in what order the chunks ran.  :func:`run` is the whole study from a scenario, truth spot-check
included.
"""

from __future__ import annotations

import os
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..errors import ModelError, UnstableSpinWarning, ValidityWarning
from ..progress import Progress, report
from ..quantities import METRIC_NAMES
from ..resources import reuse_freed_memory
from ..scenario import Scenario
from ..trajectory import metrics_from_state
from .executor import Executor, LocalExecutor, as_executor
from .motor import PREDICTOR, SUB_CASES, end_body
from .plan import CHUNK_CASES, Plan, check_integer, make_plan
from .result import MonteCarloResult
from .sampling import CaseInputs, case_inputs, sample_chunk
from .screen import Candidates, Screen, chunk_candidates, count_flagged
from .stats import statistics
from .verify import verify_cases

__all__ = [
    "CASE_BYTES",
    "CHUNK_BYTES_PER_CASE",
    "ChunkResult",
    "check_memory",
    "memory_estimate",
    "nominal_screen",
    "run_chunk",
    "run_plan",
    "run",
]

#: Memory of one case held to the end of a study, bytes: its five terminal
#: metrics and its place among the validity candidates (8 bytes each).
CASE_BYTES = 8 * (len(METRIC_NAMES) + 1)

#: Memory of one case while its chunk is evaluated (the kernels'
#: temporaries), bytes: measured with :mod:`tracemalloc` on a chunk of 32768
#: cases, 1.5 kB for the constant-mass closed form and 0.9 kB for the burn
#: predictor, rounded up.
CHUNK_BYTES_PER_CASE = 2048


def _pieces(plan: Plan, deltas: dict[str, Any], n: int) -> Iterator[tuple[int, int, CaseInputs, Any, tuple]]:
    """``(start, stop, inputs, final, end body)`` of the ``n`` cases, in order.

    A constant-mass body at constant spin is one call of the closed form; a
    burning (or spin-changing) body is propagated by the burn predictor in
    sub-chunks of :data:`SUB_CASES` cases, and its nutation needs the body
    at the end."""
    from .. import analytic, burn

    if not plan.changing:
        cases = case_inputs(plan, deltas)
        # The terminal metrics need no displacement: skip it (a third of the cost).
        # check=False: non-finite cases are reported by run_chunk, by case number.
        final = analytic.final_state(cases.state0, cases.body, cases.schedule, positions=False, check=False)
        yield 0, n, cases, final, cases.body
        return
    for start in range(0, n, SUB_CASES):
        stop = min(n, start + SUB_CASES)
        cases = case_inputs(plan, {name: values[start:stop] for name, values in deltas.items()})
        # check=False: the rule of spinaxis.guard is applied to the nominal case (nominal_screen), and the
        # dispersed cases are screened and confirmed by their own estimates (spinaxis.montecarlo.screen).
        final, _ = burn.final_state(
            cases.state0, cases.body, cases.schedule, burn=cases.burn, positions=False, check=False, **PREDICTOR
        )
        yield start, stop, cases, final, end_body(cases.body, cases.burn, plan.duration)


def _closed_form_metrics(
    plan: Plan, deltas: dict[str, Any], n: int, screen: Screen | None = None
) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """Terminal metrics of ``n`` cases, which of them spin unstably (at the
    start, and with a changing body at the end too) and which are
    candidates of the validity screen (none without a screen)."""
    from .. import analytic

    metrics = {name: np.empty(n) for name in METRIC_NAMES}
    unstable = np.empty(n, dtype=bool)
    candidate = np.zeros(n, dtype=bool)
    for start, stop, cases, final, end in _pieces(plan, deltas, n):
        values = metrics_from_state(cases.state0, final, end)
        for name in METRIC_NAMES:
            metrics[name][start:stop] = values[name]
        unstable[start:stop] = analytic.is_unstable(cases.body, cases.state0[2])
        if plan.changing:
            unstable[start:stop] |= analytic.is_unstable(end, final.r)
        if screen is not None:
            candidate[start:stop] = screen.candidates(cases.state0, final, cases.body, plan.duration)
    return metrics, unstable, candidate


def nominal_screen(plan: Plan) -> Screen:
    """The validity screen of a study: its nominal case's trajectory estimate
    and endpoint bound (:class:`spinaxis.montecarlo.screen.Screen`).

    With a changing body the nominal case's series is first checked with
    the burn predictor's own settings and truncation estimate
    (:func:`spinaxis.guard.closed_form`, refusal only: the study counts its
    flagged cases itself): a study whose nominal case the burning closed
    form cannot predict is refused.

    Parameters
    ----------
    plan : Plan
        The study.

    Returns
    -------
    Screen

    Raises
    ------
    ModelError
        The nominal case's series diverges (naming ``initial.rates[2]``) or
        its final state is not finite.
    """
    from .. import burn, guard

    _, _, cases, final, _ = next(_pieces(plan, {}, 1))
    if plan.changing:
        checked, truncation = burn.final_state(
            cases.state0, cases.body, cases.schedule, burn=cases.burn, positions=False, check=False
        )
        guard.closed_form(checked, truncation=truncation, spin=cases.state0[2], flag="ignore")
    return Screen.of_nominal(plan, cases, final)


@dataclass
class ChunkResult:
    """Output of :func:`run_chunk`.

    Parameters
    ----------
    index : int
        Chunk number.
    start : int
        Global index of its first case.
    metrics : dict of str to ndarray
        Terminal metric name -> ndarray of shape (n,)
        (:data:`spinaxis.quantities.METRIC_UNITS`).
    deltas : dict of str to ndarray or None
        Parameter deviations (as :func:`spinaxis.montecarlo.sample_chunk`), if kept.
    redrawn : int
        Non-physical draws replaced.
    unstable : int
        Cases whose linearised spin is unstable (``a1 a2 < 0``).
    candidates : Candidates or None
        The cases the validity screen passes on to their own trajectory
        estimate, and a sample of them with their deviations
        (:func:`spinaxis.montecarlo.screen.chunk_candidates`); None without a
        screen.
    """

    index: int
    start: int
    metrics: dict[str, np.ndarray]
    deltas: dict[str, np.ndarray] | None
    redrawn: int
    unstable: int
    candidates: Candidates | None = None


def run_chunk(plan: Plan, index: int, keep_inputs: bool = False, screen: Screen | None = None) -> ChunkResult:
    """Sample and evaluate one chunk with the closed form.

    Parameters
    ----------
    plan : Plan
        The study.
    index : int
        Chunk number.
    keep_inputs : bool, default False
        Return the deviations too (for ``--samples``, plots, sensitivity).
    screen : Screen, optional
        The study's validity screen (:func:`nominal_screen`); without it no
        case is a candidate.

    Returns
    -------
    ChunkResult

    Raises
    ------
    ModelError
        If a case's metrics are not finite (an unstable spin that overflowed);
        the message gives the first such case.

    Notes
    -----
    The process's C allocator is first told to reuse the memory the
    kernels free (:func:`spinaxis.resources.reuse_freed_memory`): without
    it every chunk faults its temporaries in again, page by page.
    """
    reuse_freed_memory()
    deltas, redrawn = sample_chunk(plan, index)
    start, stop = plan.chunk_bounds(index)
    metrics, unstable, candidate = _closed_form_metrics(plan, deltas, stop - start, screen)
    for name, values in metrics.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            k = int(bad[0])
            raise ModelError(
                f"case {start + k}: the closed form gave a non-finite {name} ({bad.size} cases "
                f"in chunk {index}); unstable spin: {bool(unstable[k])}"
            )
    return ChunkResult(
        index,
        start,
        metrics,
        deltas if keep_inputs else None,
        redrawn,
        int(np.sum(unstable)),
        None if screen is None else chunk_candidates(plan, index, candidate, deltas),
    )


def memory_estimate(plan: Plan, *, keep_inputs: bool = False, threads: int = 1) -> float:
    """Memory a study needs in this process, bytes.

    Parameters
    ----------
    plan : Plan
        The study.
    keep_inputs : bool, default False
        Whether the per-case deviations are kept (``--samples``, ``--plot``).
    threads : int, default 1
        Chunks evaluated at once in this process (0 when they all run
        elsewhere, on a cluster).

    Returns
    -------
    float
        ``cases`` times :data:`CASE_BYTES` (plus, with the inputs kept, 8
        bytes per dispersed parameter and two more arrays of 8 bytes: the
        case index of ``samples.npz`` and the order of a parameter in the
        sensitivity), plus ``threads`` chunks of :data:`CHUNK_BYTES_PER_CASE`
        per case.

    Examples
    --------
    >>> import spinaxis
    >>> from spinaxis.montecarlo import make_plan
    >>> plan = make_plan(spinaxis.default_scenario(), cases=10**6)
    >>> f"{memory_estimate(plan) / 2**20:.0f} MiB"
    '110 MiB'
    """
    per_case = CASE_BYTES + (8 * (len(plan.dispersed) + 2) if keep_inputs else 0)
    return float(plan.cases * per_case + threads * min(plan.chunk_cases, plan.cases) * CHUNK_BYTES_PER_CASE)


def check_memory(plan: Plan, *, keep_inputs: bool = False, threads: int = 1) -> None:
    """Refuse a study that cannot fit in memory, before anything is allocated.

    Parameters
    ----------
    plan : Plan
        The study.
    keep_inputs : bool, default False
        Whether the per-case deviations are kept.
    threads : int, default 1
        Chunks evaluated at once in this process.

    Raises
    ------
    ScenarioError
        Naming ``montecarlo.cases``, the estimate (:func:`memory_estimate`)
        and the limit (:func:`spinaxis.resources.memory_limit`).
    """
    from ..resources import check_memory as check

    hint = "lower --cases (montecarlo.cases)"
    if keep_inputs:
        hint += ", or leave out --samples and --plot, which keep every case's inputs"
    check("montecarlo.cases", memory_estimate(plan, keep_inputs=keep_inputs, threads=threads), hint=hint)


def _threads(executor: Any) -> int:
    """Chunks an executor evaluates at once in this process."""
    if isinstance(executor, LocalExecutor):
        return executor.threads
    return 0 if hasattr(executor, "client") else 1


class _Summaries:
    """The statistics of every metric, computed while the body of a ``with`` runs.

    With more than one thread of this process in use (``threads``), or none
    (the chunks ran on a cluster), the metrics' statistics (a sort of every
    metric) run on threads of their own while the validity count is
    confirmed, and ``result`` is ready when the block ends; with one thread
    they are computed after it, so that a one-thread study stays on one
    thread.  The numbers are :func:`spinaxis.montecarlo.statistics` of each
    metric either way."""

    def __init__(self, metrics: dict[str, np.ndarray], threads: int) -> None:
        self._metrics = metrics
        self._workers = 0 if threads == 1 else min(max(threads, 1), len(metrics))
        self._pool: Any = None
        self._futures: dict[str, Any] = {}
        self.result: dict[str, Any] = {}

    def __enter__(self) -> _Summaries:
        if self._workers:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(self._workers)
            self._futures = {name: self._pool.submit(statistics, values) for name, values in self._metrics.items()}
        return self

    def __exit__(self, *exc: object) -> None:
        if self._pool is None:
            if exc[0] is None:
                self.result = {name: statistics(values) for name, values in self._metrics.items()}
            return
        try:
            if exc[0] is None:
                self.result = {name: future.result() for name, future in self._futures.items()}
        finally:
            self._pool.shutdown(wait=True, cancel_futures=True)


def run_plan(
    plan: Plan,
    *,
    keep_inputs: bool = False,
    progress: Progress | None = None,
    executor: Executor | None = None,
) -> MonteCarloResult:
    """Evaluate every chunk of a plan, compute the statistics and count the
    cases that leave the small-angle domain.

    Parameters
    ----------
    plan : Plan
        From :func:`spinaxis.montecarlo.make_plan`.
    keep_inputs : bool, default False
        Keep the per-case deviations (memory: 8 bytes per case and
        dispersed parameter).
    progress : callable, optional
        ``progress("cases", done, total)`` after each chunk, then
        ``progress("validity", done, total)`` after each confirmation task.
    executor : Executor, optional
        Runs the chunks (default: one thread in this process).

    Returns
    -------
    MonteCarloResult
        Without ``verify`` (see :func:`spinaxis.montecarlo.verify_cases`);
        ``validity`` from :func:`spinaxis.montecarlo.screen.count_flagged`.

    Raises
    ------
    ScenarioError
        Naming ``montecarlo.cases`` when the study cannot fit in memory
        (:func:`check_memory`).
    """
    executor = executor or LocalExecutor()
    check_memory(plan, keep_inputs=keep_inputs, threads=_threads(executor))
    t_screen = time.perf_counter()
    screen = nominal_screen(plan)
    t_start = time.perf_counter()
    metrics = {name: np.empty(plan.cases) for name in METRIC_NAMES}
    deltas = {name: np.empty(plan.cases) for name in plan.dispersed} if keep_inputs else None
    candidates: list[Candidates | None] = [None] * plan.n_chunks
    redrawn = unstable = done = 0
    report(progress, "cases", 0, plan.cases)
    items = [(plan, index, keep_inputs, screen) for index in range(plan.n_chunks)]
    for _, chunk in executor.map(run_chunk, items):
        start, stop = plan.chunk_bounds(chunk.index)
        for name in METRIC_NAMES:
            metrics[name][start:stop] = chunk.metrics[name]
        if deltas is not None:
            for name in deltas:
                deltas[name][start:stop] = chunk.deltas[name]
        candidates[chunk.index] = chunk.candidates
        redrawn += chunk.redrawn
        unstable += chunk.unstable
        done += stop - start
        report(progress, "cases", done, plan.cases)
    wall_time_s = time.perf_counter() - t_start
    with _Summaries(metrics, _threads(executor)) as summary:
        validity = count_flagged(plan, screen, candidates, executor=executor, progress=progress)
    validity = replace(validity, wall_time_s=validity.wall_time_s + (t_start - t_screen))
    return MonteCarloResult(
        plan=plan,
        metrics=metrics,
        deltas=deltas,
        redrawn=redrawn,
        unstable=unstable,
        summary=summary.result,
        wall_time_s=wall_time_s,
        executor=getattr(executor, "description", type(executor).__name__),
        validity=validity,
    )


def _warn(result: MonteCarloResult) -> None:
    """One :class:`~spinaxis.errors.UnstableSpinWarning` for the unstable cases
    and one :class:`~spinaxis.errors.ValidityWarning` for the flagged ones, if any."""
    if result.unstable:
        warnings.warn(
            UnstableSpinWarning(
                f"{result.unstable} of {result.cases} cases have an unstable linearised spin "
                "(a1 a2 < 0); their closed-form metrics hold only while the angles stay small"
            ),
            stacklevel=3,
        )
    count = result.validity
    if count is not None and count.flagged:
        names = tuple(name for name, n in count.quantities.items() if n)
        message = f"{count.message(result.cases)}; check them on the truth model with --verify"
        warnings.warn(ValidityWarning(message, names), stacklevel=3)


def run(
    scenario: Scenario,
    *,
    cases: int | None = None,
    seed: int | None = None,
    profile: str | os.PathLike[str] | None = None,
    verify: int = 0,
    keep_inputs: bool = False,
    progress: Progress | None = None,
    executor: Executor | int | None = None,
    chunk_cases: int = CHUNK_CASES,
    base_dir: str | os.PathLike[str] | None = None,
    validity_threshold: float | None = None,
) -> MonteCarloResult:
    """Monte Carlo dispersion analysis of a scenario with the closed forms.

    With ``[propulsion]`` every case burns (docs/theory/burn.md): its motor is dispersed
    by the motor keys of ``[dispersions]``, it is propagated by the burn
    predictor and the spot-check runs the burning truth.  Without it the
    body has constant mass and the seed's closed form is used.

    Parameters
    ----------
    scenario : Scenario
        Nominal scenario with optional ``[dispersions]`` and ``[montecarlo]``.
    cases : int, optional
        Number of cases (default ``montecarlo.cases``).
    seed : int, optional
        Seed (default ``montecarlo.seed``).
    profile : str or path-like, optional
        Torque profile CSV (``t_start,t_end,M1,M2``, s and N m) added to every
        case; default ``montecarlo.profile``; ``""`` for none.
    verify : int, default 0
        Re-run this many randomly chosen cases on the truth model and report
        the largest difference per metric
        (:func:`spinaxis.montecarlo.verify_cases`).
    keep_inputs : bool, default False
        Keep the per-case deviations in the result (needed for
        :func:`spinaxis.montecarlo.write_samples` and
        :func:`spinaxis.montecarlo.sensitivity`).
    progress : callable, optional
        ``progress(stage, done, total)`` with stage ``"cases"`` (after each
        chunk) or ``"verify"`` (after each truth run).
    executor : None, int or Executor, optional
        Where the chunks and truth runs go: ``None`` for threads in this
        process, one per available CPU
        (:func:`spinaxis.montecarlo.default_threads`); an int for that many
        threads; a :class:`spinaxis.montecarlo.LocalExecutor`; or a
        :class:`spinaxis.montecarlo.dask.DaskExecutor` (a LocalCluster, a
        scheduler address or a client), which the caller closes.
    chunk_cases : int, default :data:`spinaxis.montecarlo.CHUNK_CASES`
        Cases per chunk (part of the reproducibility key).
    base_dir : str or path-like, optional
        Folder of the scenario file, for a relative ``montecarlo.profile``.
    validity_threshold : float, optional
        Fraction of the motion above which a case's own error estimate flags
        it (default :data:`spinaxis.validity.THRESHOLD`, 1 %;
        :mod:`spinaxis.montecarlo.screen`).

    Returns
    -------
    MonteCarloResult
        Statistics and validity count identical for the same seed whichever
        executor ran it.

    Raises
    ------
    ScenarioError, ModelError, InputFileError
        For bad input (the message names the field or file), or a study that
        cannot fit in memory (naming ``montecarlo.cases``).
    spinaxis.montecarlo.dask.ClusterError
        If a cluster's scheduler is lost during the run.

    Warns
    -----
    UnstableSpinWarning
        If some cases have an unstable linearised spin.
    ValidityWarning
        If some cases' own error estimate passes the threshold.

    Examples
    --------
    >>> import spinaxis
    >>> from spinaxis import montecarlo
    >>> result = montecarlo.run(spinaxis.example_scenario("constant-mass"), cases=2000, seed=3, executor=1)
    >>> sorted(result.stats["vpe"])
    ['max', 'mean', 'p50', 'p95', 'p99', 'p9973', 'std']
    >>> result.metric("vpe").p9973 < 1e-2  # rad
    True
    >>> burn = montecarlo.run(spinaxis.default_scenario(), cases=2000, seed=3, executor=1)
    >>> "burn_time" in burn.plan.dispersed, 0.5 < burn.metric("drift").mean < 3.0  # m/s
    (True, True)
    """
    verify = check_integer(verify, "verify", 0)
    chosen = as_executor(executor)
    plan = make_plan(
        scenario,
        cases=cases,
        seed=seed,
        profile=profile,
        chunk_cases=chunk_cases,
        base_dir=base_dir,
        validity_threshold=validity_threshold,
    )
    result = run_plan(plan, keep_inputs=keep_inputs, progress=progress, executor=chosen)
    if verify:
        result.verify = verify_cases(result, verify, progress=progress, executor=chosen)
    _warn(result)
    return result
