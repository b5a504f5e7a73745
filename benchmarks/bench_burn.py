#!/usr/bin/env python
"""Benchmark of the burn predictor against the burning truth model.

On the burning default scenario (``spinaxis.default_scenario()``: a solid
motor losing 20 % of the mass, tail-off from 57 s to 60 s), measured in one
run:

1. **Closed form vs truth model**, the same 12 outputs at N time points:
   :func:`spinaxis.analytic.propagate_schedule` with the burn (the adiabatic
   closed form of :mod:`spinaxis.burn`, its default of one interval per
   thrust-table segment) against :func:`spinaxis.truth.propagate_schedule`
   (``solve_ivp``, DOP853, rtol 1e-10, atol 1e-12, the burning equations of
   docs/theory/burn.md), for N = 1e3, 1e4, 1e5.  Goal: at least 100x faster at N = 1e4.
   Each row also gives the accuracy, as the largest difference over the
   samples relative to the motion (the largest change of the variable over
   the run) of the rates, the attitude and the velocity; the goal of those is
   0.1 %, 0.1 % and 1 %.
2. **Error against the number of intervals** (1, 2, 4, 8 per thrust-table
   segment) at 1e4 points, with the time of each: more intervals do not
   buy accuracy, because what is left is the small-angle error of the
   model, not of the quadrature.
3. **Cost of the burn**: the burning closed form against the constant-mass
   closed form of the same body (the seed's example scenario) at 1e4 points.

Times are the best of k runs of :func:`time.perf_counter`.  The script
prints tables with PASS/FAIL for the goals and writes the figures as JSON.
It is a script, not a test: nothing fails on a slow run unless ``--strict``.

Usage::

    python benchmarks/bench_burn.py                    # full run
    python benchmarks/bench_burn.py --quick --out tmp/burn.json
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from _harness import best_of, machine_meta, run_main

from spinaxis import analytic, default_scenario, example_scenario, truth

#: Truth-model settings of the speed comparison (the goal is stated at these).
RTOL = 1e-10
ATOL = 1e-12
METHOD = "DOP853"

TRUTH_POINTS = (1_000, 10_000, 100_000)
QUICK_TRUTH_POINTS = (100, 1_000)
SUBDIVISIONS = (1, 2, 4, 8)
QUICK_SUBDIVISIONS = (1, 2)

SPEEDUP_GOAL = 100.0
SPEEDUP_GOAL_POINTS = 10_000
#: Accuracy goals, relative to the motion of each group of variables.
ACCURACY_GOALS = {"rates": 1e-3, "attitude": 1e-3, "velocity": 1e-2}
#: The state columns of each group (p q r | psi phi | v1 v2 v3).
GROUPS = {"rates": (0, 1, 2), "attitude": (3, 4), "velocity": (6, 7, 8)}

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "burn.json"


def motion_errors(closed, reference):
    """Largest difference of each group relative to its motion.

    Parameters
    ----------
    closed, reference : ndarray, shape (N, 12)
        The two trajectories at the same samples.

    Returns
    -------
    dict
        ``{group: max over its columns of max|closed - ref| / ptp(ref)}``.
    """
    out = {}
    for name, columns in GROUPS.items():
        out[name] = max(
            float(np.max(np.abs(closed[:, k] - reference[:, k])) / np.ptp(reference[:, k])) for k in columns
        )
    return out


class _Case:
    """A scenario (burning or not) and the two ways of computing its trajectory."""

    def __init__(self, scenario):
        self.state0 = scenario.initial.as_tuple()
        self.body5 = scenario.body.as_tuple()
        self.schedule = scenario.schedule().kernel()
        self.burn = scenario.burn()
        self.duration = scenario.duration

    def closed(self, t, subdivide=1):
        """Closed-form states at ``t`` (s), shape (N, 12)."""
        return analytic.propagate_schedule(
            self.state0, self.body5, self.schedule, t, burn=self.burn, subdivide=subdivide, warn=False
        ).stack()

    def integrated(self, t):
        """Truth-model states at ``t`` (s), shape (N, 12)."""
        return truth.propagate_schedule(
            self.state0, self.body5, self.schedule, t, burn=self.burn, rtol=RTOL, atol=ATOL, method=METHOD
        ).stack()

    def grid(self, n):
        """``n`` sample times over the scenario, s."""
        return np.linspace(0.0, self.duration, n)


def _truth_row(case, n, fast, slow):
    """The timings and the accuracy at ``n`` points, and the truth trajectory computed there."""
    t = case.grid(n)
    closed_s, closed = best_of(lambda: case.closed(t), fast)
    truth_s, reference = best_of(lambda: case.integrated(t), slow)
    row = {
        "points": n,
        "closed_form_s": closed_s,
        "truth_s": truth_s,
        "speedup": truth_s / closed_s,
        "error_of_motion": motion_errors(closed, reference),
    }
    return row, reference


def _interval_rows(case, subdivisions, fast, reference, t):
    rows = []
    for k in subdivisions:
        seconds, closed = best_of(lambda k=k: case.closed(t, subdivide=k), fast)
        rows.append(
            {"intervals_per_segment": k, "closed_form_s": seconds, "error_of_motion": motion_errors(closed, reference)}
        )
    return rows


def _goals(truth_rows):
    row = next((r for r in truth_rows if r["points"] == SPEEDUP_GOAL_POINTS), truth_rows[-1])
    goals = {
        "speedup_vs_truth": {
            "points": row["points"],
            "target_min": SPEEDUP_GOAL,
            "measured": row["speedup"],
            "pass": bool(row["speedup"] >= SPEEDUP_GOAL),
        }
    }
    for name, target in ACCURACY_GOALS.items():
        worst = max(r["error_of_motion"][name] for r in truth_rows)
        goals[f"{name}_error_of_motion"] = {"target_max": target, "measured": worst, "pass": bool(worst <= target)}
    return goals


def run(quick=False):
    """Measure the three comparisons and return them as a JSON-ready dict.

    Parameters
    ----------
    quick : bool, default False
        Smaller sizes and fewer repeats (smoke run: one truth integration
        per size, the best of three of the millisecond timings).

    Returns
    -------
    dict
        Keys ``meta``, ``settings``, ``truth_comparison``, ``intervals``,
        ``constant_mass`` and ``goals`` (times in s).
    """
    burning = _Case(default_scenario())
    constant = _Case(example_scenario("constant-mass"))
    fast, slow = (3, 1) if quick else (7, 2)
    # Warm up (imports, caches) outside the timings: the first second is enough.
    warm = np.linspace(0.0, 1.0, 11)
    burning.closed(warm)
    burning.integrated(warm)
    constant.closed(warm)

    rows = [_truth_row(burning, n, fast, slow) for n in (QUICK_TRUTH_POINTS if quick else TRUTH_POINTS)]
    truth_rows = [row for row, _reference in rows]
    # The interval study reuses the truth trajectory of the comparison at its size.
    n = 1_000 if quick else SPEEDUP_GOAL_POINTS
    t = burning.grid(n)
    reference = next(reference for row, reference in rows if row["points"] == n)
    interval_rows = _interval_rows(burning, QUICK_SUBDIVISIONS if quick else SUBDIVISIONS, fast, reference, t)
    burn_s = best_of(lambda: burning.closed(t), fast)[0]
    constant_s = best_of(lambda: constant.closed(t), fast)[0]
    return {
        "meta": machine_meta(quick, scenario="default (burning)", duration_s=burning.duration),
        "settings": {"rtol": RTOL, "atol": ATOL, "method": METHOD, "fast_repeats": fast, "slow_repeats": slow},
        "truth_comparison": truth_rows,
        "intervals": {"points": n, "rows": interval_rows},
        "constant_mass": {"points": n, "burn_s": burn_s, "constant_s": constant_s, "ratio": burn_s / constant_s},
        "goals": _goals(truth_rows),
    }


_HEADS = f"{'rates':>9} {'attitude':>9} {'velocity':>9}"


def _errors(e):
    return f"{e['rates']:9.1e} {e['attitude']:9.1e} {e['velocity']:9.1e}"


def format_report(results):
    """The printed tables of a :func:`run` result.

    Parameters
    ----------
    results : dict
        As returned by :func:`run`.

    Returns
    -------
    str
    """
    meta, s = results["meta"], results["settings"]
    lines = [
        f"spinaxis {meta['spinaxis_version']}, python {meta['python']}, numpy {meta['numpy']}, "
        f"scipy {meta['scipy']}, {meta['machine']}"
        + ("  [QUICK smoke run: sizes reduced, goals not meaningful]" if meta["quick"] else ""),
        f"burning default scenario, {meta['duration_s']:g} s; truth: solve_ivp {s['method']} rtol {s['rtol']:g} "
        f"atol {s['atol']:g}; best of {s['fast_repeats']} / {s['slow_repeats']}; errors relative to the motion",
        "",
        f"{'points':>8} {'closed [ms]':>11} {'truth [ms]':>11} {'speedup':>8} " + _HEADS,
    ]
    for row in results["truth_comparison"]:
        lines.append(
            f"{row['points']:>8d} {row['closed_form_s'] * 1e3:11.3f} {row['truth_s'] * 1e3:11.1f} "
            f"{row['speedup']:7.1f}x {_errors(row['error_of_motion'])}"
        )
    lines += ["", f"intervals per thrust segment at {results['intervals']['points']} points:"]
    lines.append(f"{'intervals':>9} {'closed [ms]':>11} " + _HEADS)
    for row in results["intervals"]["rows"]:
        lines.append(
            f"{row['intervals_per_segment']:>9d} {row['closed_form_s'] * 1e3:11.3f} {_errors(row['error_of_motion'])}"
        )
    c = results["constant_mass"]
    lines += [
        "",
        f"cost of the burn at {c['points']} points: burning {c['burn_s'] * 1e3:.3f} ms, constant mass "
        f"{c['constant_s'] * 1e3:.3f} ms: {c['ratio']:.2f}x",
        "",
    ]
    for name, goal in results["goals"].items():
        bound = f">= {goal['target_min']:g}" if "target_min" in goal else f"<= {goal['target_max']:g}"
        lines.append(f"goal {name} {bound}: {goal['measured']:.3g}  {'PASS' if goal['pass'] else 'FAIL'}")
    return "\n".join(lines)


def main(argv=None):
    """Command-line entry point: ``[--quick] [--out JSON] [--strict]``.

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
