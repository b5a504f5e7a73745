#!/usr/bin/env python
"""Benchmark of the closed form against the truth model and the phasor floor.

Two comparisons on the default scenario (``spinaxis.example_scenario("constant-mass")``),
measured in one run, each for the bare kernel and for what a user calls:

* the **kernel**, :func:`spinaxis.analytic.propagate_schedule`;
* **simulate**, ``spinaxis.simulate(scenario, model="analytic", t=t)``: the
  kernel, the checks and the Trajectory, and the validity guard (the
  estimate of the closed form's own error, :func:`spinaxis.validity.of_run`
  on the bounded grid of :func:`spinaxis.simulate.validity_grid`).  The guard
  cannot be switched off, so it is also timed alone on the same run
  (``guard_s``); simulate without it is about ``simulate_s - guard_s``.

1. **Closed form vs truth model**, the same 12 outputs at N time points:
   against :func:`spinaxis.truth.propagate_schedule` (``solve_ivp``, DOP853,
   rtol 1e-10, atol 1e-12, ``t_eval`` of N points), for N = 1e3, 1e4, 1e5.
   Goals at N = 1e4: the kernel and simulate at least 100x faster.
2. **Closed form vs the phasor floor** at N = 1e6: against a bare numpy
   evaluation of the four phasors ``exp(i w t)`` the solution needs, ``w`` in
   ``{Omega, r0 + Omega, r0, r0 - Omega}``.  No implementation of the
   solution can do less work than evaluating those.
   Goals: the kernel within 4x of the floor, simulate within 3x.

A further goal: the guard costs at most 10 % of simulate, at 1e4 and at 1e6
points.

Times are the best of k runs of :func:`time.perf_counter` (k is smaller for
the slow truth model), all ratios between timings of the same run; the
kernel, simulate, the guard and the floor are called in turns, k rounds
(:func:`interleaved_best`), so that each ratio between them sees the same
load on a shared machine.  The script prints a table with PASS/FAIL for the two
goals and writes the figures as JSON.  It is a script, not a test: timing
depends on the machine, so nothing fails on a slow run unless ``--strict``.

Usage::

    python benchmarks/bench_core.py                    # full run
    python benchmarks/bench_core.py --quick --out tmp/core.json
"""

from __future__ import annotations

import importlib
import sys
import time
from pathlib import Path

import numpy as np
from _harness import best_of, machine_meta, run_main

from spinaxis import analytic, example_scenario, simulate, truth, validity
from spinaxis.quantities import STATE_NAMES

#: The module of :func:`spinaxis.simulate` (the function shadows it on the package).
_simulate = importlib.import_module("spinaxis.simulate")

#: Truth-model settings of the comparison (the speed-up goal is stated at these).
RTOL = 1e-10
ATOL = 1e-12
METHOD = "DOP853"

#: Sample counts of the truth comparison and of the floor comparison.
TRUTH_POINTS = (1_000, 10_000, 100_000)
FLOOR_POINTS = 1_000_000
#: The same in ``--quick`` mode (a smoke run of a few seconds).
QUICK_TRUTH_POINTS = (100, 1_000)
QUICK_FLOOR_POINTS = 10_000

#: Goals: closed form at least this much faster than solve_ivp at this N ...
SPEEDUP_GOAL = 100.0
SPEEDUP_GOAL_POINTS = 10_000
#: ... and at most this many times the phasor floor at FLOOR_POINTS (the
#: kernel; simulate, guard on).
FLOOR_GOAL = 4.0
SIMULATE_FLOOR_GOAL = 3.0
#: The validity guard at most this fraction of simulate.
GUARD_SHARE_GOAL = 0.10

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "core.json"


def phasor_frequencies(body5, r0):
    """The four frequencies ``Omega, r0 + Omega, r0, r0 - Omega``, rad/s (complex)."""
    omega = complex(analytic.nutation_frequency(body5, r0))
    return (omega, r0 + omega, complex(r0), r0 - omega)


def phasor_floor(frequencies, t):
    """Bare numpy evaluation of ``exp(i w t)`` for each frequency ``w``.

    Parameters
    ----------
    frequencies : sequence of complex
        rad/s.
    t : ndarray, shape (N,)
        s.

    Returns
    -------
    list of complex ndarray, shape (N,)
    """
    return [np.exp(1j * w * t) for w in frequencies]


class _Case:
    """The default scenario and the two ways of computing its trajectory."""

    def __init__(self):
        scenario = example_scenario("constant-mass")
        self.scenario = scenario
        self.run = _simulate._Run(scenario, "analytic", {})
        self.state0 = scenario.initial.as_tuple()
        self.body5 = scenario.body.as_tuple()
        self.schedule = scenario.schedule().kernel()
        self.duration = scenario.duration

    def closed(self, t):
        """Closed-form states at ``t`` (s), a tuple of 12 arrays."""
        return analytic.propagate_schedule(self.state0, self.body5, self.schedule, t)

    def simulated(self, t):
        """``spinaxis.simulate`` of the scenario at ``t`` (s), as a user calls it (guard on)."""
        return simulate(self.scenario, model="analytic", t=t)

    def guard(self, traj):
        """The validity guard of :func:`simulate` alone, on its trajectory ``traj``."""
        return _simulate._guard(self.scenario, self.run, traj, validity.THRESHOLD)

    def integrated(self, t):
        """Truth-model states at ``t`` (s), shape (N, 12)."""
        return truth.propagate_schedule(
            self.state0, self.body5, self.schedule, t, rtol=RTOL, atol=ATOL, method=METHOD
        ).stack()

    def grid(self, n):
        """``n`` sample times over the scenario, s."""
        return np.linspace(0.0, self.duration, n)


def interleaved_best(funcs, repeats):
    """Best wall time of each of ``funcs`` over ``repeats`` rounds that call each once in turn.

    On a shared machine the load changes within a run: taking the calls in
    turns lets each ratio between them see the same load.

    Parameters
    ----------
    funcs : sequence of callable
        Called without arguments.
    repeats : int
        Rounds (at least one).

    Returns
    -------
    best : list of float
        Best wall time of each, s (:func:`time.perf_counter`).
    results : list
        The last result of each.
    """
    best, results = [float("inf")] * len(funcs), [None] * len(funcs)
    for _ in range(max(1, int(repeats))):
        for k, func in enumerate(funcs):
            start = time.perf_counter()
            results[k] = func()
            best[k] = min(best[k], time.perf_counter() - start)
    return best, results


def _truth_row(case, n, fast_repeats, slow_repeats):
    """Timings of both models at ``n`` points, and how far apart they are."""
    t = case.grid(n)
    traj = case.simulated(t)
    (closed_s, simulate_s, guard_s), (closed, _, _) = interleaved_best(
        (lambda: case.closed(t), lambda: case.simulated(t), lambda: case.guard(traj)), fast_repeats
    )
    truth_s, integrated = best_of(lambda: case.integrated(t), slow_repeats)
    # The two compute the same outputs (those of the timed calls): report how close they are.
    difference = np.max(np.abs(np.stack(closed, axis=1) - integrated), axis=0)
    return {
        "points": n,
        "closed_form_s": closed_s,
        "simulate_s": simulate_s,
        "guard_s": guard_s,
        "guard_share": guard_s / simulate_s,
        "truth_s": truth_s,
        "speedup": truth_s / closed_s,
        "speedup_simulate": truth_s / simulate_s,
        "max_abs_difference": dict(zip(STATE_NAMES, (float(d) for d in difference))),
    }


def _floor_row(case, points, repeats):
    """The closed form against the bare phasors at ``points`` points."""
    frequencies = phasor_frequencies(case.body5, case.state0[2])
    t = case.grid(points)
    traj = case.simulated(t)
    (closed_s, floor_s, simulate_s, guard_s), _ = interleaved_best(
        (
            lambda: case.closed(t),
            lambda: phasor_floor(frequencies, t),
            lambda: case.simulated(t),
            lambda: case.guard(traj),
        ),
        repeats,
    )
    # The closed form may spread large calls over threads; the floor is one
    # thread of numpy.  Also time it on one thread for a like-for-like ratio.
    threads = getattr(analytic, "_THREADS", 1)
    if threads > 1:
        analytic._THREADS = 1
        try:
            single_s = best_of(lambda: case.closed(t), repeats)[0]
        finally:
            analytic._THREADS = threads
    else:
        single_s = closed_s
    return {
        "points": points,
        "closed_form_s": closed_s,
        "phasor_floor_s": floor_s,
        "ratio": closed_s / floor_s,
        "simulate_s": simulate_s,
        "ratio_simulate": simulate_s / floor_s,
        "guard_s": guard_s,
        "guard_share": guard_s / simulate_s,
        "closed_form_threads": threads,
        "closed_form_single_thread_s": single_s,
        "ratio_single_thread": single_s / floor_s,
        "frequencies_rad_s": [[w.real, w.imag] for w in frequencies],
    }


def _goals(truth_rows, floor_row):
    """The goals, each with its target, the measured value and PASS/FAIL."""
    speed_row = next((row for row in truth_rows if row["points"] == SPEEDUP_GOAL_POINTS), truth_rows[-1])

    def at_least(row, key, target):
        return {"points": row["points"], "target_min": target, "measured": row[key], "pass": bool(row[key] >= target)}

    def at_most(row, key, target):
        return {"points": row["points"], "target_max": target, "measured": row[key], "pass": bool(row[key] <= target)}

    return {
        "speedup_vs_truth": at_least(speed_row, "speedup", SPEEDUP_GOAL),
        "ratio_to_phasor_floor": at_most(floor_row, "ratio", FLOOR_GOAL),
        "simulate_speedup_vs_truth": at_least(speed_row, "speedup_simulate", SPEEDUP_GOAL),
        "simulate_ratio_to_phasor_floor": at_most(floor_row, "ratio_simulate", SIMULATE_FLOOR_GOAL),
        "guard_share": at_most(speed_row, "guard_share", GUARD_SHARE_GOAL),
        "guard_share_floor": at_most(floor_row, "guard_share", GUARD_SHARE_GOAL),
    }


def run(quick=False):
    """Measure both comparisons and return the results as a JSON-ready dict.

    Parameters
    ----------
    quick : bool, default False
        Smaller sizes and fewer repeats (smoke run: one truth integration
        per size, the best of three of the millisecond timings); the goals
        are then evaluated at the largest sizes measured and are not
        meaningful.

    Returns
    -------
    dict
        Keys ``meta``, ``settings``, ``truth_comparison``,
        ``floor_comparison`` and ``goals`` (times in s).
    """
    case = _Case()
    fast_repeats = 3 if quick else 5
    slow_repeats = 1 if quick else 2

    # Warm up (imports, caches) outside the timings: the first second is enough.
    warm = np.linspace(0.0, 1.0, 11)
    case.closed(warm)
    case.simulated(warm)
    case.integrated(warm)

    truth_rows = [
        _truth_row(case, n, fast_repeats, slow_repeats) for n in (QUICK_TRUTH_POINTS if quick else TRUTH_POINTS)
    ]
    floor_row = _floor_row(case, QUICK_FLOOR_POINTS if quick else FLOOR_POINTS, fast_repeats)
    meta = machine_meta(quick, scenario="example constant-mass", duration_s=case.duration)
    settings = {
        "rtol": RTOL,
        "atol": ATOL,
        "method": METHOD,
        "fast_repeats": fast_repeats,
        "slow_repeats": slow_repeats,
        "timer": "time.perf_counter, best of repeats (kernel, simulate, guard and floor in turns)",
    }
    return {
        "meta": meta,
        "settings": settings,
        "truth_comparison": truth_rows,
        "floor_comparison": floor_row,
        "goals": _goals(truth_rows, floor_row),
    }


def _ms(seconds):
    return f"{seconds * 1e3:10.3f}"


def format_report(results):
    """The printed table of a :func:`run` result.

    Parameters
    ----------
    results : dict
        As returned by :func:`run`.

    Returns
    -------
    str
        The table: both comparisons and a PASS/FAIL line per goal.
    """
    lines = []
    meta = results["meta"]
    lines.append(
        f"spinaxis {meta['spinaxis_version']}, python {meta['python']}, numpy {meta['numpy']}, "
        f"scipy {meta['scipy']}, {meta['machine']}"
        + ("  [QUICK smoke run: sizes reduced, goals not meaningful]" if meta["quick"] else "")
    )
    s = results["settings"]
    lines.append(
        f"default scenario, {meta['duration_s']:g} s; truth: solve_ivp {s['method']} "
        f"rtol {s['rtol']:g} atol {s['atol']:g}; best of {s['fast_repeats']} (closed form, floor) "
        f"/ {s['slow_repeats']} (truth)"
    )
    lines.append("")
    lines.append(
        f"{'points':>9} {'kernel [ms]':>11} {'simulate':>11} {'guard [ms]':>11} {'truth [ms]':>11} "
        f"{'speedup':>9} {'simulate':>9}"
    )
    for row in results["truth_comparison"]:
        lines.append(
            f"{row['points']:>9d} {_ms(row['closed_form_s']):>11} {_ms(row['simulate_s']):>11} "
            f"{_ms(row['guard_s']):>11} {_ms(row['truth_s']):>11} {row['speedup']:>8.1f}x "
            f"{row['speedup_simulate']:>8.1f}x"
        )
    lines.append("")
    f = results["floor_comparison"]
    lines.append(
        f"{'points':>9} {'kernel [ms]':>11} {'simulate':>11} {'guard [ms]':>11} {'floor [ms]':>11} "
        f"{'ratio':>9} {'simulate':>9}"
    )
    lines.append(
        f"{f['points']:>9d} {_ms(f['closed_form_s']):>11} {_ms(f['simulate_s']):>11} {_ms(f['guard_s']):>11} "
        f"{_ms(f['phasor_floor_s']):>11} {f['ratio']:>8.2f}x {f['ratio_simulate']:>8.2f}x"
        + (
            f"  (closed form on {f['closed_form_threads']} threads; on 1 thread "
            f"{f['closed_form_single_thread_s'] * 1e3:.3f} ms, {f['ratio_single_thread']:.2f}x)"
            if f["closed_form_threads"] > 1
            else ""
        )
    )
    lines.append("")
    for key, subject in (
        ("speedup_vs_truth", "closed form"),
        ("ratio_to_phasor_floor", "closed form"),
        ("simulate_speedup_vs_truth", "simulate"),
        ("simulate_ratio_to_phasor_floor", "simulate"),
        ("guard_share", "validity guard"),
        ("guard_share_floor", "validity guard"),
    ):
        g = results["goals"][key]
        if key.startswith("guard"):
            claim, value = f"<= {g['target_max']:.0%} of simulate", f"{g['measured']:.1%}"
        elif "speedup" in key:
            claim, value = f">= {g['target_min']:g}x faster than solve_ivp", f"{g['measured']:.1f}x"
        else:
            claim, value = f"within {g['target_max']:g}x of the phasor floor", f"{g['measured']:.2f}x"
        lines.append(f"goal: {subject} {claim} at {g['points']} points: {value}  {'PASS' if g['pass'] else 'FAIL'}")
    return "\n".join(lines)


def main(argv=None):
    """Command-line entry point.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``): ``[--quick] [--out JSON] [--strict]``.

    Returns
    -------
    int
        Exit status (see :func:`_harness.run_main`).
    """
    return run_main(
        argv,
        description=__doc__.split("\n\n")[0],
        quick_help="small sizes, fewer repeats (smoke run)",
        default_out=DEFAULT_OUT,
        run=run,
        report=format_report,
    )


if __name__ == "__main__":
    sys.exit(main())
