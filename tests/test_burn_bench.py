"""Smoke test of benchmarks/bench_burn.py: what its ``--quick`` run must produce.

Timings are not judged (the machine decides them); what is judged: the JSON
has its keys, each ratio is the quotient of the timings it names, each goal's
PASS/FAIL follows from its measured value, and the burn predictor agreed with
the burning truth model within the benchmark's accuracy goals (docs/benchmarks.md,
"The burn": 0.1 % of the motion for rates and attitude, 1 % for velocity) at
every size.
"""

from __future__ import annotations

import math

import benchrun
import pytest


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    return benchrun.quick_run("bench_burn.py", tmp_path_factory.mktemp("bench") / "burn.json")


def test_keys_and_ratios(quick_run) -> None:
    _, data = quick_run
    assert set(data) == {"meta", "settings", "truth_comparison", "intervals", "constant_mass", "goals"}
    assert data["settings"]["rtol"] == 1e-10
    for row in data["truth_comparison"]:
        assert math.isfinite(row["closed_form_s"]) and row["closed_form_s"] > 0
        assert row["speedup"] == pytest.approx(row["truth_s"] / row["closed_form_s"], rel=1e-12)
        assert row["speedup"] > 1.0
    mass = data["constant_mass"]
    assert mass["ratio"] == pytest.approx(mass["burn_s"] / mass["constant_s"], rel=1e-12)
    assert [row["intervals_per_segment"] for row in data["intervals"]["rows"]] == [1, 2]


def test_accuracy_against_the_burning_truth(quick_run) -> None:
    _, data = quick_run
    rows = data["truth_comparison"] + data["intervals"]["rows"]
    for row in rows:
        errors = row["error_of_motion"]
        assert 0.0 < errors["rates"] < 1e-3
        assert 0.0 < errors["attitude"] < 1e-3
        assert 0.0 < errors["velocity"] < 1e-2


def test_goals_follow_from_the_measured_values(quick_run) -> None:
    stdout, data = quick_run
    for name, goal in data["goals"].items():
        if "target_min" in goal:
            assert goal["pass"] is (goal["measured"] >= goal["target_min"])
        else:
            assert goal["pass"] is (goal["measured"] <= goal["target_max"])
        line = next(line for line in stdout.splitlines() if line.startswith(f"goal {name} "))
        assert line.endswith("PASS" if goal["pass"] else "FAIL"), line
