"""Smoke test of benchmarks/bench_burn.py: what its ``--quick`` run must produce.

Timings are not judged (the machine decides them), only the direction of
their ratios where the work differs by far more than a busy machine's noise:
the truth model integrating 60 s of the burn is slower than the closed form
(about 160x at the quick sizes), and the burning closed form is slower than
the constant-mass one (it adds the motor's quadratures).  Also judged: the
JSON has its keys, each goal's PASS/FAIL follows from its measured value,
the burn predictor agreed with the burning truth model within the accuracy
of docs/theory/burn.md (0.1 % of the motion for rates and attitude, 1 % for
velocity) at every size, and more intervals per thrust-table segment do not
change that error (what is left is the small-angle error of the model, not
the quadrature's).
"""

from __future__ import annotations

import math

import benchrun
import pytest

#: The module's tests share one quick run: on one pytest-xdist worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("bench_burn")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    return benchrun.quick_run("bench_burn.py", tmp_path_factory.mktemp("bench") / "burn.json")


def test_keys_and_ratios(quick_run) -> None:
    _, data = quick_run
    assert set(data) == {"meta", "settings", "truth_comparison", "intervals", "constant_mass", "goals"}
    assert data["settings"]["rtol"] == 1e-10
    for row in data["truth_comparison"]:
        assert math.isfinite(row["closed_form_s"]) and row["closed_form_s"] > 0
        assert row["closed_form_s"] < row["truth_s"], row
        assert row["speedup"] > 1.0, row
    mass = data["constant_mass"]
    assert 0.0 < mass["constant_s"] < mass["burn_s"], mass
    assert mass["ratio"] > 1.0, mass
    assert [row["intervals_per_segment"] for row in data["intervals"]["rows"]] == [1, 2]


def test_accuracy_against_the_burning_truth(quick_run) -> None:
    _, data = quick_run
    rows = data["truth_comparison"] + data["intervals"]["rows"]
    for row in rows:
        errors = row["error_of_motion"]
        assert 0.0 < errors["rates"] < 1e-3
        assert 0.0 < errors["attitude"] < 1e-3
        assert 0.0 < errors["velocity"] < 1e-2


def test_more_intervals_do_not_buy_accuracy(quick_run) -> None:
    # The quadrature is converged at one interval per segment: two give the
    # same error to 1 % (measured: to 5e-5 of it).
    one, two = (row["error_of_motion"] for row in quick_run[1]["intervals"]["rows"])
    for group in ("rates", "attitude", "velocity"):
        assert two[group] == pytest.approx(one[group], rel=1e-2), group


def test_goals_follow_from_the_measured_values(quick_run) -> None:
    stdout, data = quick_run
    for name, goal in data["goals"].items():
        if "target_min" in goal:
            assert goal["pass"] is (goal["measured"] >= goal["target_min"])
        else:
            assert goal["pass"] is (goal["measured"] <= goal["target_max"])
        line = next(line for line in stdout.splitlines() if line.startswith(f"goal {name} "))
        assert line.endswith("PASS" if goal["pass"] else "FAIL"), line
