"""The validity estimate bounds the measured error on a seeded subset of its calibration set.

The cases are the first few of every stratum of ``benchmarks/_calibration.py``,
the generator of ``benchmarks/bench_calibration.py`` (docs/guide/limits.md,
"Calibration of the estimate"): each runs through ``spinaxis.simulate`` as a
user calls it, against the truth model at rtol 1e-10, an independent
reference.  The full set is the script's; here every accepted case must be
bounded by its reported estimate, quantity by quantity, with no slack but
round-off (:data:`ROUNDING`) and the calibration's floor (an error below 0.1 %
of its motion is not counted); a flagged case, outside the domain, within
:data:`FLAGGED` times its estimate.  On a burn the reported estimate
includes the series' truncation (docs/theory/burn.md, eq.
(eq-burn-reported)): the rates of a symmetric body, which drop no
small-angle term, are bounded by it too (their own test).
"""

from __future__ import annotations

import importlib.util
import math
import sys

import pytest
from benchrun import BENCHMARKS

from spinaxis import validity


def _load(name):
    """The module ``benchmarks/<name>.py``, with its folder on the path as when it runs as a script."""
    sys.path.insert(0, str(BENCHMARKS))
    try:
        spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(BENCHMARKS))
    return module


calibration = _load("_calibration")

#: Cases per stratum of the subset (7 strata).
PER_STRATUM = 6

#: Round-off allowed over the estimate: a relative 1e-9 and an absolute
#: 1e-12 of the motion.
ROUNDING = (1e-9, 1e-12)

#: A flagged case may reach this multiple of its estimate: the calibration's
#: largest ratio above the floor was 1.63 (docs/guide/limits.md,
#: "Calibration of the estimate"), out of the domain, where the first order
#: underestimates and the flag already tells the user.
FLAGGED = 2.0


@pytest.fixture(scope="module")
def rows():
    return [calibration.measure(stratum, index) for stratum, index in calibration.cases(PER_STRATUM)]


def test_every_accepted_case_is_bounded_by_its_estimate(rows) -> None:
    """Unflagged: measured <= the estimate, or <= the calibration's floor (0.1 % of the motion).
    Flagged: measured <= FLAGGED times the estimate."""
    accepted = [row for row in rows if row["status"] == "accepted"]
    assert len(accepted) >= 0.8 * len(rows)  # refusals are the exception (mostly low spin with a burn)
    assert {row["stratum"] for row in accepted} == set(calibration.STRATA)
    checked = flagged = 0
    for row in accepted:
        for name in validity.QUANTITIES:
            estimate, measured = row["estimate"][name], row["measured"][name]
            bound = FLAGGED * estimate if row["flagged"] else max(estimate, calibration.FLOOR)
            assert measured <= bound * (1 + ROUNDING[0]) + ROUNDING[1], (row["stratum"], row["index"], name, bound)
            checked += 1
        flagged += row["flagged"]
    assert checked >= 2.5 * len(accepted)
    assert 0 < flagged < len(accepted)  # both kinds are in the subset


def test_the_rates_of_a_burn_carry_the_series_truncation(rows) -> None:
    """A burning symmetric body drops no small-angle term of its rates: their estimate is the
    series' truncation, not zero, and bounds their measured error (the test above)."""
    burns = [row for row in rows if row["status"] == "accepted" and row["kind"] != "constant-mass"]
    assert burns  # the subset holds burns
    moving = [row for row in burns if row["measured"]["rates"] > 0]
    assert moving and all(row["estimate"]["rates"] > 0 for row in moving)


def test_refusals_are_the_adiabatic_series_of_a_burn_or_a_spin_up(rows) -> None:
    refused = [row for row in rows if row["status"] == "refused"]
    assert refused  # the subset reaches where the burning closed form is refused
    for row in refused:
        burning = row["kind"] != "constant-mass" or row["stratum"] == "axial torque"
        assert burning and "initial.rates[2]" in row["reason"], row
    assert all(row["status"] != "truth failed" for row in rows)


def test_the_cases_are_seeded_and_in_the_documented_domain() -> None:
    first, _ = calibration.case("large tilt", 3)
    again, _ = calibration.case("large tilt", 3)
    assert first.initial == again.initial and first.body == again.body
    tilts = [math.hypot(*calibration.case("large tilt", k)[0].initial.angles[:2]) for k in range(20)]
    assert 0.2 <= min(tilts) and max(tilts) <= validity.TILT_LIMIT
    kinds = {calibration.case("burn", k)[1] for k in range(20)}
    assert kinds == {"default", "short", "long", "inertia"}


@pytest.fixture(scope="module")
def bench():
    return _load("bench_calibration")


def test_lower_bound_is_clopper_pearson(bench) -> None:
    # All n covered: the bound solves p**n = 0.01 (Clopper & Pearson 1934).
    assert bench.lower_bound(500, 500) == pytest.approx(0.01 ** (1 / 500), rel=1e-12)
    assert bench.lower_bound(0, 10) == 0.0
    # 990 of 1000: the exact binomial tail at the bound is 1 %.
    from scipy.stats import binom

    p = bench.lower_bound(990, 1000)
    assert binom.sf(989, 1000, p) == pytest.approx(0.01, rel=1e-6)


def test_factor_for_leaves_only_the_misses_the_bound_allows(bench) -> None:
    def row(ratio):
        estimate = {name: 0.01 for name in validity.QUANTITIES}
        measured = {**estimate, "attitude": 0.01 * ratio}
        return {"status": "accepted", "estimate": estimate, "measured": measured}

    # 1310 cases, bare ratios 1 except five: the bound allows five misses at 1310.
    rows = [row(1.0)] * 1305 + [row(x) for x in (2.1, 2.2, 3.0, 4.0, 7.0)]
    assert bench.factor_for(rows, safety=1.0) == pytest.approx(1.0)
    rows = [row(1.0)] * 1304 + [row(x) for x in (1.93, 2.1, 2.2, 3.0, 4.0, 7.0)]
    assert bench.factor_for(rows, safety=1.0) == pytest.approx(1.95)
    assert bench.factor_for(rows[:100], safety=1.0) is None  # 100 cases cannot show 99 % at 99 %
