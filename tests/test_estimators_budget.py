"""The model-error budget: the inertia's uncertainty as consider parameters.

The sensitivity ``S`` is checked against Euler's equations written out here
with perturbed inertias (docs/theory/seed-model.md, "The governing
equations: the truth model"); the sensitivity of the state that the consider
covariance carries against the truth model's own, by finite differences; and
the filter with the budget against seeded truths whose inertias are drawn
from it: its NIS averages to 1 over the draws and its NEES lies in its
chi-square bounds, where the NEES of the same filter without the budget
does not.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

from spinaxis import truth
from spinaxis.errors import ModelError
from spinaxis.estimators import EstimationProblem, InertiaConsider, KalmanEstimator, disperse, monte_carlo
from spinaxis.scenario import CONSTANT_MASS_TOML, loads_scenario

SHORT = CONSTANT_MASS_TOML.replace("duration = 60.0 ", "duration = 10.0 ")
#: 1 % on each inertia over 10 s of free nutation: the NIS of these runs is
#: consistent (1.002 +- 0.004 over 200 runs of seed 1, with the control variates of
#: the consistency test below), the NEES 13 % high (6.76 +- 0.24 of 6, in the torque
#: states); at 3 % the mean NEES grows to 8.3 (the nutation's phase error, second
#: order, is no longer small).
SIGMA = 0.01
BUDGET = SHORT + f"[estimator]\ninertia_uncertainty = {SIGMA}\n"
RUNS = 40
#: Runs of the filter without the budget: the smallest mean NEES of the 40 runs of
#: the seed is 448, thirty times the bound it must exceed.
RUNS_WITHOUT = 8
SEED = 20260501


def _euler_rates(inertia, lam, state, torque):
    """``p', q'`` of Euler's equations (docs/theory/seed-model.md) for the inertias given."""
    d1, d2, d3 = inertia
    p, q, r = state
    m1, m2 = torque
    return np.array([(m1 - ((d3 - d2) * r + lam) * q) / d1, (m2 + ((d3 - d1) * r + lam) * p) / d2])


@pytest.mark.parametrize("lam", [0.0, 300.0])
def test_the_sensitivity_is_the_first_order_error_torque(lam) -> None:
    text = BUDGET.replace("rotor_momentum = 0.0 ", f"rotor_momentum = {lam} ")
    problem = EstimationProblem.from_scenario(loads_scenario(text))
    budget = InertiaConsider(problem)
    rng = np.random.default_rng(4)
    d = np.array(problem.body5[:3])
    r = problem.r0
    for _ in range(5):
        x = np.zeros(problem.n)
        x[:2] = 0.02 * rng.standard_normal(2)
        x[4:6] = 30.0 * rng.standard_normal(2)  # M1, M2
        control = 40.0 * rng.standard_normal(2)
        s = budget.sensitivity(x, 1.0, control)
        torque = x[4:6] + control
        nominal = _euler_rates(d, lam, (x[0], x[1], r), torque)
        for j in range(3):
            delta = np.zeros(3)
            delta[j] = 1e-7
            perturbed = _euler_rates(d * (1 + delta), lam, (x[0], x[1], r), torque)
            # The plant's rates read in the model's equations: D (p'_true - p'_model) is the error torque.
            w = d[:2] * (perturbed - nominal)
            np.testing.assert_allclose(s[:, j] * 1e-7, w, rtol=1e-5, atol=1e-12 * np.abs(s).max())


def test_the_torque_response_is_the_transition_of_a_held_torque() -> None:
    problem = EstimationProblem.from_scenario(loads_scenario(BUDGET))
    budget = InertiaConsider(problem)
    kf = KalmanEstimator(loads_scenario(BUDGET))
    f, _c, _q = kf.model.step(0.0, 0.3)
    g = budget.torque_response(0.0, 0.3)
    torque = [problem.names.index("M1"), problem.names.index("M2")]
    np.testing.assert_array_equal(g[:4], f[:4][:, torque])
    assert not g[4:].any()  # the torques themselves do not move


def test_the_cross_covariance_starts_at_zero_and_the_prior_is_kept() -> None:
    kf = KalmanEstimator(loads_scenario(BUDGET))
    assert kf.budget is not None and not kf.budget.cross.any()
    np.testing.assert_array_equal(kf.budget.pcc, 0.01**2 * np.eye(3))
    kf.predict(0.02)
    assert kf.budget.cross.any()
    kf.reset()
    assert not kf.budget.cross.any()
    assert KalmanEstimator(loads_scenario(SHORT)).budget is None


def test_a_known_control_enters_the_prediction_through_the_torque_columns() -> None:
    scenario = loads_scenario(SHORT)
    a, b = KalmanEstimator(scenario), KalmanEstimator(scenario)
    f = a.predict(0.2, control=[10.0, -5.0])
    b.predict(0.2)
    torque = [a.names.index("M1"), a.names.index("M2")]
    moved = f[:, torque] @ np.array([10.0, -5.0])
    moved[torque] = 0.0
    np.testing.assert_allclose(a.filter.x[:, 0], b.filter.x[:, 0] + moved, rtol=1e-13, atol=1e-15)
    with pytest.raises(ModelError, match="control"):
        KalmanEstimator(scenario, torque_sigma=0.0).predict(0.2, control=[1.0, 0.0])


def _nis_per_dof_of_each_run(result) -> np.ndarray:
    """Each run's NIS over its degrees of freedom, shape (R,): 1 on average for a consistent filter."""
    fused = result.nis_dof > 0
    return np.nansum(result.nis[:, fused], axis=1) / result.nis_dof[fused].sum()


def _drawn_inertia_errors(scenario, runs: int, seed: int) -> np.ndarray:
    """The relative inertia errors ``delta`` of the truths of ``monte_carlo(scenario, runs, seed=seed)``, (R, 3).

    Run i draws its truth with :func:`~spinaxis.estimators.disperse` from the
    i-th child of ``SeedSequence(seed)`` (:func:`~spinaxis.estimators.monte_carlo`).
    """
    inertia = np.array(scenario.body.inertia)
    children = np.random.SeedSequence(seed).spawn(runs)
    drawn = [disperse(scenario, rng=np.random.default_rng(child)).body.inertia for child in children]
    return np.array(drawn) / inertia - 1.0


def _mean_over_the_draws(values: np.ndarray, u: np.ndarray) -> tuple[float, float, int]:
    """Mean of ``values`` over ``u ~ N(0, I)``, the draws' own share removed.

    The runs' ``values`` are regressed on the six centred products
    ``u_j u_k - [j == k]``, control variates of known mean zero (least
    squares); the intercept estimates the mean at the distribution of ``u``,
    not at the sample's (R. Y. Rubinstein and R. Marcus, "Efficiency of
    multivariate control variates in Monte Carlo simulation", Operations
    Research 33(3), 1985).

    Returns
    -------
    mean, standard_error : float
    dof : int
        Residual degrees of freedom (R - 7).
    """
    products = [u[:, j] * u[:, k] - float(j == k) for j in range(3) for k in range(j, 3)]
    x = np.column_stack([np.ones(len(values)), *products])
    coef, *_ = np.linalg.lstsq(x, values, rcond=None)
    residual = values - x @ coef
    dof = len(values) - x.shape[1]
    standard_error = np.sqrt(residual @ residual / dof * np.linalg.inv(x.T @ x)[0, 0])
    return float(coef[0]), float(standard_error), dof


@pytest.mark.slow
def test_the_budget_makes_the_filter_consistent_over_drawn_inertias() -> None:
    """The truths' inertias are drawn with the budget's 1 % sigma (disperse).

    The innovations of one run all see its one draw ``delta``: given it they
    carry its signature, and for a linear Schmidt-Kalman filter
    ``E[NIS / dof | delta] = 1 + u^T A u - tr A`` (``u = delta / sigma``, ``A``
    positive semi-definite), which averages to 1 only over the draws.  The
    runs, not the steps, are then the independent samples, and the
    chi-square interval of the pooled NIS over all 48 160 degrees of freedom
    (``nis_per_dof_bounds``, [0.987, 1.013]) assumes independent steps: it
    is too narrow.  Measured on seed 20260501: the runs' NIS per dof spread
    with an sd of 0.137 where independent steps would give 0.041 (0.042 is
    measured when the truths keep the model's inertias), so the pooled mean
    has a standard error of 0.022, not 0.0065.  The 40 draws of this seed
    are small (mean ``u_j^2`` 0.764, 1.8 of its standard errors below 1) and
    the pooled NIS per dof is 0.957: two standard errors low, not a
    conservative budget (over 200 runs of seed 1, mean ``u_j^2`` 1.017, it
    is 1.000).

    So the draws' share is removed with the draws themselves
    (:func:`_mean_over_the_draws`): the mean over the draws is 1.012 here,
    standard error 0.011 (residual sd 0.052 per run), and must lie in the
    two-sided 95 % t interval around 1.  Power, measured on the same truths
    with the filter's sigma mis-set: 0.7 % gives 1.149 +- 0.014, 1.4 % gives
    0.910 +- 0.011, both rejected by more than 8 standard errors.

    The NEES is held to the per-step chi-square interval of 40 runs, a coarse
    check of the run-and-time average (over 200 runs of seed 1 it is
    6.76 +- 0.24 of 6: the torque states' error variance is a quarter larger
    than the budget says, (e/sd)^2 of M1, M2 1.22 and 1.30, which 40 runs do
    not resolve).  The filter without the budget is off by orders of
    magnitude, and :data:`RUNS_WITHOUT` runs show it.
    """
    scenario = loads_scenario(BUDGET)
    result = monte_carlo(scenario, runs=RUNS, seed=SEED)
    with_budget = result.summary()
    low, high = with_budget["nees_bounds"]
    assert low < with_budget["mean_nees"] < high, with_budget

    per_run = _nis_per_dof_of_each_run(result)
    assert per_run.mean() == pytest.approx(with_budget["mean_nis_per_dof"], rel=1e-12)
    u = _drawn_inertia_errors(scenario, RUNS, SEED) / SIGMA
    mean, standard_error, dof = _mean_over_the_draws(per_run, u)
    half_width = scipy.stats.t.ppf(0.975, dof) * standard_error
    assert abs(mean - 1.0) <= half_width, (mean, standard_error, with_budget)

    without = monte_carlo(scenario, runs=RUNS_WITHOUT, seed=SEED, inertia_uncertainty=0.0).summary()
    assert without["mean_nees"] > 2.0 * high, without


def test_the_consider_covariance_is_the_first_order_spread_of_the_truth() -> None:
    """A prediction alone, from an exactly known state, over 1 s.

    The filter's covariance is then the consider parameters' share,
    ``P = C P_cc C^T`` with ``C = P_xc / sigma^2`` the sensitivity of the
    state to the relative inertia errors that the filter carries; the
    reference is the truth model's own, ``J``, by central differences at
    ``h = 1e-4`` (six integrations).

    The budget holds ``S`` at its value at the start of each step
    (:mod:`spinaxis.estimators.budget`), so the error torque it integrates
    lags by half a step: the sensitivity, which turns at the nutation
    frequency ``Omega = (D3 - D1) r / D1 = 3.77 rad/s`` and grows over the
    horizon ``T``, is off by about ``(Omega + 1 / T) dt / 2`` of its size,
    4.8 % at the gyro's 20 ms step (measured 2.2 to 4.6 % per state) and ten
    times less at 2 ms (measured 0.23 to 0.45 %): first order in ``dt``.
    Checked: ``C`` and the sd of ``P`` at 20 ms within 1.25 times that bound
    of the truth's, ``C`` at 2 ms within a tenth of it, and ``C`` with the
    hold error extrapolated away (Richardson, from 20 and 2 ms) within 5e-4
    of ``J`` (measured 8e-5): a budget whose sensitivity is off by more than
    0.05 % of its size fails.  The truth's quadratic term at one sigma is 4
    to 6 % of its linear one here (measured; checked below 10 %), so its
    share of the spread is below 0.5 %: the first-order spread is the
    spread, resolved here to a fraction of a percent where 400 drawn truths
    resolve a sample sd to 3.5 %.
    """
    horizon = 1.0
    text = CONSTANT_MASS_TOML + (
        f"[estimator]\ninertia_uncertainty = {SIGMA}\nrate_sigma = 1e-12\nangle_sigma = 1e-12\ntorque_sigma = 1e-9\n"
    )
    scenario = loads_scenario(text)

    def carried(steps: int) -> tuple[np.ndarray, np.ndarray]:
        """``C`` and the sd of ``p, q, psi, phi`` after ``steps`` predictions over the horizon."""
        kf = KalmanEstimator(scenario)
        for k in range(1, steps + 1):
            kf.predict(k * horizon / steps)
        return kf.budget.cross[:4] / SIGMA**2, np.sqrt(np.diag(kf.filter.P)[:4])

    body, state0 = scenario.body.as_tuple(), scenario.initial.as_tuple()
    schedule = [(0.0, horizon, scenario.schedule().kernel()[0][2])]

    def flown(scale) -> np.ndarray:
        """``p, q, psi, phi`` of the truth at the horizon with the inertias scaled by ``scale``."""
        drawn = (*(d * s for d, s in zip(body[:3], scale)), *body[3:])
        return truth.propagate_schedule(state0, drawn, schedule, [horizon]).stack()[0][[0, 1, 3, 4]]

    nominal = flown(np.ones(3))
    sensitivity, quadratic = np.zeros((4, 3)), np.zeros((4, 3))
    for j in range(3):
        step = np.zeros(3)
        step[j] = 1e-4
        sensitivity[:, j] = (flown(1.0 + step) - flown(1.0 - step)) / 2e-4
        step[j] = SIGMA
        quadratic[:, j] = (flown(1.0 + step) + flown(1.0 - step) - 2.0 * nominal) / 2.0
    size = np.linalg.norm(sensitivity, axis=1)

    # The truth is linear enough in delta at one sigma for a first-order budget.
    assert np.all(np.linalg.norm(quadratic, axis=1) < 0.1 * SIGMA * size), (quadratic, SIGMA * size)

    omega = (body[2] - body[0]) * state0[2] / body[0]
    coarse, fine = 50, 500  # 20 ms and 2 ms steps
    bound = 1.25 * (omega + 1.0 / horizon) * (horizon / coarse) / 2.0
    c_coarse, sd_coarse = carried(coarse)
    c_fine, _sd = carried(fine)
    assert np.all(np.linalg.norm(c_coarse - sensitivity, axis=1) <= bound * size), (c_coarse, sensitivity)
    np.testing.assert_allclose(sd_coarse, SIGMA * size, rtol=bound)
    assert np.all(np.linalg.norm(c_fine - sensitivity, axis=1) <= 0.1 * bound * size), (c_fine, sensitivity)
    # First order in dt: the hold error extrapolates away (the steps' ratio dt_fine / dt_coarse).
    ratio = coarse / fine
    extrapolated = (c_fine - ratio * c_coarse) / (1.0 - ratio)
    assert np.all(np.linalg.norm(extrapolated - sensitivity, axis=1) <= 5e-4 * size), (extrapolated, sensitivity)
