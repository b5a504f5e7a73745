#!/usr/bin/env python
"""Calibration of the validity estimate against the truth model, with its coverage.

:mod:`spinaxis.validity` reports the first-order estimate of the closed
form's own error times :data:`spinaxis.validity.SAFETY`.  This script runs a
stratified, seeded set of cases (``benchmarks/_calibration.py``: constant
mass, burns, low spin, large tilt, near resonance, large transverse torques,
an axial torque), each as a user runs it, ``spinaxis.simulate(s,
model="analytic")``, against the truth model ``spinaxis.simulate(s,
model="numeric", rtol=1e-10, kinematics="quaternion")``, and reports per
stratum and overall:

* cases, refused (the closed form raised a ModelError or a ScenarioError),
  accepted and flagged;
* **coverage**: the fraction of the accepted cases whose measured error is
  at most the reported estimate, or at most ``_calibration.FLOOR`` (0.1 %)
  of its motion, for every quantity (rates, attitude, velocity), and its
  one-sided 99 % Clopper-Pearson lower confidence bound; also the strict
  coverage (no floor);
* the median and the largest ratio of the measured error to the estimate
  (the largest over the three quantities, per case);
* missed flags: cases measured above the threshold and not flagged;
* the factor on the bare estimate for which the 99 % lower bound of the
  overall coverage reaches 99 % (:func:`factor_for`), found from the same
  runs: the bare estimate is the reported one over the ``SAFETY`` the run
  was made with.

A case whose estimate of a quantity is zero while its measured error is not
(a symmetric body drops no rate term, so on a burn the rates' estimate is
zero and their error is the burn predictor's own) cannot be covered by any
factor; those are counted apart (``unscalable``) and the factor is chosen
on the quantities a factor acts on, as stated in the report.  The results
are in docs/guide/limits.md, "Calibration of the estimate".

Usage::

    python benchmarks/bench_calibration.py                  # full set, 2 processes
    python benchmarks/bench_calibration.py --quick --out tmp/calibration.json

It is a script, not a test (``tests/test_calibration.py`` checks a seeded
subset); nothing fails unless ``--strict`` and the reported ``SAFETY``
misses the coverage goal.
"""

from __future__ import annotations

import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from _calibration import FLOOR, SEED, STRATA, TRUTH, cases, measure
from _harness import machine_meta, run_main
from scipy.stats import beta

from spinaxis import validity

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "calibration.json"

#: Cases per stratum (full run, and ``--quick``).
PER_STRATUM = 200
QUICK_PER_STRATUM = 3

#: Coverage goal and the confidence of its lower bound.
COVERAGE_GOAL = 0.99
CONFIDENCE = 0.99

#: The factor is searched on this step.
FACTOR_STEP = 0.05

#: Processes of the pool (the machine has 2 cores; at most 2).
WORKERS = min(2, os.cpu_count() or 1)


def lower_bound(covered, n, confidence=CONFIDENCE):
    """One-sided Clopper-Pearson lower confidence bound of a proportion.

    Parameters
    ----------
    covered, n : int
        Successes and trials.
    confidence : float, optional
        Confidence level (0.99: the bound is the 1 % quantile of
        ``Beta(covered, n - covered + 1)``; Clopper & Pearson 1934).

    Returns
    -------
    float
        0 when ``covered`` is 0 (or ``n`` is 0).
    """
    if n == 0 or covered == 0:
        return 0.0
    return float(beta.ppf(1.0 - confidence, covered, n - covered + 1))


def _worst(row, floor=0.0, scalable_only=False):
    """Largest measured-over-estimate ratio of a row over its quantities.

    A quantity whose measured error is at most ``floor`` (a fraction of its
    motion) does not count; one with a zero estimate under a larger error is
    infinite, or left out with ``scalable_only`` (no factor acts on it)."""
    worst = 0.0
    for name in validity.QUANTITIES:
        measured, estimate = row["measured"][name], row["estimate"][name]
        if measured <= floor:
            continue
        if estimate > 0:
            worst = max(worst, measured / estimate)
        elif not scalable_only:
            worst = math.inf
    return worst


def _unscalable(row, floor=0.0):
    """True when a quantity has a zero estimate under an error above ``floor``."""
    return any(row["estimate"][name] == 0 and row["measured"][name] > floor for name in validity.QUANTITIES)


def summarise(rows, floor=FLOOR):
    """Counts, coverage and ratios of a set of measured rows.

    Parameters
    ----------
    rows : list of dict
        From :func:`_calibration.measure`.
    floor : float, optional
        An error at most this fraction of its motion counts as covered
        (``_calibration.FLOOR``).

    Returns
    -------
    dict
        ``cases``, ``refused``, ``truth_failed``, ``accepted``, ``flagged``;
        ``covered``, ``coverage`` and its ``lower_bound``: accepted cases whose
        measured error is at most the reported estimate (or ``floor``) for
        every quantity; ``unscalable``: cases with a zero estimate under an
        error above ``floor``, which no factor covers; ``coverage_scalable``
        and ``lower_bound_scalable``: the same over the quantities a factor
        acts on; ``coverage_strict``: with no floor, every quantity;
        ``missed_flags``: measured above the threshold, not flagged;
        ``ratio_median`` (measured over the reported estimate, the largest of
        the quantities a factor acts on, per case), ``ratio_max`` (the same,
        errors above ``floor``) and ``ratio_max_all`` (any error).
    """
    accepted = [row for row in rows if row["status"] == "accepted"]
    n = len(accepted)
    worst = np.array([_worst(row, floor) for row in accepted])
    scalable = np.array([_worst(row, floor, scalable_only=True) for row in accepted])
    every = np.array([_worst(row, 0.0, scalable_only=True) for row in accepted])
    strict = int(np.sum(np.array([_worst(row) for row in accepted]) <= 1.0))
    covered, covered_scalable = int(np.sum(worst <= 1.0)), int(np.sum(scalable <= 1.0))
    missed = sum(
        1
        for row in accepted
        if not row["flagged"] and any(row["measured"][q] > validity.THRESHOLD for q in validity.QUANTITIES)
    )
    above = scalable[scalable > 0]
    return {
        "cases": len(rows),
        "refused": sum(row["status"] == "refused" for row in rows),
        "truth_failed": sum(row["status"] == "truth failed" for row in rows),
        "accepted": n,
        "flagged": sum(bool(row["flagged"]) for row in accepted),
        "covered": covered,
        "coverage": covered / n if n else None,
        "lower_bound": lower_bound(covered, n),
        "unscalable": sum(_unscalable(row, floor) for row in accepted),
        "covered_scalable": covered_scalable,
        "coverage_scalable": covered_scalable / n if n else None,
        "lower_bound_scalable": lower_bound(covered_scalable, n),
        "coverage_strict": strict / n if n else None,
        "missed_flags": missed,
        "ratio_median": float(np.median(every)) if n else None,
        "ratio_max": float(np.max(above)) if above.size else None,
        "ratio_max_all": float(np.max(every)) if n else None,
    }


def factor_for(rows, safety, goal=COVERAGE_GOAL, floor=FLOOR, step=FACTOR_STEP):
    """Smallest factor on the bare estimate whose coverage's lower bound meets ``goal``.

    The coverage is that of the quantities a factor acts on
    (``coverage_scalable`` of :func:`summarise`).

    Parameters
    ----------
    rows : list of dict
        Measured rows; the accepted ones count.
    safety : float
        The ``SAFETY`` the estimates were reported with (the bare estimate
        is the reported one over it).
    goal : float, optional
        Coverage the 99 % lower bound must reach.
    floor : float, optional
        Errors at most this fraction of their motion count as covered.
    step : float, optional
        The factor is a multiple of ``step``.

    Returns
    -------
    float or None
        None when no finite factor reaches the goal.
    """
    accepted = [row for row in rows if row["status"] == "accepted"]
    bare = np.sort([_worst(row, floor, scalable_only=True) * safety for row in accepted])
    n = bare.size
    if n == 0 or lower_bound(n, n) < goal:
        return None
    misses = 0  # the most cases the factor may leave above it
    while lower_bound(n - misses - 1, n) >= goal:
        misses += 1
    needed = bare[n - misses - 1]
    if not math.isfinite(needed):
        return None
    return round(math.ceil(needed / step - 1e-9) * step, 10)


def _run_all(pending, workers):
    if workers <= 1:
        return [measure(stratum, index) for stratum, index in pending]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(measure, *zip(*pending), chunksize=4))


def run(quick=False):
    """Measure every case and summarise it as a JSON-ready dict.

    Parameters
    ----------
    quick : bool, default False
        A few cases per stratum (smoke run).

    Returns
    -------
    dict
        ``meta``, ``settings``, ``strata`` (per stratum and ``"all"``: see
        :func:`summarise`), ``factor`` (the factor for the goal, None when
        none reaches it), ``goals`` and the measured ``rows``.
    """
    per = QUICK_PER_STRATUM if quick else PER_STRATUM
    pending = cases(per)
    start = time.perf_counter()
    rows = _run_all(pending, WORKERS)
    wall = time.perf_counter() - start
    numeric = rows
    rows = [_json_row(row) for row in rows]
    strata = {name: summarise([row for row in numeric if row["stratum"] == name]) for name in STRATA}
    strata["all"] = summarise(numeric)
    factor = factor_for(numeric, validity.SAFETY)
    overall = strata["all"]
    return {
        "meta": machine_meta(quick, seed=SEED, workers=WORKERS),
        "settings": {
            "per_stratum": per,
            "safety": validity.SAFETY,
            "threshold": validity.THRESHOLD,
            "tilt_limit": validity.TILT_LIMIT,
            "floor": FLOOR,
            "truth": TRUTH,
            "coverage_goal": COVERAGE_GOAL,
            "confidence": CONFIDENCE,
            "wall_seconds": wall,
            "case_seconds": float(sum(row.get("seconds", 0.0) for row in rows)),
        },
        "strata": strata,
        "factor": factor,
        "goals": {
            "coverage": {
                "goal": COVERAGE_GOAL,
                "measured": overall["lower_bound_scalable"],
                "pass": overall["lower_bound_scalable"] >= COVERAGE_GOAL,
            }
        },
        "rows": rows,
    }


def _json_row(row):
    """The row with infinities written as ``"inf"`` (JSON has none): a zero estimate under an error."""
    out = dict(row)
    for key in ("estimate", "measured", "ratio"):
        if key in row:
            out[key] = {name: (value if math.isfinite(value) else "inf") for name, value in row[key].items()}
    return out


def _percent(value):
    return "-" if value is None else f"{100 * value:.1f}"


def _number(value):
    return "-" if value is None else f"{value:.3g}"


def format_report(results):
    """The per-stratum table, the factor and the goal, as text.

    Parameters
    ----------
    results : dict
        From :func:`run`.

    Returns
    -------
    str
    """
    s = results["settings"]
    lines = [
        f"validity calibration: {s['per_stratum']} cases per stratum, SAFETY {s['safety']:g}, truth rtol "
        f"{s['truth']['rtol']:g}, {results['meta']['workers']} processes, {s['wall_seconds']:.0f} s wall "
        f"({s['case_seconds']:.0f} s of cases)",
        f"covered: measured error <= the reported estimate, or <= {s['floor']:g} of the motion, for every quantity",
        "",
        f"{'stratum':18s} {'cases':>5s} {'refused':>7s} {'flagged':>7s} {'cov %':>6s} {'lb %':>6s} "
        f"{'zero':>4s} {'cov* %':>6s} {'lb* %':>6s} {'strict':>6s} {'median':>7s} {'largest':>7s} {'any':>7s} "
        f"{'missed':>6s}",
    ]
    for name, row in results["strata"].items():
        lines.append(
            f"{name:18s} {row['cases']:5d} {row['refused']:7d} {row['flagged']:7d} {_percent(row['coverage']):>6s} "
            f"{_percent(row['lower_bound']):>6s} {row['unscalable']:4d} {_percent(row['coverage_scalable']):>6s} "
            f"{_percent(row['lower_bound_scalable']):>6s} {_percent(row['coverage_strict']):>6s} "
            f"{_number(row['ratio_median']):>7s} {_number(row['ratio_max']):>7s} {_number(row['ratio_max_all']):>7s} "
            f"{row['missed_flags']:6d}"
        )
    lines += [
        "",
        f"lb: one-sided {100 * s['confidence']:.0f} % Clopper-Pearson lower bound; zero: cases with a zero estimate "
        "under a larger error (no factor covers them); cov*, lb*: the quantities a factor acts on; strict: no "
        "floor, every quantity; median, largest: measured / reported estimate (largest: errors above the floor; "
        "any: every error); missed: measured above the threshold, not flagged",
        f"factor on the bare estimate for a {100 * s['coverage_goal']:.0f} % lower bound of cov*: "
        f"{_number(results['factor'])}",
    ]
    for name, goal in results["goals"].items():
        verdict = "PASS" if goal["pass"] else "FAIL"
        lines.append(
            f"goal {name}: lower bound {_percent(goal['measured'])} % >= {_percent(goal['goal'])} %: {verdict}"
        )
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
        quick_help=f"{QUICK_PER_STRATUM} cases per stratum (smoke run)",
        default_out=DEFAULT_OUT,
        run=run,
        report=format_report,
    )


if __name__ == "__main__":
    sys.exit(main())
