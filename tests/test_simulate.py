"""simulate(): dispatch, argument checks and the instability flag."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from spinaxis import ModelError, ScenarioError, example_scenario, simulate
from spinaxis.errors import UnstableSpinWarning
from spinaxis.scenario import loads_scenario
from spinaxis.simulate import CHUNK, validity_grid

SHORT = "[time]\nduration = 2.0\nsteps = 21\n"


def test_unknown_model_names_the_argument() -> None:
    with pytest.raises(ModelError, match="model") as info:
        simulate(example_scenario("constant-mass"), model="exact")
    assert "analytic" in str(info.value)


def test_unknown_option_is_refused_before_any_kernel_runs() -> None:
    with pytest.raises(ModelError, match="rtol"):
        simulate(example_scenario("constant-mass"), model="analytic", rtol=1e-9)


@pytest.mark.parametrize(
    "t", [np.array([0.0, 2.0, 1.0]), np.array([-1.0, 0.0]), np.array([0.0, 61.0]), np.zeros((2, 2))]
)
def test_bad_time_grid_is_a_scenario_error(t: np.ndarray) -> None:
    with pytest.raises(ScenarioError) as info:
        simulate(example_scenario("constant-mass"), model="analytic", t=t)
    assert info.value.field == "t"


def test_models_agree_on_the_scenario_grid() -> None:
    scenario = loads_scenario("[body]\ninertia = [1000.0, 1000.0, 1600.0]\nmass = 1200.0\n" + SHORT)
    closed = simulate(scenario, model="analytic")
    lti = simulate(scenario, model="linear")
    for traj, name in ((closed, "analytic"), (lti, "linear")):
        assert traj.model == name and traj.body == scenario.body and not traj.unstable
        np.testing.assert_array_equal(traj.t, scenario.time_grid())
    np.testing.assert_allclose(closed.states, lti.states, rtol=1e-8, atol=1e-10)


def test_custom_time_grid_is_used() -> None:
    t = np.array([0.0, 0.5, 30.0, 60.0])
    traj = simulate(example_scenario("constant-mass"), model="analytic", t=t)
    np.testing.assert_array_equal(traj.t, t)
    assert traj.states.shape == (4, 12)


def test_intermediate_axis_spin_is_flagged_once() -> None:
    # D2 < D3 < D1 with lam = 0: spin about the intermediate axis, a1 a2 < 0.
    scenario = loads_scenario(
        "[body]\ninertia = [1200.0, 800.0, 1000.0]\nmass = 1200.0\n"
        "[loads]\ntorque = [0.0, 0.0, 0.0]\nforce = [0.0, 0.0, 0.0]\n"
        "[initial]\nrates = [1e-6, 0.0, 0.5]\n" + SHORT
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        traj = simulate(scenario, model="analytic")
    unstable = [w for w in caught if issubclass(w.category, UnstableSpinWarning)]
    assert len(unstable) == 1
    assert traj.unstable
    assert np.all(np.isfinite(traj.states))


def test_numeric_model_is_not_flagged() -> None:
    scenario = loads_scenario(
        "[body]\ninertia = [1200.0, 800.0, 1000.0]\nmass = 1200.0\n[initial]\nrates = [1e-6, 0.0, 0.5]\n" + SHORT
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnstableSpinWarning)
        traj = simulate(scenario, model="numeric")
    assert not traj.unstable and traj.model == "numeric"


@pytest.mark.parametrize("duration", [61e-320, 1e-300, 1e-10])
def test_a_duration_too_short_to_mean_anything_is_refused_naming_the_field(duration: float) -> None:
    # 61e-320 s is a subnormal float: the sample spacing of its grid was 6e-320 s and the validity
    # estimate overflowed converting its samples per nutation period to an integer.
    text = "[body]\ninertia = [10.0, 10.0, 16.0]\nmass = 100.0\n" + f"[time]\nduration = {duration!r}\nsteps = 11\n"
    with pytest.raises(ScenarioError, match="ends at the instant it starts") as info:
        loads_scenario(text)
    assert info.value.field == "time.duration"
    with pytest.raises(ScenarioError, match="ends at the instant it starts") as info:
        dataclasses.replace(example_scenario("constant-mass"), duration=duration)
    assert info.value.field == "time.duration"


@pytest.mark.parametrize("spin", [0.0, 1e-310, 1e-12, 1e3])
@pytest.mark.parametrize("model", ["analytic", "linear"])
def test_a_run_just_over_the_time_resolution_holds_at_any_spin(model: str, spin: float) -> None:
    base = example_scenario("constant-mass")
    initial = dataclasses.replace(base.initial, rates=(*base.initial.rates[:2], spin))
    scenario = dataclasses.replace(base, duration=2e-9, steps=11, initial=initial)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnstableSpinWarning)
        traj = simulate(scenario, model=model)
    assert np.all(np.isfinite(traj.states))
    assert np.isfinite(traj.validity.worst) and not traj.validity.flagged


@pytest.mark.parametrize("momentum", [1.5, 1e15])
def test_a_body_whose_frequencies_overflow_is_refused_as_a_model_error(momentum: float) -> None:
    # D1 = 1e-300 kg m^2: the nutation frequency (D3 - D1) r / D1 + lam / D1 is huge or infinite; the
    # squarings of the robust divided difference and the validity grid's sample count, converted to
    # integers from infinity, raised OverflowError.
    base = example_scenario("constant-mass")
    body = dataclasses.replace(base.body, inertia=(1e-300, 1e-300, 1.6e-300), rotor_momentum=momentum)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ModelError, match="overflowed"):
            simulate(dataclasses.replace(base, body=body, duration=10.0, steps=11), model="analytic")


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")  # inf * inf in the nutation frequency
def test_the_validity_grid_of_an_infinite_nutation_frequency_is_the_longest_allowed() -> None:
    # lam / D1 = 1e15 / 1e-300 overflows: the samples wanted are infinite, capped at the limit.
    base = example_scenario("constant-mass")
    body = dataclasses.replace(base.body, inertia=(1e-300, 1e-300, 1.6e-300), rotor_momentum=1e15)
    scenario = dataclasses.replace(base, body=body, duration=10.0, steps=200_000)
    assert validity_grid(scenario, limit=5000).size == 5000
    # The grid is the estimate's own: the samples the scenario asks for do not change it.
    assert validity_grid(dataclasses.replace(scenario, steps=11)).size == CHUNK


# -- the validity estimate on its own bounded grid ------------------------------------------------

#: Largest relative difference between the estimate on the validity grid and
#: on a grid 8x finer (measured: 1.4 % at 16 samples per period of |r| + |Omega|).
GRID_AGREEMENT = 0.05


def _random_scenario(rng: np.random.Generator, burning: bool) -> str:
    """A seeded scenario in TOML: a random constant-mass body and loads, or a random burn."""
    if burning:
        d1 = 1000.0
        d3 = rng.uniform(1300.0, 1800.0)
        inertia, lam, spin = (d1, d1, d3), 0.0, rng.uniform(2.0, 8.0)
        end = rng.uniform(10.0, 60.0)
        level = rng.uniform(3000.0, 20000.0)
        knots = np.sort(rng.uniform(0.1, 0.9, 2)) * end
        thrust = [[0.0, level], [knots[0], level * rng.uniform(0.8, 1.2)], [knots[1], level], [end, 0.0]]
        duration = end + rng.uniform(0.0, 10.0)
        torque, force = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        rates = [*(rng.uniform(-0.02, 0.02, 2)), spin]
        angles = [0.0, 0.0, 0.0]
        burnout = [0.85 * d1, 0.85 * d1, 0.88 * d3]
        motor = (
            f"[propulsion]\nthrust = {[[float(a), float(b)] for a, b in thrust]}\nisp = 285.0\n"
            f"inertia_burnout = {burnout}\nnozzle_distance = [1.2, 1.1]\nexit_radius2 = 0.05\n"
            f"thrust_offset = [0.0, {rng.uniform(0.0, 0.003)}]\nthrust_tilt = [{rng.uniform(0.0, 0.005)}, 0.0]\n"
        )
    else:
        d1 = 1000.0
        inertia = (
            d1,
            d1 * (1 + rng.uniform(-0.05, 0.05)),
            d1 * rng.choice([rng.uniform(0.3, 0.9), rng.uniform(1.1, 1.8)]),
        )
        lam = float(rng.choice([0.0, rng.uniform(-200, 200)]))
        spin = 10 ** rng.uniform(-0.5, 1.0) * rng.choice([1, -1])
        amplitude, angle = 10 ** rng.uniform(-3.5, -1.0) * abs(spin), rng.uniform(0, 2 * np.pi)
        rates = [amplitude * np.cos(angle), amplitude * np.sin(angle), spin]
        angles = [*(10 ** rng.uniform(-4, -1.2) * rng.standard_normal(2) / 1.4), 0.0]
        torque = [*(10 ** rng.uniform(-2, 1.2) * rng.standard_normal(2)), 0.0]
        force = [*(50 * rng.standard_normal(2)), rng.uniform(0, 12000)]
        duration, motor = rng.uniform(20, 80), ""
    return (
        f"[body]\ninertia = {[float(d) for d in inertia]}\nrotor_momentum = {lam}\nmass = 1200.0\n"
        f"[loads]\ntorque = {[float(v) for v in torque]}\nforce = {[float(v) for v in force]}\n"
        f"[initial]\nrates = {[float(v) for v in rates]}\nangles = {[float(v) for v in angles]}\n"
        f"[time]\nduration = {duration}\nsteps = 2001\n" + motor
    )


def _cases():
    rng = np.random.default_rng(20261222)
    return [loads_scenario(_random_scenario(rng, burning)) for burning in [False] * 8 + [True] * 4]


def _fine_estimate(scenario):
    """The estimate on a grid 8x finer than the validity grid: the closed form and the estimate called directly."""
    from spinaxis import analytic, validity

    t = np.linspace(0.0, scenario.duration, 8 * validity_grid(scenario).size)
    body5, schedule, burn = scenario.body.as_tuple(), scenario.schedule().kernel(), scenario.burn()
    report: dict = {}
    closed = analytic.propagate_schedule(scenario.initial.as_tuple(), body5, schedule, t, burn=burn, report=report)
    return validity.of_run(t, closed, body5, schedule, burn=burn, truncation=report["truncation"])


def test_the_estimate_on_its_bounded_grid_agrees_with_a_fine_grid() -> None:
    from spinaxis import validity

    for scenario in _cases():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            bounded = simulate(scenario, model="analytic").validity
            denser = simulate(scenario, model="analytic", t=np.linspace(0.0, scenario.duration, 50_001)).validity
        fine = _fine_estimate(scenario)
        for name in validity.QUANTITIES:
            reference = float(getattr(fine, name))
            for got in (float(getattr(bounded, name)), float(getattr(denser, name))):
                if reference < 1.0:  # inside the first-order domain: the same number
                    assert got == pytest.approx(reference, rel=GRID_AGREEMENT, abs=1e-12), (name, got, reference)
                else:  # far outside: both flag it
                    assert got > validity.THRESHOLD, (name, got, reference)


def test_the_estimate_on_its_bounded_grid_bounds_the_truth_model_error() -> None:
    from spinaxis import validity

    flagged = 0
    for scenario in _cases():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            closed = simulate(scenario, model="analytic")
        reference = simulate(scenario, model="numeric", rtol=1e-10, atol=1e-12).states
        states = closed.states
        for name, k in zip(validity.QUANTITIES, (0, 3, 6)):
            truth = reference[:, k] + 1j * reference[:, k + 1]
            measured = np.max(np.abs(states[:, k] + 1j * states[:, k + 1] - truth)) / np.max(np.abs(truth - truth[0]))
            if name == "velocity":
                axial = np.max(np.abs(states[:, 8] - reference[:, 8])) / np.ptp(reference[:, 8])
                measured = max(measured, axial)
            # With a burn the estimate includes the adiabatic series' truncation: an axisymmetric burn
            # drops no small-angle term of the rates, and their error is that truncation.
            estimate = float(getattr(closed.validity, name))
            assert measured <= estimate + 1e-9, (name, measured, estimate)
            if measured > validity.THRESHOLD:
                assert name in closed.validity.quantities()
                flagged += 1
    assert flagged >= 1  # the draw reaches outside the domain too


def test_the_estimate_takes_a_bounded_number_of_samples_from_a_long_grid(monkeypatch) -> None:
    from spinaxis import validity

    scenario = example_scenario("constant-mass")
    taken = []
    original = validity.of_run

    def spy(t, *args, **kwargs):
        taken.append(np.size(t))
        return original(t, *args, **kwargs)

    monkeypatch.setattr(validity, "of_run", spy)
    long = simulate(scenario, model="analytic", t=np.linspace(0.0, scenario.duration, 400_001))
    short = simulate(scenario, model="analytic", t=np.linspace(0.0, scenario.duration, 201))
    grid = validity_grid(scenario).size
    # |r| + |Omega| = 1.6 x 6.2832 rad/s over 60 s: 96 periods of 16 samples.
    assert grid == 1538
    assert grid <= taken[0] < 2 * grid and taken[1] == grid
    for name in validity.QUANTITIES:
        assert getattr(long.validity, name) == pytest.approx(getattr(short.validity, name), rel=GRID_AGREEMENT)
