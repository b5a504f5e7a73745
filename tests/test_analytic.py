"""The closed forms (spinaxis.analytic) against independent references.

References: the linear model's matrix exponential (spinaxis.linear, built on
scipy.linalg.expm), the nonlinear truth model (solve_ivp), CasADi evaluation
of the same formula, limits at the singular cases, and invariants.
"""

import warnings

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spinaxis import analytic, linear, truth
from spinaxis.errors import ModelError, UnstableSpinWarning
from spinaxis.quantities import STATE_NAMES

# docs/theory/seed-model.md, "Accuracy to expect against the truth model": the reference case.
REF_BODY = (10.0, 10.0, 16.0, 1.5, 100.0)
REF_LOAD = (0.02, -0.01, 0.0, 0.3, -0.2, 50.0)
REF_STATE = (0.01, -0.005, 2.0, 0.01, -0.005, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

# Every singular case of docs/theory/seed-model.md, plus near-singular neighbours:
# (name, body5, r0)
SINGULAR = [
    ("reference", (10.0, 10.0, 16.0, 1.5, 100.0), 2.0),
    ("thin-disc resonance Omega = r0", (10.0, 10.0, 20.0, 0.0, 100.0), 2.0),
    ("near resonance", (10.0, 10.0, 20.0, 1e-7, 100.0), 2.0),
    ("no spin", (10.0, 10.0, 16.0, 1.5, 100.0), 0.0),
    ("no spin, no rotor", (10.0, 10.0, 16.0, 0.0, 100.0), 0.0),
    ("tiny spin", (10.0, 10.0, 16.0, 1.5, 100.0), 1e-9),
    ("zero nutation frequency D3 = D1", (10.0, 10.0, 10.0, 0.0, 100.0), 2.0),
    ("a1 = 0 only", (10.0, 12.0, 12.0, 0.0, 100.0), 2.0),
    ("near-zero nutation frequency", (10.0, 10.0, 10.0 + 1e-9, 0.0, 100.0), 2.0),
    ("unstable intermediate axis", (10.0, 12.0, 11.0, 0.0, 100.0), 2.0),
    ("negative effective momentum, a1 = a2 < 0", (10.0, 10.0, 16.0, -20.0, 100.0), 2.0),
    ("rotor-destabilised, a1 a2 < 0", (10.0, 12.0, 16.0, -10.0, 100.0), 2.0),
    ("prolate", (16.0, 16.0, 10.0, 0.0, 100.0), 2.0),
    ("near-symmetric D1 != D2", (10.0, 10.5, 16.0, 1.5, 100.0), 2.0),
    ("negative spin", (10.0, 10.0, 16.0, 1.5, 100.0), -2.0),
    ("negative spin resonance", (10.0, 10.0, 20.0, 0.0, 100.0), -2.0),
]


def _state(r0, rng=None, scale=1.0):
    rng = rng or np.random.default_rng(3)
    small = scale * rng.uniform(-0.02, 0.02, 4)
    big = rng.uniform(-5.0, 5.0, 6)
    return (small[0], small[1], r0, small[2], small[3], rng.uniform(-3, 3), *big)


def _relative_to_motion(a, b, initial):
    """max |a - b| / max |b - b(0)| per variable: error relative to the motion."""
    a = np.asarray(a)
    b = np.asarray(b)
    motion = np.max(np.abs(b - np.asarray(initial)[:, None]), axis=1)
    return np.max(np.abs(a - b), axis=1) / np.maximum(motion, 1e-300)


@pytest.mark.parametrize("name,body,r0", SINGULAR, ids=[c[0] for c in SINGULAR])
def test_closed_form_equals_lti_matrix_exponential(name, body, r0):
    """docs/theory/linear.md: the Van Loan exponential reproduces the closed forms to round-off."""
    state = _state(r0)
    load = (0.02, -0.01, 0.0, 0.3, -0.2, 50.0)
    t = np.concatenate(([0.0, 1e-6, 1e-3], np.linspace(0.05, 30.0, 40)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnstableSpinWarning)
        a = analytic.propagate(state, body, load, t)
    b = linear.propagate(state, body, load, t)
    assert all(np.all(np.isfinite(x)) for x in a)
    err = _relative_to_motion(a, b, state)
    moving = [i for i in range(12) if i != 2 and not (r0 == 0 and i == 5)]
    assert np.max(err[moving]) < 1e-10, dict(zip(STATE_NAMES, err))


def test_closed_form_equals_lti_over_random_parameters():
    """Random bodies, spins and loads (seeded): relative error <= 1e-10."""
    rng = np.random.default_rng(20261213)
    worst = 0.0
    for _ in range(30):
        D1, D2 = rng.uniform(5, 20, 2)
        D3 = rng.uniform(abs(D1 - D2) + 0.1, D1 + D2 - 0.1)
        body = (D1, D2, D3, rng.uniform(-5, 5), rng.uniform(50, 500))
        r0 = rng.uniform(-6, 6)
        load = (*rng.uniform(-0.05, 0.05, 2), 0.0, *rng.uniform(-1, 1, 2), rng.uniform(0, 100))
        state = _state(r0, rng)
        t = np.linspace(0.0, 20.0, 30)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UnstableSpinWarning)
            a = analytic.propagate(state, body, load, t)
        b = np.array(linear.propagate(state, body, load, t))
        # Plain relative error per variable.  (Relative to the motion, as in
        # the test above, the reference itself is off by up to ~1e-10 in the
        # transverse velocity when |v0| >> its change: an mpmath check put
        # the closed form at 4e-16 m/s and the expm reference at 6e-13 m/s.)
        err = np.max(np.abs(np.asarray(a) - b), axis=1) / np.max(np.abs(b), axis=1)
        worst = max(worst, float(np.max(err)))
    assert worst < 1e-10


@pytest.mark.parametrize(
    "name,body,r0",
    [c for c in SINGULAR if c[0] in ("thin-disc resonance Omega = r0", "zero nutation frequency D3 = D1", "no spin")],
    ids=lambda c: c if isinstance(c, str) else "",
)
def test_singular_case_equals_its_limit(name, body, r0):
    """At a singular point the result equals the mean of its two neighbours
    (the function is smooth there; the even perturbation cancels to O(d^2))."""
    state = _state(r0)
    load = (0.02, -0.01, 0.0, 0.3, -0.2, 50.0)
    t = np.linspace(0.0, 30.0, 31)
    d = 1e-5
    D1, D2, D3, lam, m = body
    at = np.array(analytic.propagate(state, body, load, t))
    if name.startswith("no spin"):
        plus = np.array(analytic.propagate((*state[:2], d, *state[3:]), body, load, t))
        minus = np.array(analytic.propagate((*state[:2], -d, *state[3:]), body, load, t))
        keep = [i for i in range(12) if i not in (2, 5)]
    else:
        plus = np.array(analytic.propagate(state, (D1, D2, D3, lam + d, m), load, t))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UnstableSpinWarning)
            minus = np.array(analytic.propagate(state, (D1, D2, D3, lam - d, m), load, t))
        keep = [i for i in range(12) if i != 2]
    err = _relative_to_motion(at[keep], (plus[keep] + minus[keep]) / 2, np.asarray(state)[keep])
    assert np.max(err) < 1e-7


def test_regression_thin_disc_axial_motion_is_finite():
    """docs/theory/seed-model.md: the naive formulas give NaN for v3 and x3 of a thin disc
    (D3 = 2 D1, lam = 0, so Omega = r0)."""
    body = (10.0, 10.0, 20.0, 0.0, 100.0)
    t = np.linspace(0, 60, 601)
    out = analytic.propagate(REF_STATE, body, REF_LOAD, t)
    assert np.all(np.isfinite(out[8])) and np.all(np.isfinite(out[11]))
    ref = truth.propagate_schedule(REF_STATE, body, [(0.0, 60.0, REF_LOAD)], t).stack()
    assert np.max(np.abs(out[8] - ref[:, 8])) < 0.01 * np.max(np.abs(ref[:, 8]))


def test_regression_prolate_sign_trap():
    """The sign trap (docs/theory/seed-model.md): Omega = s1 s2, not
    sqrt(a1 a2).  For a prolate body a1, a2 < 0, and the wrong root turns the
    nutation the wrong way; the rates must follow the truth model to
    round-off (D1 = D2)."""
    body = (16.0, 16.0, 10.0, 0.0, 100.0)
    t = np.linspace(0, 20, 201)
    ref = truth.propagate_schedule(REF_STATE, body, [(0.0, 20.0, REF_LOAD)], t).stack()
    out = analytic.propagate(REF_STATE, body, REF_LOAD, t)
    Om = analytic.nutation_frequency(body, 2.0)
    assert Om.real < 0 and abs(Om.imag) < 1e-15  # s1 s2 = i*i*|.| is negative here
    assert np.max(np.abs(out[0] - ref[:, 0])) < 1e-9 * np.max(np.abs(ref[:, 0]))
    assert np.max(np.abs(out[1] - ref[:, 1])) < 1e-9 * np.max(np.abs(ref[:, 1]))


def test_rates_match_truth_when_symmetric():
    """p, q agree to 1e-9 relative when D1 = D2 and M3 = 0 (r is then exact)."""
    t = np.linspace(0, 60, 2001)
    ref = truth.propagate_schedule(REF_STATE, REF_BODY, [(0.0, 60.0, REF_LOAD)], t).stack()
    out = analytic.propagate(REF_STATE, REF_BODY, REF_LOAD, t)
    for i in (0, 1):
        assert np.max(np.abs(out[i] - ref[:, i])) < 1e-9 * np.max(np.abs(ref[:, i]))


def _truth_errors(eps):
    """Closed form against truth with initial angles, transverse rates and
    transverse loads scaled by eps.  Errors relative to the motion."""
    p0, q0, r0, psi0, phi0 = 0.01 * eps, -0.005 * eps, 2.0, 0.01 * eps, -0.005 * eps
    state = (p0, q0, r0, psi0, phi0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    load = (0.02 * eps, -0.01 * eps, 0.0, 0.3 * eps, -0.2 * eps, 50.0)
    t = np.linspace(0, 60, 601)
    ref = truth.propagate_schedule(state, REF_BODY, [(0.0, 60.0, load)], t).stack().T
    out = np.array(analytic.propagate(state, REF_BODY, load, t))
    rel = _relative_to_motion(out, ref, state)
    return {"angles": max(rel[3], rel[4]), "transverse velocity": max(rel[6], rel[7])}


def test_truth_error_is_second_order_in_the_small_angles():
    """Halving the small quantities cuts the relative error about 4x: the
    closed form is the exact first-order solution (convergence order 2)."""
    e1 = _truth_errors(1.0)
    e2 = _truth_errors(0.5)
    for key in e1:
        ratio = e1[key] / e2[key]
        assert 3.6 < ratio < 4.4, (key, ratio)
    # and the level at the reference case (docs/theory/seed-model.md: 1.3e-5 rad of 0.024, 6e-4 of the motion)
    assert e1["angles"] < 1e-2


def test_cosine_loss_cuts_axial_velocity_error_tenfold():
    """Beyond the paper: the second-order axial term (docs/theory/seed-model.md)."""
    t = np.linspace(0, 60, 2001)
    ref = truth.propagate_schedule(REF_STATE, REF_BODY, [(0.0, 60.0, REF_LOAD)], t).stack()
    first = analytic.propagate(REF_STATE, REF_BODY, REF_LOAD, t)
    second = analytic.propagate(REF_STATE, REF_BODY, REF_LOAD, t, second_order=True)
    e1 = np.max(np.abs(first[8] - ref[:, 8]))
    e2 = np.max(np.abs(second[8] - ref[:, 8]))
    assert e1 > 1e-4  # the first-order error is really there (docs/theory/seed-model.md: ~5e-3 m/s)
    assert e2 < e1 / 10
    x1 = np.max(np.abs(first[11] - ref[:, 11]))
    x2 = np.max(np.abs(second[11] - ref[:, 11]))
    assert x2 < x1 / 10


def test_cosine_loss_quadrature_paths_agree():
    """The time-axis accumulation and the per-element panels give the same
    integrals J1, J2 of |Lambda|^2."""
    t = np.linspace(0, 30, 301)
    axis_j1, axis_j2 = analytic.cosine_loss(REF_STATE, REF_BODY, REF_LOAD, t)
    panel_j1, panel_j2 = analytic.cosine_loss(REF_STATE, REF_BODY, REF_LOAD, t[[50, 300]].reshape(1, 2))
    np.testing.assert_allclose([axis_j1[50], axis_j1[300]], panel_j1.ravel(), rtol=1e-10)
    np.testing.assert_allclose([axis_j2[50], axis_j2[300]], panel_j2.ravel(), rtol=1e-10)


def test_cosine_loss_is_the_integral_of_the_squared_cone_angle():
    """J1 = integral |Gamma|^2 and J2 = integral J1 (the cosine loss of
    docs/theory/seed-model.md), against scipy quadrature of the closed-form angles."""
    from scipy.integrate import cumulative_simpson

    t = np.linspace(0.0, 20.0, 4001)
    out = analytic.propagate(REF_STATE, REF_BODY, REF_LOAD, t)
    gamma2 = out.psi**2 + out.phi**2
    j1, j2 = analytic.cosine_loss(REF_STATE, REF_BODY, REF_LOAD, t)
    ref_j1 = cumulative_simpson(gamma2, x=t, initial=0.0)
    ref_j2 = cumulative_simpson(ref_j1, x=t, initial=0.0)
    np.testing.assert_allclose(j1, ref_j1, rtol=1e-8, atol=1e-10 * ref_j1[-1])
    np.testing.assert_allclose(j2, ref_j2, rtol=1e-8, atol=1e-10 * ref_j2[-1])


def _casadi_function(body, r0, symbolic_time):
    xs = ca.SX.sym("x", 11)
    ls = ca.SX.sym("l", 5)
    ts = ca.SX.sym("t")
    state = (xs[0], xs[1], r0, *[xs[i] for i in range(2, 11)])
    load = (ls[0], ls[1], 0.0, ls[2], ls[3], ls[4])
    if symbolic_time:
        out = analytic.propagate(state, body, load, ts, t_max=100.0)
        return ca.Function("closed_form", [xs, ls, ts], [ca.vertcat(*out)])
    fns = {}
    for tt in (0.0, 0.3, 17.0, 60.0):
        out = analytic.propagate(state, body, load, tt)
        fns[tt] = ca.Function("closed_form", [xs, ls], [ca.vertcat(*[ca.SX(o) if np.isscalar(o) else o for o in out])])
    return fns


@pytest.mark.parametrize("case", [SINGULAR[0], SINGULAR[1], SINGULAR[6]], ids=lambda c: c[0])
@pytest.mark.parametrize("symbolic_time", [False, True], ids=["numeric t", "symbolic t"])
def test_numpy_and_casadi_evaluate_the_same_formula(case, symbolic_time):
    _, body, r0 = case
    x0 = np.array([0.01, -0.02, 0.01, 0.02, 0.3, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    l0 = np.array([0.02, -0.01, 0.3, -0.2, 50.0])
    state = (x0[0], x0[1], r0, *x0[2:])
    load = (l0[0], l0[1], 0.0, *l0[2:])
    F = _casadi_function(body, r0, symbolic_time)
    for tt in (0.0, 0.3, 17.0, 60.0):
        sym = np.array(F(x0, l0, tt) if symbolic_time else F[tt](x0, l0)).ravel()
        num = np.array([np.broadcast_to(v, ()) for v in analytic.propagate(state, body, load, tt)], dtype=float)
        np.testing.assert_allclose(sym, num, rtol=1e-12, atol=1e-12 * np.max(np.abs(num)))


def test_casadi_derivatives_match_finite_differences_at_resonance():
    """Both if_else branches stay finite, so derivatives do too."""
    body = (10.0, 10.0, 20.0, 0.0, 100.0)
    F = _casadi_function(body, 2.0, True)
    xs = ca.SX.sym("x", 11)
    ls = ca.SX.sym("l", 5)
    ts = ca.SX.sym("t")
    J = ca.Function("J", [xs, ls, ts], [ca.jacobian(F(xs, ls, ts), ca.vertcat(ls, ts))])
    x0 = np.array([0.01, -0.02, 0.01, 0.02, 0.3, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    l0 = np.array([0.02, -0.01, 0.3, -0.2, 50.0])
    for tt in (0.2, 25.0):
        jac = np.array(J(x0, l0, tt))
        assert np.all(np.isfinite(jac))
        h = 1e-6
        for k in range(5):
            lp, lm = l0.copy(), l0.copy()
            lp[k] += h
            lm[k] -= h
            fd = (np.array(F(x0, lp, tt)) - np.array(F(x0, lm, tt))).ravel() / (2 * h)
            np.testing.assert_allclose(jac[:, k], fd, rtol=1e-5, atol=1e-7)


def test_vectorised_over_parameter_arrays_equals_one_by_one():
    rng = np.random.default_rng(11)
    K = 7
    D3 = rng.uniform(12, 19, K)
    lam = rng.uniform(-1, 3, K)
    body = (10.0, 10.0, D3, lam, 100.0)
    t = np.linspace(0, 20, 11)[:, None]
    out = analytic.propagate(REF_STATE, body, REF_LOAD, t)
    for k in range(K):
        one = analytic.propagate(REF_STATE, (10.0, 10.0, D3[k], lam[k], 100.0), REF_LOAD, t[:, 0])
        for i in range(12):
            np.testing.assert_allclose(np.broadcast_to(out[i], (11, K))[:, k], one[i], rtol=1e-13, atol=1e-13)


def test_large_call_is_split_into_blocks_without_changing_results():
    t = np.linspace(0, 60, 200_001)
    whole = analytic.propagate(REF_STATE, REF_BODY, REF_LOAD, t)
    idx = np.array([0, 1, 7, 65_536, 99_999, 200_000])
    part = analytic.propagate(REF_STATE, REF_BODY, REF_LOAD, t[idx])
    for i in range(12):
        np.testing.assert_allclose(np.broadcast_to(whole[i], t.shape)[idx], part[i], rtol=1e-13, atol=1e-13)


def test_unstable_spin_is_flagged_and_finite():
    body = (10.0, 12.0, 11.0, 0.0, 100.0)  # spin about the intermediate axis
    assert analytic.is_unstable(body, 2.0)
    a1 = (11.0 - 12.0) * 2.0 / 10.0  # ((D3 - D2) r0 + lam) / D1
    a2 = (11.0 - 10.0) * 2.0 / 12.0  # ((D3 - D1) r0 + lam) / D2
    assert analytic.growth_rate(body, 2.0) == pytest.approx(np.sqrt(-a1 * a2), rel=1e-14)
    with pytest.warns(UnstableSpinWarning, match="unstable spin"):
        out = analytic.propagate_schedule(REF_STATE, body, [(0.0, 10.0, REF_LOAD)], np.linspace(0, 10, 11))
    assert all(np.all(np.isfinite(x)) for x in out)
    assert not analytic.is_unstable(REF_BODY, 2.0)


def test_unstable_overflow_is_an_error_not_nan():
    body = (10.0, 30.0, 25.0, 0.0, 100.0)  # intermediate axis: grows like e^{t}
    with pytest.warns(UnstableSpinWarning), pytest.raises(ModelError, match="overflowed"):
        analytic.propagate_schedule(REF_STATE, body, [(0.0, 1e4, REF_LOAD)], np.array([0.0, 1e4]))


def test_an_axial_torque_spins_the_body_up_as_the_truth_does():
    """With M3 the spin changes (the seed's M3 = 0 restriction is lifted by
    the adiabatic closed form); the truth model is the reference."""
    load = (0.02, -0.01, 0.05, 0.3, -0.2, 50.0)
    t = np.linspace(0.0, 20.0, 401)
    out = analytic.propagate_schedule(REF_STATE, REF_BODY, [(0.0, 20.0, load)], t).stack()
    ref = truth.propagate_schedule(REF_STATE, REF_BODY, [(0.0, 20.0, load)], t).stack()
    np.testing.assert_allclose(out[:, 2], REF_STATE[2] + 0.05 * t / REF_BODY[2], rtol=1e-12)
    for k in (0, 1, 3, 4, 6, 7):
        assert np.max(np.abs(out[:, k] - ref[:, k])) < 1e-3 * np.ptp(ref[:, k]), k


def test_schedule_gap_and_times_outside_are_refused():
    with pytest.raises(ModelError, match="starts at"):
        analytic.propagate_schedule(REF_STATE, REF_BODY, [(0.0, 1.0, REF_LOAD), (1.5, 2.0, REF_LOAD)], [0.0])
    with pytest.raises(ModelError, match="within|lie in"):
        analytic.propagate_schedule(REF_STATE, REF_BODY, [(0.0, 1.0, REF_LOAD)], [0.0, 2.0])


def test_schedule_chaining_matches_truth_with_changing_loads():
    """Piecewise-constant loads: the closed form chains segments exactly like
    the linear model, and both follow the truth model."""
    sched = [
        (0.0, 10.0, REF_LOAD),
        (10.0, 25.0, (-0.03, 0.02, 0.0, 0.1, 0.1, 40.0)),
        (25.0, 40.0, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
    ]
    t = np.linspace(0, 40, 81)
    a = analytic.propagate_schedule(REF_STATE, REF_BODY, sched, t)
    b = linear.propagate_schedule(REF_STATE, REF_BODY, sched, t)
    np.testing.assert_allclose(np.array(a), np.array(b), rtol=1e-10, atol=1e-10)
    ref = truth.propagate_schedule(REF_STATE, REF_BODY, sched, t).stack()
    assert np.max(np.abs(a[0] - ref[:, 0])) < 1e-9 * np.max(np.abs(ref[:, 0]))


# ---------------------------------------------------------------------------
# properties
# ---------------------------------------------------------------------------

bodies = st.tuples(
    st.floats(5.0, 20.0), st.floats(5.0, 20.0), st.floats(0.05, 0.95), st.floats(-5.0, 5.0), st.floats(10.0, 1000.0)
).map(lambda b: (b[0], b[1], abs(b[0] - b[1]) + b[2] * (b[0] + b[1] - abs(b[0] - b[1])), b[3], b[4]))
small = st.floats(-0.02, 0.02)
states = st.tuples(small, small, st.floats(-6.0, 6.0), small, small, st.floats(-3, 3), *[st.floats(-10, 10)] * 6)
loads = st.tuples(small, small, st.just(0.0), st.floats(-1, 1), st.floats(-1, 1), st.floats(0, 100))


# 60 examples: a zero-length propagate costs microseconds, so the count is set by coverage of the
# body strategy (oblate and prolate, rotor momentum of either sign), not by time.
@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(states, bodies, loads)
def test_zero_duration_returns_the_initial_state(state, body, load):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = analytic.propagate(state, body, load, 0.0)
    np.testing.assert_allclose(np.array(out, dtype=float), np.array(state), rtol=0, atol=1e-15)


# 40 examples: three propagations each, milliseconds; chaining is exact algebra, so a failure
# would show on any body, and 40 draws span the singular neighbourhoods of the strategy.
@settings(max_examples=40, deadline=None, derandomize=True, database=None)
@given(states, bodies, loads, st.floats(0.0, 15.0), st.floats(0.0, 15.0))
def test_two_chained_segments_equal_one_long_segment(state, body, load, t1, t2):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mid = analytic.propagate(state, body, load, t1)
        chained = np.array(analytic.propagate(mid, body, load, t2), dtype=float)
        direct = np.array(analytic.propagate(state, body, load, t1 + t2), dtype=float)
    scale = np.maximum(np.abs(direct - np.array(state)), 1.0)
    assert np.all(np.abs(chained - direct) <= 1e-9 * scale)


def test_final_state_reuses_exponentials_across_equal_segments_exactly():
    """final_state shares one basis between equal-length segments of a body;
    the chained result must still equal the linear model's, per case."""
    rng = np.random.default_rng(5)
    K = 70_000  # large enough to run in blocks on threads
    body = (10.0 + rng.uniform(-0.5, 0.5, K), 10.0, 16.0, 1.5, 100.0)
    sched = [(0.0, 5.0, REF_LOAD), (5.0, 10.0, (-0.03, 0.02, 0.0, 0.1, 0.1, 40.0)), (10.0, 15.0, REF_LOAD)]
    out = analytic.final_state(REF_STATE, body, sched)
    for k in (0, 12_345, K - 1):
        one = (body[0][k], *body[1:])
        ref = [x[-1] for x in linear.propagate_schedule(REF_STATE, one, sched, np.array([0.0, 15.0]))]
        np.testing.assert_allclose([x[k] for x in out], ref, rtol=1e-10, atol=1e-12)


def test_final_state_without_positions_skips_only_positions():
    sched = [(0.0, 5.0, REF_LOAD), (5.0, 12.0, (-0.03, 0.02, 0.0, 0.1, 0.1, 40.0))]
    full = analytic.final_state(REF_STATE, REF_BODY, sched)
    fast = analytic.final_state(REF_STATE, REF_BODY, sched, positions=False)
    assert fast[9:] == (None, None, None)
    np.testing.assert_allclose(np.array(fast[:9], dtype=float), np.array(full[:9], dtype=float), rtol=1e-14, atol=1e-15)


def test_regression_numeric_state_with_symbolic_time():
    """Pulse mode evaluates a numeric initial state at a symbolic time; numpy
    complex * SX raised a TypeError in the transverse terms."""
    ts = ca.SX.sym("t")
    out = analytic.propagate(REF_STATE, REF_BODY, REF_LOAD, ts, t_max=60.0)
    F = ca.Function("F", [ts], [ca.vertcat(*[o if isinstance(o, ca.SX) else ca.SX(o) for o in out])])
    num = np.array(analytic.propagate(REF_STATE, REF_BODY, REF_LOAD, 37.0), dtype=float)
    np.testing.assert_allclose(np.array(F(37.0)).ravel(), num, rtol=1e-12, atol=1e-14)


def test_kernel_refuses_non_finite_results():
    """Nothing returns NaN silently, at the kernel level too."""
    with pytest.raises(ModelError, match="not finite"):
        analytic.propagate((np.nan, *REF_STATE[1:]), REF_BODY, REF_LOAD, np.linspace(0, 1, 5))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ModelError, match="overflowed"):
            analytic.final_state(REF_STATE, (10.0, 30.0, 25.0, 0.0, 100.0), [(0.0, 1e4, REF_LOAD)])


@pytest.mark.parametrize("segments", [1, 3])
def test_a_schedule_without_positions_gives_the_same_rates_angles_and_velocities(segments):
    # positions=False leaves out the displacements only: the nine other components are the
    # same numbers, over one segment and chained over several, for an array of bodies.
    rng = np.random.default_rng(5)
    body = (1000.0, 1000.0 + rng.normal(0.0, 10.0, 7), 1600.0, 1.5, 1200.0)
    state0 = (0.01, 0.005, 6.28, 0.001, -0.002, 0.3, 1.0, 2.0, 3.0, 10.0, 20.0, 30.0)
    edges = np.linspace(0.0, 30.0, segments + 1)
    schedule = [
        (a, b, (18.0 + k, -2.0, 0.0, 42.0, 5.0 * k, 12000.0)) for k, (a, b) in enumerate(zip(edges[:-1], edges[1:]))
    ]
    t = np.linspace(0.0, 30.0, 301)
    full = analytic.propagate_schedule(state0, body, schedule, t)
    lean = analytic.propagate_schedule(state0, body, schedule, t, positions=False)
    for i in range(9):
        np.testing.assert_array_equal(lean[i], full[i], err_msg=STATE_NAMES[i])
    assert lean[9] is None and lean[10] is None and lean[11] is None
    assert full[9].shape == (301, 7)
