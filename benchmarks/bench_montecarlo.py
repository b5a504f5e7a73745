#!/usr/bin/env python
"""Benchmark of the Monte Carlo dispersion analysis (closed form vs truth model).

Measured in one run, on the constant-mass example with its default
dispersions (``spinaxis.example_scenario("constant-mass")``, seed 1):

1. **In one process**: :func:`spinaxis.montecarlo.run` on 1e6 cases, end to
   end (sampling with the per-chunk streams, closed form, metrics,
   statistics), as cases per second, on the threads of the default run (one
   per CPU) and on one thread, with a breakdown of where the single-thread
   time goes.  Goal: at least 1.2e6 cases/s.
2. **The same cases on a 2-worker ``dask.distributed`` LocalCluster**
   (processes, one thread each, as ``--workers 2`` starts it:
   :meth:`spinaxis.montecarlo.dask.DaskExecutor.local`), after one warm-up
   run; cluster start-up is reported separately.  The statistics must be
   identical to (1).
3. **The truth model per case**: :func:`spinaxis.truth.propagate_schedule` (DOP853,
   rtol 1e-10, atol 1e-12) of a few of the same cases to ``t = duration``,
   extrapolated to a truth-model Monte Carlo of the same size.
   Goal: the closed form at least 1e4x cheaper per case, both on one
   thread.

and on the default scenario, a burn (``spinaxis.default_scenario()``:
``[propulsion]`` with isp, burn time, nozzle distance, thrust offset and
tilt dispersed by default):

4. **The burning Monte Carlo** on the same number of cases, on the same
   executors as (1), with a breakdown of its single-thread time, and its
   truth spot-check (the burning truth) for the accuracy; one timed run each
   (:data:`BURN_REPEATS`), the breakdown on the first
   :data:`BURN_BREAKDOWN_CASES` cases.  Goals: at most
   3x the cost per case of the constant-mass run (one thread each), and at
   least 1e4x cheaper per case than the burning truth model
   (:func:`spinaxis.truth.propagate_schedule` with ``burn=``, as in 3).

Every run includes the validity count (:mod:`spinaxis.montecarlo.screen`:
the nominal case's trajectory estimate, the screen in every chunk, and at
most :data:`spinaxis.montecarlo.CONFIRM_CASES` trajectory estimates of
candidates); its own wall time and its share of the run are reported for
the in-process runs (5) of both scenarios.

Times are best-of-k :func:`time.perf_counter` wall times.  The script prints
a report with PASS/FAIL per goal and writes JSON; it fails (exit 1) on a
missed goal only with ``--strict``.

Usage::

    python benchmarks/bench_montecarlo.py                      # full run
    python benchmarks/bench_montecarlo.py --quick --out tmp/mc.json
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from _harness import best_of, machine_meta, run_main

import spinaxis
from spinaxis import analytic, burn, montecarlo, truth
from spinaxis.montecarlo.dask import DaskExecutor
from spinaxis.quantities import METRIC_NAMES
from spinaxis.trajectory import metrics_from_state

#: Cases of the in-process and cluster runs, and their number in --quick mode.
CASES = 1_000_000
QUICK_CASES = 20_000
#: Truth-model cases timed (and in --quick mode).
TRUTH_CASES = 5
QUICK_TRUTH_CASES = 1
#: Timed repeats of the closed-form runs (and in --quick mode).
REPEATS = 3
QUICK_REPEATS = 1
#: Timed repeats of the burning runs (a burning case costs several constant-mass
#: ones, so one run of 1e6 cases is long enough to time), and the cases of its
#: stage breakdown (four chunks: the shares, not the total).
BURN_REPEATS = 1
BURN_BREAKDOWN_CASES = 4 * 32768
#: Workers of the LocalCluster.
WORKERS = 2
#: Truth-model settings.
RTOL, ATOL, METHOD = 1e-10, 1e-12, "DOP853"
SEED = 1

#: Goals: closed-form cases per second in one process, and how much cheaper a
#: closed-form case is than a truth-model case (both on one thread).
CASES_PER_S_GOAL = 1.2e6
TRUTH_RATIO_GOAL = 1e4
#: Goal: a burning case costs at most this many constant-mass cases (one thread).
BURN_COST_GOAL = 3.0

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "montecarlo.json"


def breakdown(plan):
    """Seconds spent in each stage of the in-process run, summed over chunks.

    Parameters
    ----------
    plan : spinaxis.montecarlo.Plan
        The study.

    Returns
    -------
    dict
        ``sampling_s``, ``closed_form_s`` (:func:`spinaxis.analytic.final_state`),
        ``metrics_s`` (:func:`spinaxis.trajectory.metrics_from_state`),
        ``statistics_s``.
    """
    times = dict.fromkeys(("sampling_s", "closed_form_s", "metrics_s", "statistics_s"), 0.0)
    values = {name: [] for name in METRIC_NAMES}
    for index in range(plan.n_chunks):
        t0 = time.perf_counter()
        deltas, _ = montecarlo.sample_chunk(plan, index)
        state, body, schedule, _ = montecarlo.case_inputs(plan, deltas)
        t1 = time.perf_counter()
        final = analytic.final_state(state, body, schedule)
        t2 = time.perf_counter()
        metrics = metrics_from_state(state, final, body)
        t3 = time.perf_counter()
        times["sampling_s"] += t1 - t0
        times["closed_form_s"] += t2 - t1
        times["metrics_s"] += t3 - t2
        for name in METRIC_NAMES:
            values[name].append(metrics[name])
    t0 = time.perf_counter()
    for name in METRIC_NAMES:
        montecarlo.statistics(np.concatenate(values[name]))
    times["statistics_s"] = time.perf_counter() - t0
    return times


def burn_breakdown(plan):
    """Seconds spent in each stage of a burning run on one thread, summed over chunks.

    Parameters
    ----------
    plan : spinaxis.montecarlo.Plan
        A study of a scenario with ``[propulsion]``.

    Returns
    -------
    dict
        ``sampling_s`` (the draws), ``inputs_s``
        (:func:`spinaxis.montecarlo.case_inputs`, the per-case burn
        included), ``predictor_s`` (:func:`spinaxis.burn.final_state` with
        :data:`spinaxis.montecarlo.PREDICTOR`, per
        :data:`spinaxis.montecarlo.SUB_CASES` cases), ``metrics_s``
        (:func:`spinaxis.montecarlo.end_body` and the metrics).
    """
    times = dict.fromkeys(("sampling_s", "inputs_s", "predictor_s", "metrics_s"), 0.0)
    for index in range(plan.n_chunks):
        t0 = time.perf_counter()
        deltas, _ = montecarlo.sample_chunk(plan, index)
        times["sampling_s"] += time.perf_counter() - t0
        n = len(next(iter(deltas.values())))
        for start in range(0, n, montecarlo.SUB_CASES):
            t0 = time.perf_counter()
            cases = montecarlo.case_inputs(
                plan, {k: v[start : start + montecarlo.SUB_CASES] for k, v in deltas.items()}
            )
            t1 = time.perf_counter()
            # As the study's chunks call it: the rule is the screen's (check=False), not one warning per block.
            final, _ = burn.final_state(
                cases.state0,
                cases.body,
                cases.schedule,
                burn=cases.burn,
                positions=False,
                check=False,
                **montecarlo.PREDICTOR,
            )
            t2 = time.perf_counter()
            metrics_from_state(cases.state0, final, montecarlo.end_body(cases.body, cases.burn, plan.duration))
            t3 = time.perf_counter()
            times["inputs_s"] += t1 - t0
            times["predictor_s"] += t2 - t1
            times["metrics_s"] += t3 - t2
    return times


def validity_cost(result, seconds):
    """What the validity count of a run cost and found.

    Parameters
    ----------
    result : spinaxis.montecarlo.MonteCarloResult
        The run.
    seconds : float
        Its wall time end to end, s.

    Returns
    -------
    dict
        ``seconds`` (the nominal estimate and the confirmations), ``share``
        of the run's wall time, ``candidates``, ``confirmed``, ``flagged``,
        ``flagged_range`` and ``method``.
    """
    count = result.validity
    return {
        "seconds": count.wall_time_s,
        "share": count.wall_time_s / seconds,
        "candidates": count.candidates,
        "confirmed": count.confirmed,
        "flagged": count.flagged,
        "flagged_range": list(count.flagged_range),
        "method": count.method,
    }


def truth_seconds(result, indices):
    """Mean wall time of the truth model on some cases of a study, one thread.

    Parameters
    ----------
    result : spinaxis.montecarlo.MonteCarloResult
        The study.
    indices : list of int
        Case numbers.

    Returns
    -------
    float
        Seconds per case of :func:`spinaxis.truth.propagate_schedule` (DOP853,
        :data:`RTOL`, :data:`ATOL`) to ``t = duration``, the burn included.
    """
    per_case = []
    for index in indices:
        case = result.case(index)
        seconds, _ = best_of(
            lambda case=case: truth.propagate_schedule(
                case.state0,
                case.body,
                case.schedule,
                [0.0, result.plan.duration],
                rtol=RTOL,
                atol=ATOL,
                method=METHOD,
                burn=case.burn,
            ).stack(),
            1,
        )
        per_case.append(seconds)
    return float(np.mean(per_case))


def burning(cases, truth_cases, constant_one_thread_s, warm_up=True):
    """The burning study (item 4 of the module notes), :data:`BURN_REPEATS` timed runs.

    Parameters
    ----------
    cases, truth_cases : int
        Cases and truth-model cases.
    constant_one_thread_s : float
        Wall time of the constant-mass run of as many cases on one thread, s.
    warm_up : bool, default True
        Run the study once before the timings (not in a ``--quick`` smoke run).

    Returns
    -------
    dict
        The ``burn`` section of the results.
    """
    scenario = spinaxis.default_scenario()
    if warm_up:
        montecarlo.run(scenario, cases=min(cases, 2 * montecarlo.CHUNK_CASES), seed=SEED)
    local_s, local = best_of(lambda: montecarlo.run(scenario, cases=cases, seed=SEED), BURN_REPEATS)
    single_s, single = best_of(lambda: montecarlo.run(scenario, cases=cases, seed=SEED, executor=1), BURN_REPEATS)
    spot = montecarlo.verify_cases(local, truth_cases)
    truth_per_case = truth_seconds(local, list(spot.cases))
    per_case = single_s / cases
    return {
        "dispersed": list(local.plan.dispersed),
        "seconds": local_s,
        "cases_per_s": cases / local_s,
        "one_thread_seconds": single_s,
        "one_thread_cases_per_s": cases / single_s,
        "identical_statistics_one_thread": single.stats == local.stats,
        "redrawn": local.redrawn,
        "cost_ratio_vs_constant_mass": single_s / constant_one_thread_s,
        "validity": validity_cost(local, local_s),
        "breakdown": burn_breakdown(montecarlo.make_plan(scenario, cases=min(cases, BURN_BREAKDOWN_CASES), seed=SEED)),
        "truth_seconds_per_case": truth_per_case,
        "closed_form_seconds_per_case": per_case,
        "truth_ratio": truth_per_case / per_case,
        "spot_check": {
            "cases": list(spot.cases),
            "max_rel_difference": {name: check.max_rel_difference for name, check in spot.metrics.items()},
            "max_abs_difference": {name: check.max_abs_difference for name, check in spot.metrics.items()},
            "ratio": {name: check.ratio for name, check in spot.metrics.items()},
        },
    }


def on_cluster(scenario, cases, repeats, warm_up=True):
    """The study on a new LocalCluster of :data:`WORKERS` workers, after a warm-up run.

    Parameters
    ----------
    scenario : spinaxis.scenario.Scenario
        The scenario.
    cases, repeats : int
        Cases and timed repeats.
    warm_up : bool, default True
        Run the study once before the timings, to load the imports on the
        workers (not in a ``--quick`` smoke run).

    Returns
    -------
    startup_s : float
        Start-up of the cluster, s.
    seconds : float
        Best wall time of a run, s.
    result : spinaxis.montecarlo.MonteCarloResult
        The last run.
    """
    start = time.perf_counter()
    with DaskExecutor.local(WORKERS) as cluster:
        startup_s = time.perf_counter() - start
        if warm_up:
            montecarlo.run(scenario, cases=cases, seed=SEED, executor=cluster)
        seconds, result = best_of(lambda: montecarlo.run(scenario, cases=cases, seed=SEED, executor=cluster), repeats)
    return startup_s, seconds, result


def run(quick=False):
    """Measure the three runs and return the results as a JSON-ready dict.

    Parameters
    ----------
    quick : bool, default False
        Small sizes, one repeat and no warm-up runs (a smoke run).

    Returns
    -------
    dict
        Keys ``meta``, ``settings``, ``in_process``, ``breakdown``,
        ``local_cluster``, ``truth``, ``burn``, ``goals``; ``in_process``
        and ``burn`` carry the cost of their validity count (``validity``).
    """
    cases = QUICK_CASES if quick else CASES
    repeats = QUICK_REPEATS if quick else REPEATS
    truth_cases = QUICK_TRUTH_CASES if quick else TRUTH_CASES
    scenario = spinaxis.example_scenario("constant-mass")

    # 1. In one process, end to end (make_plan included): on all available
    # CPUs (threads, the default) and on one thread.
    threads = montecarlo.default_threads()
    if not quick:  # warm-up
        montecarlo.run(scenario, cases=min(cases, 2 * montecarlo.CHUNK_CASES), seed=SEED)
    local_s, local = best_of(lambda: montecarlo.run(scenario, cases=cases, seed=SEED), repeats)
    single_s, single = best_of(lambda: montecarlo.run(scenario, cases=cases, seed=SEED, executor=1), repeats)
    parts = breakdown(local.plan)

    # 2. The same cases on a LocalCluster.
    startup_s, cluster_s, remote = on_cluster(scenario, cases, repeats, warm_up=not quick)

    # 3. Truth model, per case, on cases of the same study.
    indices = montecarlo.verify_indices(local.plan, truth_cases)
    truth_per_case = truth_seconds(local, indices)
    # Like for like: the truth model runs on one thread, so does this.
    closed_per_case = single_s / cases
    ratio = truth_per_case / closed_per_case
    cases_per_s = cases / local_s

    # 4. The burning default scenario, on the same executors.
    burn_part = burning(cases, truth_cases, single_s, warm_up=not quick)

    return {
        "meta": machine_meta(quick),
        "settings": {
            "scenario": "constant-mass",
            "burn_scenario": "default",
            "seed": SEED,
            "cases": cases,
            "chunk_cases": montecarlo.CHUNK_CASES,
            "repeats": repeats,
            "burn_repeats": BURN_REPEATS,
            "burn_breakdown_cases": BURN_BREAKDOWN_CASES,
            "workers": WORKERS,
            "rtol": RTOL,
            "atol": ATOL,
            "method": METHOD,
            "truth_cases": truth_cases,
        },
        "in_process": {
            "seconds": local_s,
            "cases_per_s": cases_per_s,
            "threads": threads,
            "redrawn": local.redrawn,
            "one_thread_seconds": single_s,
            "one_thread_cases_per_s": cases / single_s,
            "identical_statistics_one_thread": single.stats == local.stats,
            "validity": validity_cost(local, local_s),
        },
        "breakdown": {key: value for key, value in parts.items()},
        "local_cluster": {
            "seconds": cluster_s,
            "cases_per_s": cases / cluster_s,
            "startup_s": startup_s,
            "speedup_vs_in_process": local_s / cluster_s,
            "identical_statistics": remote.stats == local.stats,
        },
        "truth": {
            "cases": indices,
            "seconds_per_case": truth_per_case,
            "closed_form_seconds_per_case": closed_per_case,
            "extrapolated_monte_carlo_s": truth_per_case * cases,
            "ratio": ratio,
        },
        "burn": burn_part,
        "goals": {
            "cases_per_s": _goal(CASES_PER_S_GOAL, cases_per_s),
            "truth_ratio": _goal(TRUTH_RATIO_GOAL, ratio),
            "burn_cost_ratio": _goal(BURN_COST_GOAL, burn_part["cost_ratio_vs_constant_mass"], at_most=True),
            "burn_truth_ratio": _goal(TRUTH_RATIO_GOAL, burn_part["truth_ratio"]),
        },
    }


def _goal(goal, measured, at_most=False):
    """A goal's block of the results: met when ``measured >= goal`` (``<=`` if ``at_most``)."""
    met = measured <= goal if at_most else measured >= goal
    return {"goal": goal, "measured": measured, **({"at_most": True} if at_most else {}), "pass": bool(met)}


def format_report(results):
    """The human-readable report of :func:`run`'s results.

    Parameters
    ----------
    results : dict
        As returned by :func:`run`.

    Returns
    -------
    str
    """
    s, ip, b, lc, tr, g = (
        results[k] for k in ("settings", "in_process", "breakdown", "local_cluster", "truth", "goals")
    )
    total = sum(b.values())
    lines = [
        f"Monte Carlo benchmark ({'quick' if results['meta']['quick'] else 'full'}): constant-mass example, "
        f"{s['cases']:,} cases, seed {s['seed']}, best of {s['repeats']}",
        f"  in one process      {ip['seconds']:8.3f} s  {ip['cases_per_s']:12,.0f} cases/s  ({ip['threads']} threads)",
        f"    one thread        {ip['one_thread_seconds']:8.3f} s  {ip['one_thread_cases_per_s']:12,.0f} cases/s  "
        f"(identical statistics: {ip['identical_statistics_one_thread']}); where its time goes:",
    ]
    for key, value in b.items():
        lines.append(f"      {key[:-2]:<15} {value:8.3f} s  ({100 * value / total:4.1f}%)")
    lines += [
        _validity_line(ip["validity"]),
        f"  LocalCluster({s['workers']})     {lc['seconds']:8.3f} s  {lc['cases_per_s']:12,.0f} cases/s  "
        f"(x{lc['speedup_vs_in_process']:.2f}; start-up {lc['startup_s']:.1f} s; identical statistics: "
        f"{lc['identical_statistics']})",
        f"  truth model         {tr['seconds_per_case']:8.3f} s per case -> "
        f"{tr['extrapolated_monte_carlo_s'] / 3600:.1f} h "
        f"for {s['cases']:,} cases; closed form {tr['closed_form_seconds_per_case'] * 1e6:.2f} us per case "
        "(one thread)",
        *_burn_lines(results["burn"]),
        f"goal: >= {g['cases_per_s']['goal']:,.0f} cases/s in one process: {g['cases_per_s']['measured']:,.0f}  "
        f"{_verdict(g['cases_per_s'])}",
        f"goal: closed form >= {g['truth_ratio']['goal']:,.0f}x cheaper per case than the truth model: "
        f"{g['truth_ratio']['measured']:,.0f}x  {_verdict(g['truth_ratio'])}",
        f"goal: a burning case <= {g['burn_cost_ratio']['goal']:.0f}x the cost of a constant-mass case (one "
        f"thread): {g['burn_cost_ratio']['measured']:.1f}x  {_verdict(g['burn_cost_ratio'])}",
        f"goal: burning closed form >= {g['burn_truth_ratio']['goal']:,.0f}x cheaper per case than the burning "
        f"truth: {g['burn_truth_ratio']['measured']:,.0f}x  {_verdict(g['burn_truth_ratio'])}",
    ]
    return "\n".join(lines)


def _verdict(goal):
    return "PASS" if goal["pass"] else "FAIL"


def _validity_line(cost):
    """Report line of a run's validity count."""
    low, high = cost["flagged_range"]
    return (
        f"    validity count    {cost['seconds']:8.3f} s  ({100 * cost['share']:4.1f}% of the run): "
        f"{cost['flagged']} flagged (95 % range {low} to {high}, {cost['method']}), "
        f"{cost['confirmed']} trajectory estimates of {cost['candidates']} candidates"
    )


def _burn_lines(bn):
    """Report lines of the burning study: speed, where its time goes, accuracy."""
    total = sum(bn["breakdown"].values())
    lines = [
        "  burning default scenario (dispersed: " + ", ".join(bn["dispersed"]) + ")",
        f"    in one process    {bn['seconds']:8.3f} s  {bn['cases_per_s']:12,.0f} cases/s",
        f"    one thread        {bn['one_thread_seconds']:8.3f} s  {bn['one_thread_cases_per_s']:12,.0f} cases/s  "
        f"(x{bn['cost_ratio_vs_constant_mass']:.1f} the constant-mass cost; identical statistics: "
        f"{bn['identical_statistics_one_thread']}); where its time goes:",
    ]
    for key, value in bn["breakdown"].items():
        lines.append(f"      {key[:-2]:<15} {value:8.3f} s  ({100 * value / total:4.1f}%)")
    spot = bn["spot_check"]
    lines += [
        _validity_line(bn["validity"]),
        f"    burning truth     {bn['truth_seconds_per_case']:8.3f} s per case; closed form "
        f"{bn['closed_form_seconds_per_case'] * 1e6:.2f} us per case (one thread)",
        f"    spot-check on {len(spot['cases'])} cases, max |closed - truth| / |truth|: "
        + ", ".join(f"{name} {value:.1e}" for name, value in spot["max_rel_difference"].items())
        + f" (worst ratio to the expected error {max(spot['ratio'].values(), default=0.0):.2g})",
    ]
    return lines


def main(argv=None):
    """Run the benchmark, print the report and write the JSON.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0, or 1 with ``--strict`` when a goal is missed.
    """
    return run_main(
        argv,
        description=__doc__.split("\n\n")[0],
        quick_help="small sizes, one repeat, no warm-up (smoke run)",
        default_out=DEFAULT_OUT,
        run=run,
        report=format_report,
    )


if __name__ == "__main__":
    sys.exit(main())
