"""Monte Carlo of a burning body (spinaxis.montecarlo with ``[propulsion]``,
docs/theory/burn.md): the per-case burn, the statistics against the cases run one by one
through ``spinaxis.simulate``, the redraws of non-physical motors, the
burning truth spot-check and the spin changed by an axial torque.  Every
random draw is seeded."""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest

import spinaxis
from spinaxis import montecarlo as mc
from spinaxis.errors import ScenarioError, ValidityWarning
from spinaxis.model import Schedule, Segment, State
from spinaxis.montecarlo import motor, runner, sampling
from spinaxis.propulsion import G0
from spinaxis.quantities import METRIC_NAMES
from spinaxis.scenario import DEFAULT_SCENARIO_TOML, Scenario, loads_scenario
from spinaxis.trajectory import terminal_metrics

_INERTIAS = ("D1", "D2", "D3")

#: The default burn with every motor key dispersed (normal and uniform, per
#: key and per component), a rotor and the initial spin and angles too.
BURN = DEFAULT_SCENARIO_TOML + (
    "[dispersions]\n"
    "inertia = [10.0, 10.0, 16.0]\n"
    "rotor_momentum = 2.0\n"
    "rates = [0.002, 0.002, 0.05]\n"
    "angles = [0.001, 0.001, 0.5]\n"
    "isp = 0.01\n"
    "burn_time = {uniform = [-0.03, 0.03]}\n"
    "nozzle_distance = 0.02\n"
    "thrust_offset = [0.0005, 0.0005]\n"
    "thrust_tilt = {uniform = [[-0.002, 0.002], [-0.001, 0.001]]}\n"
)


def _case_scenario(sc: Scenario, delta: dict[str, float]) -> Scenario:
    """One case as a plain Scenario, built independently of spinaxis.montecarlo:
    the documented meaning of each deviation applied to the scenario's
    dataclasses, the burn time through ``Propulsion.with_burn_time``."""
    motor = sc.propulsion
    shift = [delta.get(n, 0.0) for n in _INERTIAS]
    if motor is not None:
        motor = replace(
            motor,
            isp=motor.isp * (1.0 + delta.get("isp", 0.0)),
            inertia_burnout=tuple(d + x for d, x in zip(motor.inertia_burnout, shift)),
            nozzle_distance=tuple(le + delta.get("le", 0.0) for le in motor.nozzle_distance),
            thrust_offset=(
                motor.thrust_offset[0] + delta.get("dx", 0.0),
                motor.thrust_offset[1] + delta.get("dy", 0.0),
            ),
            thrust_tilt=(motor.thrust_tilt[0] + delta.get("ax", 0.0), motor.thrust_tilt[1] + delta.get("ay", 0.0)),
        ).with_burn_time(delta.get("burn_time", 0.0))
    ini = sc.initial
    bias = [delta.get(n, 0.0) for n in ("M1", "M2", "M3", "f1", "f2", "f3")]
    loads = Schedule(
        Segment(
            seg.t_start,
            seg.t_end,
            replace(
                seg.loads,
                torque=tuple(x + b for x, b in zip(seg.loads.torque, bias[:3])),
                force=tuple(x + b for x, b in zip(seg.loads.force, bias[3:])),
            ),
        )
        for seg in sc.schedule()
    )
    return replace(
        sc,
        body=replace(
            sc.body,
            inertia=tuple(d + x for d, x in zip(sc.body.inertia, shift)),
            rotor_momentum=sc.body.rotor_momentum + delta.get("lambda3", 0.0),
        ),
        loads=loads,
        propulsion=motor,
        initial=State(
            tuple(x + delta.get(n, 0.0) for x, n in zip(ini.rates, ("p", "q", "r"))),
            tuple(x + delta.get(n, 0.0) for x, n in zip(ini.angles, ("psi", "phi", "theta"))),
            ini.velocity,
            ini.position,
        ),
    )


def _simulated_metrics(case: Scenario) -> dict[str, float]:
    """Terminal metrics of one case by simulate(model="analytic"), the nutation
    with the inertias the burn has at t = duration (Burn.at).

    simulate's validity estimate flags some of these cases (3 to 19 % of the
    attitude's motion), where the burning truth puts the closed form within
    0.1 % of it; the comparison here is closed form against closed form, so
    the warning is silenced."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValidityWarning)
        traj = spinaxis.simulate(case, model="analytic", t=[0.0, case.duration])
    burn = case.burn()
    if burn is None:
        return terminal_metrics(traj, case.body)
    now = burn.at(case.duration)
    return terminal_metrics(traj, (*now.inertia, case.body.lam, float(now.mass)))


def _reference(sc: Scenario, result) -> dict[str, np.ndarray]:
    reference = {name: np.empty(result.cases) for name in METRIC_NAMES}
    for k in range(result.cases):
        metrics = _simulated_metrics(_case_scenario(sc, {n: float(v[k]) for n, v in result.deltas.items()}))
        for name in METRIC_NAMES:
            reference[name][k] = metrics[name]
    return reference


# -- the per-case burn -----------------------------------------------------------


def test_the_per_case_burn_equals_the_motor_of_each_case_built_by_hand() -> None:
    sc = loads_scenario(BURN)
    plan = mc.make_plan(sc, cases=64, seed=5)
    deltas, _ = mc.sample_chunk(plan, 0)
    burn = mc.case_inputs(plan, deltas).burn
    assert burn.times.shape == burn.thrust.shape == (3, 64)  # (rows, cases): the burn time is dispersed
    times = np.linspace(0.0, 62.0, 32)
    many = [burn.at(t) for t in times]  # a per-case table takes one instant at a time
    for k in (0, 17, 63):
        delta = {name: float(values[k]) for name, values in deltas.items()}
        hand = _case_scenario(sc, delta).burn()
        # Field by field; the propellant of the stretched table differs by
        # round-off only (the impulse is the same): 1e-14 relative.
        np.testing.assert_array_equal(burn.times[:, k], hand.times)
        np.testing.assert_array_equal(burn.thrust[:, k], hand.thrust)
        for name in ("isp", "propellant", "le0", "le_bo"):
            assert getattr(burn, name)[k] == pytest.approx(getattr(hand, name), rel=1e-14), name
        for name in ("inertia0", "inertia_bo", "offset", "tilt"):
            np.testing.assert_allclose([v[k] for v in getattr(burn, name)], getattr(hand, name), rtol=1e-15)
        assert burn.mass0 == hand.mass0 and burn.re2 == hand.re2
        # The burn it describes, at 32 instants through ignition, tail-off and coast.
        expected = hand.at(times)
        for name in ("thrust", "mass_flow", "mass", "nozzle"):
            got = [getattr(state, name)[k] for state in many]
            np.testing.assert_allclose(got, getattr(expected, name), rtol=1e-13, atol=1e-9, err_msg=name)
        for name in ("inertia", "force", "torque", "drag"):
            for j, want in enumerate(getattr(expected, name)):
                got = [getattr(state, name)[j][k] for state in many]
                np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-9, err_msg=name)
        # One case alone gives the same burn (scalar fields, a 1-D table).
        alone = sampling.case_scalars(plan, k).burn
        np.testing.assert_array_equal(alone.times, burn.times[:, k])
        assert alone.isp == burn.isp[k]
    # The rocket equation of one case: propellant = impulse / (g0 isp).
    k = 5
    assert burn.propellant[k] == pytest.approx(
        np.trapezoid(burn.thrust[:, k], burn.times[:, k]) / (G0 * burn.isp[k]), rel=1e-13
    )


def test_a_burn_time_alone_keeps_one_table_per_case_and_the_impulse() -> None:
    text = DEFAULT_SCENARIO_TOML + (
        "[dispersions]\nburn_time = 0.02\nisp = 0.0\nnozzle_distance = 0.0\nthrust_offset = [0.0, 0.0]\n"
        "thrust_tilt = [0.0, 0.0]\n"
    )
    plan = mc.make_plan(loads_scenario(text), cases=200)
    deltas, _ = mc.sample_chunk(plan, 0)
    burn = mc.case_inputs(plan, deltas).burn
    impulse = np.trapezoid(burn.thrust, burn.times, axis=0)
    np.testing.assert_allclose(impulse, plan.motor.total_impulse(), rtol=1e-14)
    np.testing.assert_allclose(burn.times[-1], 60.0 * (1.0 + deltas["burn_time"]), rtol=1e-15)
    # Nothing else of the motor moves.
    assert burn.isp == plan.motor.isp and burn.offset == tuple(plan.motor.thrust_offset)


# -- the statistics against the cases one by one --------------------------------


def test_burning_statistics_equal_the_case_by_case_simulate_reference(monkeypatch) -> None:
    # Chunks of 16 cases in sub-chunks of 7: several streams, partial chunks
    # and partial sub-chunks.
    monkeypatch.setattr(runner, "SUB_CASES", 7)
    sc = loads_scenario(BURN)
    result = mc.run(sc, cases=40, seed=3, keep_inputs=True, chunk_cases=16, executor=1)
    assert result.plan.n_chunks == 3
    assert set(result.deltas) == {*_INERTIAS, "lambda3", "p", "q", "r", "psi", "phi", "theta", *mc.MOTOR_PARAMETERS}
    reference = _reference(sc, result)
    # The study's predictor settings (5 nodes, 2 adiabatic terms) against
    # simulate's (up to 10 nodes, 3 terms): measured 2.7e-5 of each case's
    # value at most.
    for name in METRIC_NAMES:
        np.testing.assert_allclose(result.metrics[name], reference[name], rtol=1e-4, atol=0, err_msg=name)
        expected = mc.statistics(reference[name]).to_dict()
        for stat, value in result.stats[name].items():
            assert value == pytest.approx(expected[stat], rel=1e-4, abs=0), (name, stat)
    # The burn is really there: about g0 isp ln(m0 / m) of axial velocity
    # carries the thrust's tilt into a drift of order |tilt| x dv3.
    assert 0.3 < result.metric("drift").mean < 5.0  # m/s


def test_a_spin_changed_by_an_axial_torque_is_modelled(monkeypatch) -> None:
    # No motor: an axial torque (nominal and dispersed) spins the body up;
    # the closed form follows it (the burn predictor without a burn).
    monkeypatch.setattr(runner, "SUB_CASES", 9)
    text = (
        "[body]\ninertia = [1000.0, 1000.0, 1600.0]\nmass = 1200.0\n"
        "[loads]\ntorque = [18.0, 0.0, 40.0]\nforce = [42.0, 0.0, 12000.0]\n"
        "[time]\nduration = 60.0\nsteps = 2\n"
        "[dispersions]\ntorque = [2.0, 2.0, 5.0]\n"
    )
    sc = loads_scenario(text)
    result = mc.run(sc, cases=30, seed=4, keep_inputs=True, chunk_cases=16)
    assert result.plan.changing and "M3" in result.plan.dispersed
    reference = _reference(sc, result)
    for name in METRIC_NAMES:
        np.testing.assert_allclose(result.metrics[name], reference[name], rtol=1e-4, atol=0, err_msg=name)
    # The spin rose by M3 t / D3 = 1.5 rad/s: the nutation angle at the end
    # is that of the faster spin (about 0.8 of the constant-spin one).
    constant = mc.run(loads_scenario(text.replace("40.0]", "0.0]").replace("5.0]", "0.0]")), cases=30, seed=4)
    assert result.metric("nutation").mean < 0.95 * constant.metric("nutation").mean


# -- the truth spot-check --------------------------------------------------------


def test_the_burning_spot_check_agrees_within_its_expected_error() -> None:
    # The default scenario (a burn) with the default dispersions: the
    # burning truth (docs/theory/burn.md) against the closed form.  The expected error
    # is the small-angle eps^2 plus the predictor's truncation (1e-4 of the
    # rates' motion, 7e-4 of the attitude's).
    result = mc.run(spinaxis.default_scenario(), cases=2000, seed=2, verify=2, executor=1)
    report = result.verify
    assert len(report.cases) == 2 and report.worst_ratio < 1.0
    for name in METRIC_NAMES:
        check = report.metric(name)
        assert check.max_abs_difference <= check.expected, name
    eps2 = max(report.metric("pointing").expected, 1e-12)
    assert 1e-6 < eps2 < 1e-3
    # Independently of the estimate (measured on 20 cases: coning and
    # nutation within 9e-4, drift and vpe within 2e-5 of the truth).
    for name, bound in (("coning", 2e-3), ("nutation", 2e-3), ("drift", 1e-4), ("vpe", 1e-4)):
        assert report.metric(name).max_rel_difference < bound, name
    # The truth and the study measure the nutation with the burnt-out body.
    case = mc.truth_case(result.plan, report.cases[0])
    assert case.accuracy == motor.PREDICTOR_ACCURACY


# -- settings and non-physical draws ------------------------------------------------


def test_the_defaults_follow_the_kind_of_scenario() -> None:
    burning = mc.make_plan(spinaxis.default_scenario())
    assert burning.motor is not None and burning.changing
    assert burning.dispersed == ("D1", "D2", "D3", "p", "q", "isp", "burn_time", "le", "dx", "dy", "ax", "ay")
    sigmas = {d.parameter: d.sigma for d in burning.dispersions}
    assert [sigmas[n] for n in mc.MOTOR_PARAMETERS] == [0.003, 0.01, 0.01, 0.0005, 0.0005, 0.001, 0.001]
    assert burning.nominal("dy") == 0.0015 and burning.nominal("ax") == 0.0035
    assert burning.nominal("isp") is None and burning.nominal("le") is None
    # An explicit zero bias is fine with a motor; the constant-mass example
    # keeps its biases and the constant-mass closed form.
    zero = loads_scenario(DEFAULT_SCENARIO_TOML + "[dispersions]\ntorque = [0.0, 0.0, 0.0]\nisp = 0.0\n")
    assert "isp" not in mc.make_plan(zero).dispersed
    seed = mc.make_plan(spinaxis.example_scenario("constant-mass"))
    assert seed.motor is None and not seed.changing and "M1" in seed.dispersed
    assert loads_scenario(DEFAULT_SCENARIO_TOML + "[dispersions]\nisp = 0.01\n").raw["dispersions"]["isp"] == 0.01
    assert "torque" not in loads_scenario(DEFAULT_SCENARIO_TOML + "[dispersions]\n").raw["dispersions"]


@pytest.mark.parametrize(
    ("extra", "burning", "field", "reason"),
    [
        pytest.param("torque = [1.0, 1.0, 0.0]\n", True, "dispersions.torque", "thrust_offset", id="torque"),
        pytest.param("force = {uniform = [-1.0, 1.0]}\n", True, "dispersions.force", "[propulsion]", id="force"),
        pytest.param("isp = 0.01\n", False, "dispersions.isp", "needs [propulsion]", id="isp-no-motor"),
        pytest.param("thrust_tilt = [0.0, 1e-3]\n", False, "dispersions.thrust_tilt", "needs [propulsion]", id="tilt"),
    ],
)
def test_a_key_for_the_other_kind_of_scenario_is_an_error_naming_it(extra, burning, field, reason) -> None:
    base = DEFAULT_SCENARIO_TOML if burning else spinaxis.scenario.CONSTANT_MASS_TOML
    with pytest.raises(ScenarioError) as info:
        mc.make_plan(loads_scenario(base + "[dispersions]\n" + extra))
    assert info.value.field == field and reason in info.value.reason


def _burnout_mass(e: np.ndarray) -> np.ndarray:
    """Mass left after the default burn (702 kN s) at isp 290 s (1 + e), kg."""
    with np.errstate(divide="ignore"):
        return 1200.0 - 702000.0 / (G0 * 290.0 * (1.0 + e))


def _replay(seed: int, index: int, n: int, low: float, high: float, bad) -> tuple[np.ndarray, int]:
    """The documented redraw rounds of one uniform parameter drawn alone."""
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(index,))))
    x = rng.uniform(low, high, n)
    count = 0
    while True:
        wrong = np.flatnonzero(bad(x))
        if not wrong.size:
            return x, count
        count += wrong.size
        x[wrong] = rng.uniform(low, high, wrong.size)


@pytest.mark.parametrize(
    ("key", "name", "low", "high", "bad"),
    [
        # 1 + e <= 0: a quarter of the draws.
        pytest.param("burn_time", "burn_time", -1.5, 0.5, lambda e: ~(1.0 + e > 0.0), id="burn-time"),
        # le_bo = 1.1 m + d <= 0: a fifth.
        pytest.param("nozzle_distance", "le", -1.5, 0.5, lambda d: ~(1.1 + d > 0.0), id="nozzle"),
        # isp (1 + e) <= 0, or the 702 kN s impulse burning the whole 1200 kg body.
        pytest.param("isp", "isp", -1.2, 0.0, lambda e: ~(1.0 + e > 0.0) | ~(_burnout_mass(e) > 0.0), id="isp"),
    ],
)
def test_non_physical_motors_are_redrawn_and_counted(key, name, low, high, bad) -> None:
    text = DEFAULT_SCENARIO_TOML + (
        "[dispersions]\ninertia = [0.0, 0.0, 0.0]\nrates = [0.0, 0.0, 0.0]\nisp = 0.0\nburn_time = 0.0\n"
        "nozzle_distance = 0.0\nthrust_offset = [0.0, 0.0]\nthrust_tilt = [0.0, 0.0]\n"
    ).replace(f"{key} = 0.0\n", f"{key} = {{uniform = [{low}, {high}]}}\n")
    plan = mc.make_plan(loads_scenario(text), cases=4000, seed=7, chunk_cases=2000)
    assert plan.dispersed == (name,)
    total = 0
    for index in range(plan.n_chunks):
        deltas, count = mc.sample_chunk(plan, index)
        x, replay = _replay(7, index, 2000, low, high, bad)
        np.testing.assert_array_equal(deltas[name], x)
        assert count == replay
        total += count
    p = float(np.mean(bad(np.linspace(low, high, 200_001))))  # probability of a bad draw
    mean, var = p / (1 - p), p / (1 - p) ** 2  # geometric redraws per case
    assert abs(total / plan.cases - mean) < 5.0 * math.sqrt(var / plan.cases)


def test_an_inertia_broken_only_at_burnout_is_redrawn() -> None:
    # D3 + d3 <= D1 + D2 holds at ignition up to d3 = 400 kg m^2 and at
    # burnout (850, 850, 1400) only up to 300: the study keeps d3 <= 300.
    text = DEFAULT_SCENARIO_TOML + "[dispersions]\ninertia = {uniform = [[0.0, 0.0], [0.0, 0.0], [0.0, 500.0]]}\n"
    plan = mc.make_plan(loads_scenario(text), cases=5000, seed=3)
    deltas, redrawn = mc.sample_chunk(plan, 0)
    assert deltas["D3"].max() <= 300.0 * (1 + 1e-12) < 400.0
    assert redrawn > 0.5 * 5000  # P(bad) = 0.4: 2/3 redraws per case on average
    # Without a motor only the ignition inertias count.
    body = "[body]\ninertia = [1000.0, 1000.0, 1600.0]\nmass = 1200.0\n"
    constant = mc.make_plan(loads_scenario(body + text[text.index("[dispersions]") :]), cases=5000, seed=3)
    assert mc.sample_chunk(constant, 0)[0]["D3"].max() > 300.0


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        pytest.param("isp = {uniform = [-1000.0, 0.0]}\n", "dispersions.isp", id="isp"),
        pytest.param("burn_time = {uniform = [-1000.0, 0.0]}\n", "dispersions.burn_time", id="burn-time"),
        pytest.param("nozzle_distance = {uniform = [-1000.0, 0.0]}\n", "dispersions.nozzle_distance", id="nozzle"),
    ],
)
def test_a_mostly_non_physical_motor_is_an_error_naming_the_field(extra, field) -> None:
    with pytest.raises(ScenarioError, match="too wide") as info:
        mc.run(loads_scenario(DEFAULT_SCENARIO_TOML + "[dispersions]\n" + extra), cases=100)
    assert info.value.field == field
