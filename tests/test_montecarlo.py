"""Monte Carlo numerics (spinaxis.montecarlo): vectorisation, sampling, redraws,
profiles, statistics, sensitivity and the truth spot-check.  Every random draw
is seeded."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import spinaxis
from spinaxis import montecarlo as mc
from spinaxis.errors import InputFileError, ModelError, ScenarioError, UnstableSpinWarning, ValidityWarning
from spinaxis.model import Body, Charge, Loads, Schedule, Segment, State, triangle_violation
from spinaxis.quantities import METRIC_NAMES
from spinaxis.scenario import Scenario, loads_scenario
from spinaxis.trajectory import terminal_metrics

BODY = "[body]\ninertia = [1000.0, 1000.0, 1600.0]\nrotor_momentum = 30.0\nmass = 1200.0\n"

#: Two load segments, a charge, every dispersion kind (normal and uniform,
#: per key and per component) and steps = 2, so that simulate() is cheap.
RICH = (
    BODY
    + "[charge]\ncharge = 0.5\nfield = 2.0\nlength = 1.5\nfield_angle = 0.25\n"
    + "[time]\nduration = 20.0\nsteps = 2\n"
    + "[[loads.segments]]\nt_start = 0.0\nt_end = 12.0\ntorque = [18.0, -4.0, 0.0]\nforce = [42.0, 0.0, 12000.0]\n"
    + "[[loads.segments]]\nt_start = 12.0\nt_end = 25.0\ntorque = [0.0, 3.0, 0.0]\nforce = [0.0, 10.0, 6000.0]\n"
    + "[dispersions]\n"
    + "inertia = {uniform = [[-20.0, 20.0], [-10.0, 5.0], [0.0, 30.0]]}\n"
    + "rotor_momentum = 2.0\n"
    + "torque = {uniform = [[-1.5, 1.5], [-1.5, 1.5], [0.0, 0.0]]}\n"
    + "force = [5.0, 5.0, 50.0]\n"
    + "rates = [0.002, 0.002, 0.01]\n"
    + "angles = [0.001, 0.002, 0.5]\n"
)

PROFILE_CSV = "t_start,t_end,M1,M2\n2.0,5.0,-10.0,4.0\n5.0,8.5,6.0,-2.0\n15.0,20.0,1.0,1.0\n"


def _reference_scenario(sc: Scenario, profile_rows, delta: dict[str, float]) -> Scenario:
    """One case as a plain Scenario, built independently of spinaxis.montecarlo:
    the profile is merged by evaluating scenario and profile loads at the
    midpoint of every interval between breakpoints."""
    duration = sc.duration
    segments = list(sc.schedule())
    cuts = {0.0, duration}
    cuts |= {t for seg in segments for t in (seg.t_start, seg.t_end) if t < duration}
    cuts |= {t for row in profile_rows for t in row[:2]}
    cuts = sorted(cuts)
    bias_t = [delta.get(n, 0.0) for n in ("M1", "M2", "M3")]
    bias_f = [delta.get(n, 0.0) for n in ("f1", "f2", "f3")]
    merged = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        mid = 0.5 * (a + b)
        seg = next(s for s in segments if s.t_start <= mid < s.t_end)
        control = next(((r[2], r[3]) for r in profile_rows if r[0] <= mid < r[1]), (0.0, 0.0))
        torque = [seg.loads.torque[0] + control[0], seg.loads.torque[1] + control[1], seg.loads.torque[2]]
        merged.append(
            Segment(
                a,
                b,
                Loads(
                    tuple(x + d for x, d in zip(torque, bias_t)), tuple(x + d for x, d in zip(seg.loads.force, bias_f))
                ),
            )
        )
    body = sc.body
    inertia = tuple(d + delta.get(n, 0.0) for d, n in zip(body.inertia, ("D1", "D2", "D3")))
    ini = sc.initial
    return Scenario(
        body=Body(inertia, body.rotor_momentum + delta.get("lambda3", 0.0), body.mass, body.charge),
        loads=Schedule(merged),
        initial=State(
            tuple(x + delta.get(n, 0.0) for x, n in zip(ini.rates, ("p", "q", "r"))),
            tuple(x + delta.get(n, 0.0) for x, n in zip(ini.angles, ("psi", "phi", "theta"))),
            ini.velocity,
            ini.position,
        ),
        duration=duration,
        steps=2,
    )


@pytest.fixture(scope="module")
def profile_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("profile") / "profile.csv"
    path.write_text(PROFILE_CSV, encoding="utf-8")
    return path


# -- the vectorised run equals the case-by-case reference ----------------------


def test_statistics_equal_the_case_by_case_simulate_reference(profile_path) -> None:
    sc = loads_scenario(RICH)
    assert isinstance(sc.body.charge, Charge)
    # Small chunks: several streams and a partial last chunk.
    result = mc.run(sc, cases=300, seed=11, profile=profile_path, keep_inputs=True, chunk_cases=64)
    assert result.plan.n_chunks == 5
    assert set(result.deltas) == {
        "D1",
        "D2",
        "D3",
        "lambda3",
        "M1",
        "M2",
        "f1",
        "f2",
        "f3",
        "p",
        "q",
        "r",
        "psi",
        "phi",
        "theta",
    }
    rows = [tuple(map(float, line.split(","))) for line in PROFILE_CSV.splitlines()[1:]]
    reference = {name: np.empty(result.cases) for name in METRIC_NAMES}
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnstableSpinWarning)
        # simulate's validity estimate is not what is compared here (closed
        # form against closed form).
        warnings.simplefilter("ignore", ValidityWarning)
        for k in range(result.cases):
            delta = {name: float(values[k]) for name, values in result.deltas.items()}
            case = _reference_scenario(sc, rows, delta)
            metrics = terminal_metrics(spinaxis.simulate(case, model="analytic"), case.body)
            for name in METRIC_NAMES:
                reference[name][k] = metrics[name]
    for name in METRIC_NAMES:
        np.testing.assert_allclose(result.metrics[name], reference[name], rtol=1e-12, atol=0, err_msg=name)
        expected = mc.statistics(reference[name]).to_dict()
        for stat, value in result.stats[name].items():
            assert value == pytest.approx(expected[stat], rel=1e-12, abs=0), (name, stat)
    # The reference statistics themselves, computed without mc.statistics.
    vpe = np.sort(reference["vpe"])
    assert result.stats["vpe"]["mean"] == pytest.approx(vpe.sum() / vpe.size, rel=1e-12)
    assert result.stats["vpe"]["std"] == pytest.approx(
        math.sqrt(np.sum((vpe - vpe.mean()) ** 2) / (vpe.size - 1)), rel=1e-12
    )
    assert result.stats["vpe"]["max"] == pytest.approx(vpe[-1], rel=1e-12)
    assert result.stats["vpe"]["p50"] == pytest.approx(0.5 * (vpe[149] + vpe[150]), rel=1e-12)


def test_the_same_seed_gives_the_same_cases_and_another_seed_does_not() -> None:
    sc = loads_scenario(RICH)
    a = mc.run(sc, cases=1000, seed=4, chunk_cases=256)
    b = mc.run(sc, cases=1000, seed=4, chunk_cases=256)
    c = mc.run(sc, cases=1000, seed=5, chunk_cases=256)
    assert a.stats == b.stats
    assert a.stats["vpe"]["mean"] != c.stats["vpe"]["mean"]


def test_threads_do_not_change_the_result() -> None:
    sc = loads_scenario(RICH)
    one = mc.run(sc, cases=5000, seed=8, chunk_cases=512, executor=1, keep_inputs=True)
    three = mc.run(sc, cases=5000, seed=8, chunk_cases=512, executor=mc.LocalExecutor(3), keep_inputs=True)
    assert one.executor == "local" and three.executor == "local, 3 threads"
    assert one.stats == three.stats
    for name in one.deltas:
        np.testing.assert_array_equal(one.deltas[name], three.deltas[name])
    assert mc.default_threads() >= 1


def test_chunk_streams_are_the_spawned_children_of_the_seed() -> None:
    plan = mc.make_plan(loads_scenario(RICH), cases=3000, seed=9, chunk_cases=1000)
    children = np.random.SeedSequence(9).spawn(plan.n_chunks)
    for index in (0, 2):
        deltas, redrawn = mc.sample_chunk(plan, index)
        assert redrawn == 0
        rng = np.random.Generator(np.random.PCG64(children[index]))
        low, high = -20.0, 20.0  # D1 is drawn first
        np.testing.assert_array_equal(deltas["D1"], rng.uniform(low, high, 1000))


def test_a_case_can_be_regenerated_without_keeping_the_inputs() -> None:
    sc = loads_scenario(RICH)
    kept = mc.run(sc, cases=500, seed=2, keep_inputs=True, chunk_cases=128)
    lean = mc.run(sc, cases=500, seed=2, chunk_cases=128)
    assert lean.deltas is None
    assert kept.case(377) == lean.case(377)
    state0, body5, schedule, burn = lean.case(377)
    assert burn is None  # a constant-mass body
    assert state0[0] == sc.initial.rates[0] + kept.deltas["p"][377]
    assert body5[3] == pytest.approx(sc.body.lam + kept.deltas["lambda3"][377], rel=1e-15)


# -- sampling ---------------------------------------------------------------


def test_sampled_inputs_match_the_configured_distributions() -> None:
    sc = loads_scenario(RICH)
    plan = mc.make_plan(sc, cases=200_000, seed=123)
    parts = [mc.sample_chunk(plan, i) for i in range(plan.n_chunks)]
    assert sum(redrawn for _, redrawn in parts) == 0  # far from the triangle boundary
    checked = 0
    for d in plan.dispersions:
        if not d.dispersed:
            assert d.parameter in ("M3", *mc.MOTOR_PARAMETERS)  # RICH has no motor
            continue
        x = np.concatenate([deltas[d.parameter] for deltas, _ in parts])
        n = x.size
        # Standard errors: mean sigma/sqrt(n); std sigma*sqrt((kurtosis - 1)/(4n)),
        # kurtosis 3 (normal) or 1.8 (uniform).  Five standard errors.
        kurtosis = 3.0 if d.kind == "normal" else 1.8
        assert abs(x.mean() - d.mean) < 5.0 * d.std / math.sqrt(n), d.parameter
        assert abs(x.std(ddof=1) - d.std) < 5.0 * d.std * math.sqrt((kurtosis - 1.0) / (4.0 * n)), d.parameter
        if d.kind == "uniform":
            assert d.low <= x.min() and x.max() <= d.high
        checked += 1
    assert checked == 15
    # The configured values reach the Dispersion objects.
    assert plan.dispersion("D2").low == -10.0 and plan.dispersion("D2").high == 5.0
    assert plan.dispersion("M1").low == -1.5 and plan.dispersion("M2").high == 1.5
    assert plan.dispersion("theta").sigma == 0.5


def test_default_sections_apply_when_the_file_omits_them() -> None:
    plan = mc.make_plan(spinaxis.example_scenario("constant-mass"))
    assert plan.cases == 100000 and plan.seed == 1 and plan.profile is None
    sigmas = {d.parameter: d.sigma for d in plan.dispersions}
    assert [sigmas[n] for n in ("D1", "D2", "D3")] == [10.0, 10.0, 16.0]
    assert [sigmas[n] for n in ("M1", "M2", "M3", "f1", "f2", "f3")] == [2.0, 2.0, 0.0, 5.0, 5.0, 50.0]
    assert [sigmas[n] for n in ("p", "q", "r", "psi", "phi", "theta", "lambda3")] == [0.002, 0.002, 0, 0, 0, 0, 0]
    assert plan.dispersed == ("D1", "D2", "D3", "M1", "M2", "f1", "f2", "f3", "p", "q")
    assert list(mc.PARAMETER_UNITS) == list(mc.PARAMETERS)
    assert [mc.PARAMETER_UNITS[n] for n in ("D1", "lambda3", "M2", "f3", "q", "theta")] == [
        "kg m^2",
        "N m s",
        "N m",
        "N",
        "rad/s",
        "rad",
    ]
    assert [mc.PARAMETER_UNITS[n] for n in mc.MOTOR_PARAMETERS] == ["1", "1", "m", "m", "m", "rad", "rad"]
    assert not any(plan.dispersion(n).dispersed for n in mc.MOTOR_PARAMETERS)


NEAR_BOUNDARY = (
    "[body]\ninertia = [10.0, 10.0, 19.0]\nmass = 100.0\n"
    "[dispersions]\ninertia = [1.0, 1.0, 1.0]\ntorque = [0.0, 0.0, 0.0]\nforce = [0.0, 0.0, 0.0]\n"
    "rates = [0.0, 0.0, 0.0]\n"
    "[loads]\ntorque = [0.1, 0.0, 0.0]\nforce = [0.0, 0.0, 100.0]\n"
    "[initial]\nrates = [0.01, 0.0, 3.0]\n[time]\nduration = 5.0\n"
)


def test_non_physical_draws_are_redrawn_and_counted() -> None:
    plan = mc.make_plan(loads_scenario(NEAR_BOUNDARY), cases=40_000, seed=7, chunk_cases=10_000)
    redrawn = 0
    for index in range(plan.n_chunks):
        deltas, count = mc.sample_chunk(plan, index)
        redrawn += count
        D = np.column_stack([plan.body5[k] + deltas[n] for k, n in enumerate(("D1", "D2", "D3"))])
        assert all(triangle_violation(tuple(row)) is None for row in D[:2000])
        assert np.all(D[:, 0] + D[:, 1] >= D[:, 2] * (1 - 1e-12))
        # Recount by replaying the documented algorithm on the chunk stream.
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(7, spawn_key=(index,))))
        x = 1.0 * rng.standard_normal((3, 10_000))
        replay = 0
        while True:
            bad = np.flatnonzero((plan.body5[0] + x[0]) + (plan.body5[1] + x[1]) < (plan.body5[2] + x[2]) * (1 - 1e-12))
            if not bad.size:
                break
            replay += bad.size
            for k in range(3):
                x[k, bad] = rng.standard_normal(bad.size)
        assert count == replay
        np.testing.assert_array_equal(deltas["D3"], x[2])
    # D1 + D2 - D3 ~ N(1, 3): a draw fails with p = Phi(-1/sqrt(3)); redraws per
    # case are geometric with mean p / (1 - p) and variance p / (1 - p)^2.
    p = 0.5 * math.erfc(1.0 / math.sqrt(3.0) / math.sqrt(2.0))
    mean, var = p / (1 - p), p / (1 - p) ** 2
    assert abs(redrawn / plan.cases - mean) < 5.0 * math.sqrt(var / plan.cases)
    result = mc.run(loads_scenario(NEAR_BOUNDARY), cases=40_000, seed=7, chunk_cases=10_000)
    assert result.redrawn == redrawn
    assert result.to_dict()["redrawn"] == redrawn


def test_a_mostly_non_physical_dispersion_is_an_error_naming_the_field() -> None:
    text = "[body]\ninertia = [1.0, 1.0, 1.5]\nmass = 1.0\n[dispersions]\ninertia = {uniform = [-1000.0, 0.0]}\n"
    with pytest.raises(ScenarioError, match="too wide") as info:
        mc.run(loads_scenario(text), cases=100)
    assert info.value.field == "dispersions.inertia"


# -- profiles ------------------------------------------------------------------


def test_profile_torques_are_added_on_their_intervals(profile_path) -> None:
    # RICH: loads (18, -4) N m on [0, 12] s and (0, 3) N m on [12, 25] s, duration 20 s.
    schedule = [(0.0, 12.0, (18.0, -4.0, 0.0, 42.0, 0.0, 12000.0)), (12.0, 25.0, (0.0, 3.0, 0.0, 0.0, 10.0, 6000.0))]
    merged = mc.make_plan(loads_scenario(RICH), profile=profile_path).schedule
    assert merged == (
        (0.0, 2.0, (18.0, -4.0, 0.0, 42.0, 0.0, 12000.0)),
        (2.0, 5.0, (8.0, 0.0, 0.0, 42.0, 0.0, 12000.0)),
        (5.0, 8.5, (24.0, -6.0, 0.0, 42.0, 0.0, 12000.0)),
        (8.5, 12.0, (18.0, -4.0, 0.0, 42.0, 0.0, 12000.0)),
        (12.0, 15.0, (0.0, 3.0, 0.0, 0.0, 10.0, 6000.0)),
        (15.0, 20.0, (1.0, 4.0, 0.0, 0.0, 10.0, 6000.0)),
    )
    assert mc.make_plan(loads_scenario(RICH), profile="").schedule == (schedule[0], (12.0, 20.0, schedule[1][2]))


def test_a_profile_that_nulls_the_disturbance_removes_the_coning_it_causes(tmp_path) -> None:
    text = BODY + "[initial]\nrates = [0.0, 0.0, 6.2832]\n[loads]\ntorque = [18.0, -5.0, 0.0]\n"
    path = tmp_path / "cancel.csv"
    path.write_text("t_start,t_end,M1,M2\n0.0,60.0,-18.0,5.0\n", encoding="utf-8")
    sc = loads_scenario(text + "[dispersions]\ntorque = [0.0, 0.0, 0.0]\nrates = [0.0, 0.0, 0.0]\n")
    without = mc.run(sc, cases=50, seed=1)
    with_profile = mc.run(sc, cases=50, seed=1, profile=path)
    assert without.stats["coning"]["mean"] > 1e-3
    assert with_profile.stats["coning"]["max"] < 1e-15
    assert with_profile.to_dict()["profile"] == str(path)


def test_a_relative_profile_path_is_taken_from_the_scenario_folder(tmp_path) -> None:
    (tmp_path / "p.csv").write_text(PROFILE_CSV, encoding="utf-8")
    sc = loads_scenario(RICH + '[montecarlo]\nprofile = "p.csv"\n')
    plan = mc.make_plan(sc, base_dir=tmp_path)
    assert plan.profile == str(tmp_path / "p.csv")
    assert len(plan.schedule) == 6
    assert len(mc.make_plan(sc, profile="").schedule) == 2


@pytest.mark.parametrize(
    ("text", "where", "reason"),
    [
        pytest.param("t0,t1,M1,M2\n0,1,0,0\n", ":1", "header", id="header"),
        pytest.param("t_start,t_end,M1,M2\n0,1,0\n", ":2", "4 columns", id="columns"),
        pytest.param("t_start,t_end,M1,M2\n0,1,x,0\n", ":2:3", "not a number", id="number"),
        pytest.param("t_start,t_end,M1,M2\n0,1,nan,0\n", ":2:3", "finite", id="nan"),
        pytest.param("t_start,t_end,M1,M2\n2,1,0,0\n", ":2:2", "t_end", id="order"),
        pytest.param("t_start,t_end,M1,M2\n0,5,0,0\n4,6,0,0\n", ":3:1", "overlap", id="overlap"),
        pytest.param("t_start,t_end,M1,M2\n", "", "no data rows", id="empty"),
        pytest.param("t_start,t_end,M1,M2\n0,30,1,0\n", ":2:2", "time.duration", id="beyond"),
    ],
)
def test_bad_profiles_are_errors_naming_the_line(tmp_path, text, where, reason) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InputFileError, match=reason) as info:
        mc.make_plan(loads_scenario(RICH), profile=path)
    assert str(info.value).startswith(f"{path}{where}")


# -- other input errors ---------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"cases": 0}, "montecarlo.cases"),
        ({"seed": -1}, "montecarlo.seed"),
        ({"cases": 2.5}, "montecarlo.cases"),
        ({"verify": -2}, "verify"),
        ({"chunk_cases": 0}, "chunk_cases"),
    ],
)
def test_bad_arguments_name_the_field(kwargs, field) -> None:
    with pytest.raises(ScenarioError) as info:
        mc.run(spinaxis.example_scenario("constant-mass"), **{"cases": 10, **kwargs})
    assert info.value.field == field


@pytest.mark.parametrize("executor", ["tcp://localhost:1", 0, True, 2.5], ids=["address", "zero", "bool", "float"])
def test_a_bad_executor_is_an_error_naming_it(executor) -> None:
    with pytest.raises(ScenarioError) as info:
        mc.run(spinaxis.example_scenario("constant-mass"), cases=10, executor=executor)
    assert info.value.field == "executor"


def test_an_overflowing_unstable_case_is_an_error_not_a_nan() -> None:
    # A spin about the intermediate axis (growth rate about 13 /s), integrated
    # long enough for the exponential growth to overflow.
    text = (
        "[body]\ninertia = [1000.0, 600.0, 800.0]\nmass = 10.0\n[initial]\nrates = [0.1, 0.0, 50.0]\n"
        "[time]\nduration = 1000.0\n[dispersions]\nrates = [0.01, 0.01, 0.0]\n"
    )
    with pytest.raises(ModelError, match="non-finite"):
        mc.run(loads_scenario(text), cases=20)


def test_unstable_cases_are_counted_and_warned() -> None:
    text = (
        "[body]\ninertia = [1000.0, 800.0, 900.0]\nmass = 10.0\n[initial]\nrates = [0.001, 0.0, 1.0]\n"
        "[time]\nduration = 1.0\n"
    )
    with pytest.warns(UnstableSpinWarning, match="20 of 20"):
        result = mc.run(loads_scenario(text), cases=20)
    assert result.unstable == 20


# -- statistics, sensitivity, truth spot-check ---------------------------------


def test_statistics_of_a_known_sample() -> None:
    values = np.arange(1.0, 10001.0)
    stats = mc.statistics(values)
    assert list(stats.to_dict()) == list(mc.STATISTICS)
    assert stats.mean == 5000.5
    assert stats.std == pytest.approx(math.sqrt(10000 * 10001 / 12), rel=1e-12)
    assert stats.p50 == 5000.5
    assert stats.p9973 == pytest.approx(1 + 0.9973 * 9999, rel=1e-12)
    assert stats.max == 10000.0
    assert stats.three_sigma == stats.mean + 3.0 * stats.std
    assert mc.statistics(np.array([2.0])).std == 0.0


def test_sensitivity_finds_the_driving_parameter() -> None:
    # Only the initial rate p and a torque bias are dispersed; vpe grows with
    # the transverse rate, so p must rank first, and a magnitude's dependence
    # on a signed input (here centred on 0) is seen by the first-order index
    # even when the correlation vanishes.
    text = (
        BODY
        + "[loads]\ntorque = [0.0, 0.0, 0.0]\nforce = [42.0, 0.0, 12000.0]\n[initial]\nrates = [0.0, 0.0, 6.2832]\n"
        "[dispersions]\ninertia = [0.0, 0.0, 0.0]\n"
        "torque = [0.5, 0.0, 0.0]\nforce = [0.0, 0.0, 0.0]\nrates = [0.004, 0.0, 0.0]\n"
    )
    result = mc.run(loads_scenario(text), cases=20_000, seed=3, keep_inputs=True)
    ranking = mc.sensitivity(result, "coning")
    assert list(ranking) == ["p", "M1"]
    assert ranking["p"].first_order > 0.9
    assert abs(ranking["p"].correlation) < 0.1
    assert mc.most_sensitive(result, "vpe") == "p"
    with pytest.raises(ModelError, match="keep_inputs"):
        mc.sensitivity(mc.run(loads_scenario(text), cases=10))


def test_verify_agrees_with_the_truth_within_the_small_angle_error() -> None:
    # The default dispersions on the default scenario (docs/theory/seed-model.md: the closed
    # form is exact to first order; the error is second order in the
    # attitude excursion eps, about 2e-3 rad here).
    result = mc.run(spinaxis.example_scenario("constant-mass"), cases=2000, seed=1, verify=4)
    report = result.verify
    assert list(report.cases) == mc.verify_indices(result.plan, 4)
    assert len(report.cases) == 4
    for name in METRIC_NAMES:
        check = report.metric(name)
        assert check.max_abs_difference <= check.expected, name
        assert check.ratio < 1.0, name
        assert check.worst_case in report.cases
    assert report.worst_ratio < 1.0
    eps2 = report.metric("pointing").expected
    assert 1e-6 < eps2 < 1e-4
    # Independently of the estimate: the metrics driven by the rates and the
    # velocity agree to far better than their own size.
    for name in ("coning", "nutation", "drift", "vpe"):
        assert report.metric(name).max_rel_difference < 1e-4, name
