"""The validity count of a Monte Carlo study (spinaxis.montecarlo.screen): the
cases whose own error estimate leaves the small-angle domain, counted against
an independent loop that runs every case through ``spinaxis.simulate``.
Every random draw is seeded."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from test_montecarlo_burn import _case_scenario

import spinaxis
from spinaxis import cli
from spinaxis import montecarlo as mc
from spinaxis.errors import ScenarioError, ValidityWarning
from spinaxis.montecarlo import batch as mc_batch
from spinaxis.montecarlo import screen
from spinaxis.montecarlo.runner import nominal_screen
from spinaxis.montecarlo.sampling import case_scalars
from spinaxis.scenario import CONSTANT_MASS_TOML, DEFAULT_SCENARIO_TOML, Scenario, loads_scenario
from spinaxis.validity import QUANTITIES

#: The constant-mass example with wide transverse rates (up to a few percent
#: of the spin) and its inertias kept at nominal: some cases leave the
#: domain, and the screen passes over some that do not.
WIDE = CONSTANT_MASS_TOML + "[dispersions]\ninertia = [0.0, 0.0, 0.0]\nrates = [0.05, 0.05, 0.0]\n"

CASES = 150


def _reference_flags(sc: Scenario, result) -> list[int]:
    """The flagged cases by each case's own run of ``spinaxis.simulate`` (its
    ``traj.validity``), each case built independently of spinaxis.montecarlo
    (``_case_scenario`` of the burning study's tests)."""
    flagged = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValidityWarning)
        for k in range(result.cases):
            case = _case_scenario(sc, {n: float(v[k]) for n, v in result.deltas.items()})
            if bool(spinaxis.simulate(case, model="analytic").validity.flagged):
                flagged.append(k)
    return flagged


@pytest.fixture(scope="module")
def wide():
    sc = loads_scenario(WIDE)
    with pytest.warns(ValidityWarning, match=f"of {CASES} cases leave the small-angle domain"):
        result = mc.run(sc, cases=CASES, seed=3, chunk_cases=64, keep_inputs=True, executor=1)
    return sc, result, _reference_flags(sc, result)


def test_the_count_equals_every_case_own_trajectory_estimate(wide) -> None:
    _, result, reference = wide
    count = result.validity
    # Some cases out of the domain, not all; the screen left some out.
    assert 0 < len(reference) < CASES
    assert count.candidates < CASES
    assert count.method == "trajectory" and count.confirmed == count.candidates
    assert count.flagged == len(reference) and count.flagged_range == (len(reference), len(reference))
    assert list(count.flagged_cases) == reference
    assert sum(count.quantities.values()) >= count.flagged
    stats = result.to_dict()["validity"]
    assert stats["flagged"] == len(reference) and stats["threshold"] == 0.01
    assert stats["flagged_cases"] == reference and stats["confirm_cap"] == screen.CONFIRM_CASES


def test_the_nominal_estimate_is_that_of_simulate(wide) -> None:
    sc, result, _ = wide
    traj = spinaxis.simulate(sc, model="analytic")
    for name in ("rates", "attitude", "velocity"):
        assert result.validity.nominal[name] == pytest.approx(float(getattr(traj.validity, name)), rel=1e-9, abs=1e-15)


def test_the_count_does_not_depend_on_the_executor(wide) -> None:
    sc, result, _ = wide
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValidityWarning)
        threads = mc.run(sc, cases=CASES, seed=3, chunk_cases=64, executor=mc.LocalExecutor(3))
    assert threads.validity == result.validity


def test_beyond_the_cap_a_sample_of_the_candidates_estimates_the_count(wide, monkeypatch) -> None:
    sc, result, reference = wide
    monkeypatch.setattr(screen, "CONFIRM_CASES", 40)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValidityWarning)
        sampled = mc.run(sc, cases=CASES, seed=3, chunk_cases=64, executor=1).validity
    assert sampled.method == "sampled" and sampled.confirmed == 40
    assert sampled.candidates == result.validity.candidates
    # The confirmed sample is exact where it looked, and the estimate scales it.
    assert set(sampled.flagged_cases) <= set(reference)
    assert sampled.flagged == round(len(sampled.flagged_cases) / 40 * sampled.candidates)
    low, high = sampled.flagged_range
    assert low <= len(reference) <= high  # the 95 % range holds the true count here
    assert len(sampled.flagged_cases) <= low and high <= sampled.candidates
    assert sampled.to_dict()["confirm_cap"] == 40


def test_the_constant_mass_example_has_no_flagged_case() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", ValidityWarning)
        result = mc.run(spinaxis.example_scenario("constant-mass"), cases=200, seed=5, executor=1)
    assert result.validity.method == "trajectory" and result.validity.confirmed == result.validity.candidates
    assert result.validity.flagged == 0 and result.to_dict()["validity"]["flagged"] == 0


def test_the_burning_default_counts_what_each_case_own_estimate_says() -> None:
    # simulate's estimate flags a few of the default burn's cases (its inertia
    # asymmetry): the count finds exactly those.
    sc = loads_scenario(DEFAULT_SCENARIO_TOML)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValidityWarning)
        result = mc.run(sc, cases=120, seed=5, chunk_cases=64, keep_inputs=True, executor=1)
    reference = _reference_flags(sc, result)
    assert result.validity.method == "trajectory"
    assert list(result.validity.flagged_cases) == reference
    assert result.validity.flagged == len(reference)


def test_the_threshold_is_configurable_and_recorded(tmp_path, capsys) -> None:
    scenario = tmp_path / "wide.toml"
    scenario.write_text(WIDE, encoding="utf-8")
    out = tmp_path / "stats.json"
    args = ["montecarlo", str(scenario), "--cases", str(CASES), "--seed", "3", "--out", str(out), "--threads", "1"]
    assert cli.main([*args, "--validity-threshold", "1000"]) == 0
    captured = capsys.readouterr()
    stats = json.loads(out.read_text(encoding="utf-8"))
    assert stats["validity"]["threshold"] == 1000.0 and stats["validity"]["flagged"] == 0
    assert "validity: 0 of 150 cases leave the small-angle domain" in captured.out
    assert captured.err == ""  # nothing flagged: no warning
    assert cli.main(args) == 0
    captured = capsys.readouterr()
    stats = json.loads(out.read_text(encoding="utf-8"))
    assert stats["validity"]["threshold"] == 0.01 and stats["validity"]["flagged"] > 0
    warning = [line for line in captured.err.splitlines() if "small-angle domain" in line]
    assert len(warning) == 1 and warning[0].startswith("spinaxis: warning: ")
    assert "--verify" in warning[0]
    with pytest.raises(SystemExit) as info:
        cli.main([*args, "--validity-threshold", "-1"])
    assert info.value.code == 2


def test_a_nominal_tilt_beyond_the_limit_is_refused() -> None:
    text = CONSTANT_MASS_TOML.replace("angles = [0.0, 0.0, 0.0]", "angles = [0.6, 0.0, 0.0]")
    with pytest.raises(ScenarioError) as info:
        mc.run(loads_scenario(text), cases=10)
    assert info.value.field == "initial.psi, initial.phi"
    with pytest.raises(ScenarioError, match="validity_threshold"):
        mc.run(loads_scenario(WIDE), cases=10, validity_threshold=float("nan"))


def test_the_screen_scales_the_nominal_estimate_by_the_endpoint_bounds() -> None:
    plan = mc.make_plan(loads_scenario(WIDE), cases=10)
    s = screen.Screen(nominal=(0.0, 0.002, 0.001), bound=(0.0, 0.2, 0.1), threshold=0.01)
    state0 = [np.zeros(2) for _ in range(12)]
    state0[2] = np.full(2, 6.0)
    final = [np.array([0.01, 0.02]) for _ in range(12)]
    final[2] = np.full(2, 6.0)
    bound = spinaxis.validity.endpoint_bound(state0, final, plan.body5, plan.duration)
    expected = np.fmax(0.002 * np.asarray(bound.attitude) / 0.2, 0.001 * np.asarray(bound.velocity) / 0.1)
    # No rate bound for a symmetric body: the nominal 0 stays 0.
    np.testing.assert_allclose(s.scaled(state0, final, plan.body5, plan.duration), expected, rtol=1e-12)
    asymmetric = (1000.0, 1100.0, 1600.0, 0.0, 1200.0)
    assert np.all(np.isinf(s.scaled(state0, final, asymmetric, plan.duration)))  # a zero nominal bound cannot scale
    assert np.all(s.candidates(state0, final, asymmetric, plan.duration))


#: Burning and spin-changing studies whose confirmations go through the burn predictor: the
#: default burn (its burn time dispersed: every case has its own thrust table), the same with
#: one table for all, and the constant-mass example with an axial torque (no motor).
CHANGING = {
    "burn": DEFAULT_SCENARIO_TOML,
    "one table": DEFAULT_SCENARIO_TOML + "[dispersions]\nburn_time = 0.0\n",
    "axial torque": CONSTANT_MASS_TOML.replace("torque = [18.0, 0.0, 0.0]", "torque = [18.0, 0.0, 5.0]"),
}


@pytest.mark.parametrize("name", sorted(CHANGING))
def test_a_batch_of_burning_estimates_is_each_case_own(name) -> None:
    # The batched evaluation (spinaxis.montecarlo.batch) against case_validity case by case
    # (the burn predictor on one case, then its estimate), on seeded cases; one case is
    # given almost no spin, where the burning series diverges and the estimate is infinite.
    plan = mc.make_plan(loads_scenario(CHANGING[name]), cases=24, seed=5, chunk_cases=24)
    assert plan.changing
    deltas, _ = mc.sample_chunk(plan, 0)
    if plan.motor is not None:
        deltas["r"] = np.where(np.arange(24) == 7, 0.01 - plan.state0[2], deltas.get("r", 0.0))
    reference = np.array(
        [
            [float(getattr(screen.case_validity(plan, case_scalars(plan, k, deltas)), q)) for q in QUANTITIES]
            for k in range(24)
        ]
    )
    batch = mc_batch.burn_fractions(plan, deltas)
    assert batch.shape == (24, 3)
    # The estimates include the series' truncation (the ratio of its last kept term to its first),
    # which the batch forms from coefficients grouped otherwise than one case alone: they agree to
    # about 4e-8 of themselves, the small-angle part alone to 1e-8.
    np.testing.assert_allclose(batch, reference, rtol=1e-7, atol=0.0)
    if plan.motor is not None:
        assert np.all(np.isinf(batch[7])) and np.all(np.isfinite(np.delete(batch, 7, axis=0)))
    # confirm() takes the batch path and reports the same numbers per case.
    confirmations = screen.confirm(plan, tuple(range(24)), deltas)
    np.testing.assert_allclose([c.fractions for c in confirmations], reference, rtol=1e-7, atol=0.0)


@pytest.mark.parametrize("rate_bound", [0.0, 1e-9])
def test_the_screen_verdict_is_that_of_the_whole_scaled_estimate(rate_bound) -> None:
    # candidates() scales the rates first and forms the whole endpoint bound only for the cases
    # they leave: its verdict must be the scaled estimate's over all three quantities, case by
    # case.  Half the cases are symmetric (no rate bound), half not; a degenerate nominal rate
    # bound (0, a symmetric nominal body) makes every asymmetric case a candidate on its rates.
    sc = loads_scenario(CONSTANT_MASS_TOML + "[dispersions]\nrates = [0.02, 0.02, 0.0]\nangles = [0.2, 0.2, 0.0]\n")
    plan = mc.make_plan(sc, cases=4000, seed=11, chunk_cases=4000)
    deltas, _ = mc.sample_chunk(plan, 0)
    symmetric = np.arange(4000) % 2 == 0
    deltas["D2"] = np.where(symmetric, deltas["D1"], deltas["D2"])
    cases = mc.case_inputs(plan, deltas)
    final = spinaxis.analytic.final_state(cases.state0, cases.body, cases.schedule, positions=False, check=False)
    s = screen.Screen(nominal=(1e-4, 2e-3, 1e-4), bound=(rate_bound, 1e3, 1.0), threshold=0.01)
    verdict = s.candidates(cases.state0, final, cases.body, plan.duration)
    tilt = np.hypot(cases.state0[3], cases.state0[4])
    whole = (s.scaled(cases.state0, final, cases.body, plan.duration) > screen.SCREEN_FRACTION * 0.01) | (
        tilt > spinaxis.validity.TILT_LIMIT
    )
    np.testing.assert_array_equal(verdict, whole)
    assert 0 < np.sum(verdict[symmetric]) < symmetric.sum()  # the cases the rates leave are screened too
    assert np.any(tilt > spinaxis.validity.TILT_LIMIT)


@pytest.mark.parametrize(("toml", "cases", "seed"), [(WIDE, 300, 9), (DEFAULT_SCENARIO_TOML, 120, 6)])
def test_the_screen_passes_on_every_case_its_own_estimate_flags(toml, cases, seed, monkeypatch) -> None:
    # Brute force: every case's own trajectory estimate, one case at a time (case_validity),
    # on seeded sets where some cases are flagged; the screen of the study's chunk must have
    # passed each of those on to a confirmation.  On the wide constant-mass set it also
    # leaves cases out, so the test would see one it wrongly dropped.
    monkeypatch.setattr(screen, "CONFIRM_CASES", cases)  # the chunk hands on all its candidates
    plan = mc.make_plan(loads_scenario(toml), cases=cases, seed=seed, chunk_cases=cases)
    chunk = mc.run_chunk(plan, 0, keep_inputs=True, screen=nominal_screen(plan))
    candidate = np.zeros(cases, dtype=bool)
    candidate[chunk.candidates.cases] = True
    assert chunk.candidates.count == candidate.sum()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        flagged = np.array(
            [bool(screen.case_validity(plan, case_scalars(plan, k, chunk.deltas)).flagged) for k in range(cases)]
        )
    assert flagged.any()
    assert np.all(candidate[flagged]), np.flatnonzero(flagged & ~candidate)
    if toml is WIDE:
        assert not candidate.all()
