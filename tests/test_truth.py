"""Tests of the nonlinear truth model (spinaxis.truth).

References used here are independent of the module under test: elementary
rotation matrices written out by hand, finite differences, conservation laws
of seed eq. (1), and closed-form solutions of special cases derived in the
test docstrings.
"""

from __future__ import annotations

import numpy as np
import pytest

from spinaxis import truth
from spinaxis.errors import ModelError, SpinaxisError

# The reference case of docs/theory/seed-model.md: D1 = D2 = 10, D3 = 16, lam = 1.5, m = 100 kg.
REF_BODY = (10.0, 10.0, 16.0, 1.5, 100.0)
REF_LOAD = (0.02, -0.01, 0.0, 0.3, -0.2, 50.0)
REF_STATE = (0.01, -0.005, 2.0, 0.01, -0.02, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
ZERO_LOAD = (0.0,) * 6


def r1(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def r2(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def r3(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


# ---------------------------------------------------------------------------
# Rotation conventions
# ---------------------------------------------------------------------------


def test_rotation_matrix_is_r3_r1_r2_and_quaternion_round_trip():
    rng = np.random.default_rng(1)
    psi = rng.uniform(-1.5, 1.5, 50)
    phi = rng.uniform(-3.1, 3.1, 50)
    theta = rng.uniform(-3.1, 3.1, 50)
    expected = np.array([r3(c) @ r1(a) @ r2(b) for a, b, c in zip(psi, phi, theta)])
    np.testing.assert_allclose(truth.rotation_matrix(psi, phi, theta), expected, atol=1e-15)
    quat = truth.angles_to_quaternion(psi, phi, theta)
    np.testing.assert_allclose(np.linalg.norm(quat, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(truth.quaternion_to_matrix(quat), expected, atol=1e-15)
    back = truth.quaternion_to_angles(quat)
    np.testing.assert_allclose(back, (psi, phi, theta), atol=1e-13)


def test_quaternion_to_angles_accurate_near_gimbal_lock():
    """psi from atan2 keeps full precision where asin(R[2,1]) loses half the digits."""
    psi = np.pi / 2 - 1e-9
    back_psi, _phi, _theta = truth.quaternion_to_angles(truth.angles_to_quaternion(psi, 0.3, -0.7))
    assert abs(back_psi - psi) < 1e-15


def test_euler_kinematics_match_rotation_derivative():
    """Seed eq. (5) must give R' = R [omega]x for R = R3(theta) R1(psi) R2(phi).

    The reference is a central finite difference of R along the Euler rates
    (step 1e-5, truncation error ~1e-10).
    """
    rng = np.random.default_rng(2)
    for _ in range(20):
        state = np.zeros(12)
        state[0:3] = rng.normal(size=3)
        state[3] = rng.uniform(-1.2, 1.2)
        state[4:6] = rng.uniform(-3, 3, size=2)
        rates = truth.rhs_euler(0.0, state, REF_BODY, ZERO_LOAD)[3:6]
        h = 1e-5
        plus = truth.rotation_matrix(*(state[3:6] + h * rates))
        minus = truth.rotation_matrix(*(state[3:6] - h * rates))
        rdot = (plus - minus) / (2 * h)
        rot = truth.rotation_matrix(*state[3:6])
        np.testing.assert_allclose(rdot, rot @ skew(state[0:3]), atol=1e-8)


def test_quaternion_rhs_consistent_with_euler_rhs():
    """The quaternion derivative equals d/dt angles_to_quaternion along the Euler rates,
    and both right-hand sides give the same rate and translational derivatives."""
    rng = np.random.default_rng(3)
    body = (10.0, 12.0, 16.0, -0.7, 80.0)
    load = (0.1, -0.2, 0.05, 1.0, -2.0, 30.0)
    for _ in range(20):
        state = rng.normal(size=12)
        state[3] = rng.uniform(-1.2, 1.2)
        d_euler = truth.rhs_euler(0.0, state, body, load)
        quat = truth.angles_to_quaternion(*state[3:6])
        y13 = np.concatenate((state[0:3], quat, state[6:12]))
        d_quat = truth.rhs_quaternion(0.0, y13, body, load)
        h = 1e-6
        qdot = (
            truth.angles_to_quaternion(*(state[3:6] + h * d_euler[3:6]))
            - truth.angles_to_quaternion(*(state[3:6] - h * d_euler[3:6]))
        ) / (2 * h)
        np.testing.assert_allclose(d_quat[3:7], qdot, atol=1e-8)
        np.testing.assert_allclose(d_quat[0:3], d_euler[0:3], rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(d_quat[7:13], d_euler[6:12], rtol=1e-13, atol=1e-14)


def test_rhs_vectorised_over_columns():
    rng = np.random.default_rng(4)
    states = rng.normal(size=(12, 5)) * 0.3
    single = np.stack([truth.rhs_euler(0.0, s, REF_BODY, REF_LOAD) for s in states.T], axis=1)
    np.testing.assert_allclose(truth.rhs_euler(0.0, states, REF_BODY, REF_LOAD), single, rtol=1e-15)


# ---------------------------------------------------------------------------
# Invariants (zero torque, zero force)
# ---------------------------------------------------------------------------

# D1 != D2 and lam != 0: r is not constant, the motion is fully coupled.
ASYM_BODY = (10.0, 12.0, 16.0, 1.5, 100.0)
INVARIANT_CASES = {
    "coning": ("euler", (0.3, -0.2, 2.0, 0.2, -0.1, 0.3)),
    "coning-quaternion": ("quaternion", (0.3, -0.2, 2.0, 0.2, -0.1, 0.3)),
    # A tumble through psi = +-90 deg, which only the quaternion form survives.
    "tumble-quaternion": ("quaternion", (1.0, 0.6, 0.3, 0.0, 0.0, 0.0)),
}


@pytest.mark.parametrize("case", sorted(INVARIANT_CASES))
def test_torque_free_invariants(case):
    """Seed eq. (1) with M = 0: H = R (D1 p, D2 q, D3 r + lam) is constant in inertial
    axes, and 0.5 omega . D omega is constant for any lam (omega . (omega x H_b) = 0)."""
    kinematics, head = INVARIANT_CASES[case]
    state0 = head + (0.0,) * 6
    t = np.linspace(0.0, 60.0, 241)
    out = truth.propagate_schedule(state0, ASYM_BODY, [(0.0, 60.0, ZERO_LOAD)], t, kinematics=kinematics).stack()
    h = truth.angular_momentum(out, ASYM_BODY)
    energy = truth.kinetic_energy(out, ASYM_BODY)
    h_norm = np.linalg.norm(h, axis=1)
    # Measured at the default rtol 1e-10: |H| drift <= 1e-11 and energy drift
    # <= 2e-11 relative.  The inertial H vector also tests that R and the
    # kinematics agree; it drifts more (<= 7.5e-10 relative, Euler form),
    # because it carries the absolute error of theta, which grows with the
    # ~120 rad of spin.
    assert np.max(np.abs(h_norm / h_norm[0] - 1)) < 1e-9
    assert np.max(np.abs(energy / energy[0] - 1)) < 1e-9
    assert np.max(np.abs(h - h[0])) / h_norm[0] < 3e-9
    assert np.max(np.abs(out[:, 2] - out[0, 2])) > 1e-3, "r must vary (D1 != D2)"
    if case == "tumble-quaternion":
        # The case really passes the 3-1-2 singularity: the Euler form refuses it.
        with pytest.raises(ModelError, match="quaternion"):
            truth.propagate_schedule(state0, ASYM_BODY, [(0.0, 60.0, ZERO_LOAD)], t, kinematics="euler").stack()


# ---------------------------------------------------------------------------
# Euler against quaternion kinematics
# ---------------------------------------------------------------------------


def test_euler_and_quaternion_agree_on_reference_case():
    """The reference case of docs/theory/seed-model.md over 60 s.  Output every 2.5 s, i.e. 5 rad of spin
    between samples, so theta must be unwrapped from the dense solution, not
    from the samples."""
    t = np.linspace(0.0, 60.0, 25)
    schedule = [(0.0, 60.0, REF_LOAD)]
    euler = truth.propagate_schedule(REF_STATE, REF_BODY, schedule, t, kinematics="euler").stack()
    quat = truth.propagate_schedule(REF_STATE, REF_BODY, schedule, t, kinematics="quaternion").stack()
    err = np.abs(euler - quat)
    # Measured at the default rtol 1e-10: rates 8e-12, angles 1.1e-10 rad,
    # velocity 9e-10 m/s (of 30), position 1.9e-8 m (of 900).
    assert np.max(err[:, 0:6]) < 1e-8
    assert np.max(err[:, 6:9]) < 1e-8
    assert np.max(err[:, 9:12]) < 1e-7
    np.testing.assert_allclose(quat[-1, 5], 0.3 + 2.0 * 60.0, atol=0.05)


def test_euler_and_quaternion_agree_over_segments_with_axial_torque():
    """D1 != D2, M3 != 0 on some segments, theta0 on another branch (-9 rad):
    theta from the quaternion must stay continuous across segment restarts."""
    body = (10.0, 12.0, 16.0, -0.5, 100.0)
    state0 = (0.02, 0.01, 3.0, 0.05, -0.03, -9.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    schedule = [
        (0.0, 7.0, (0.05, 0.0, 0.2, 0.0, 0.0, 20.0)),
        (7.0, 12.5, (0.0, -0.04, -0.3, 0.1, 0.0, 20.0)),
        (12.5, 20.0, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
    ]
    t = np.linspace(0.0, 20.0, 9)  # 2.5 s apart: > 7 rad of spin between samples
    euler = truth.propagate_schedule(state0, body, schedule, t, rtol=1e-12, atol=1e-14).stack()
    quat = truth.propagate_schedule(state0, body, schedule, t, rtol=1e-12, atol=1e-14, kinematics="quaternion").stack()
    # Measured: rates 7e-15, angles 2.6e-12 rad, velocity and position 6e-12.
    np.testing.assert_allclose(quat[:, 0:6], euler[:, 0:6], rtol=0, atol=1e-10)
    np.testing.assert_allclose(quat[:, 6:12], euler[:, 6:12], rtol=0, atol=1e-9)
    assert quat[0, 5] == -9.0 and euler[-1, 5] > 50.0


def test_large_angle_quaternion_exact_and_euler_raises():
    """Rotation about body x alone (q = r = 0, lam = 0) is an exact solution of
    seed eq. (1) with p constant, for D1 != D2.  Body x stays on inertial x, so
    R(t) = R1(p t); the axis passes psi = 90 deg at t = pi / (2 p).  With the
    body force f, v = (1/m) int_0^t R1(p s) f ds, in closed form below."""
    p = 0.5
    body = (10.0, 12.0, 16.0, 0.0, 100.0)
    f1, f2, f3 = 0.3, -0.2, 50.0
    load = (0.0, 0.0, 0.0, f1, f2, f3)
    mass = body[4]
    state0 = (p, 0.0, 0.0) + (0.0,) * 9
    t = np.linspace(0.0, 8.0, 33)  # p t up to 4 rad: through 90 and 180 deg
    out = truth.propagate_schedule(state0, body, [(0.0, 8.0, load)], t, kinematics="quaternion").stack()
    a = p * t
    np.testing.assert_allclose(
        truth.rotation_matrix(out[:, 3], out[:, 4], out[:, 5]),
        np.array([r1(x) for x in a]),
        atol=1e-10,
    )
    s, c = np.sin(a), np.cos(a)
    velocity = np.stack((f1 * t, (f2 * s - f3 * (1 - c)) / p, (f2 * (1 - c) + f3 * s) / p), axis=1) / mass
    position = (
        np.stack(
            (
                f1 * t**2 / 2,
                (f2 * (1 - c) - f3 * (a - s)) / p**2,
                (f2 * (a - s) + f3 * (1 - c)) / p**2,
            ),
            axis=1,
        )
        / mass
    )
    np.testing.assert_allclose(out[:, 6:9], velocity, atol=1e-10)
    np.testing.assert_allclose(out[:, 9:12], position, atol=1e-9)
    with pytest.raises(ModelError, match="quaternion") as info:
        truth.propagate_schedule(state0, body, [(0.0, 8.0, load)], t, kinematics="euler").stack()
    # The singularity limit (89 deg) is reached at t = 89 deg / p.
    assert f"t = {np.radians(89.0) / p:.6g} s" in str(info.value)


def test_euler_rejects_initial_state_at_singularity():
    state0 = (0.0, 0.0, 1.0, np.radians(90.0)) + (0.0,) * 8
    with pytest.raises(ModelError, match="kinematics='quaternion'"):
        truth.propagate_schedule(state0, REF_BODY, [(0.0, 1.0, ZERO_LOAD)], [0.0, 1.0]).stack()


# ---------------------------------------------------------------------------
# Segments
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("kinematics", truth.KINEMATICS)
def test_two_equal_segments_equal_one(kinematics):
    t = np.linspace(0.0, 60.0, 61)
    one = truth.propagate_schedule(REF_STATE, REF_BODY, [(0.0, 60.0, REF_LOAD)], t, kinematics=kinematics).stack()
    two = truth.propagate_schedule(
        REF_STATE,
        REF_BODY,
        [(0.0, 23.7, REF_LOAD), (23.7, 60.0, REF_LOAD)],
        t,
        kinematics=kinematics,
    ).stack()
    scale = np.maximum(np.max(np.abs(one), axis=0), 1.0)
    # Different step sequences: agreement at the integration tolerance.
    assert np.max(np.abs(one - two) / scale) < 1e-9


def test_segment_restart_is_exact_at_load_switch():
    """A torque switched on at t = 10 s: the chained result equals two separate
    integrations, the second started from the first's end state."""
    t1 = np.linspace(0.0, 10.0, 11)
    t2 = np.linspace(10.0, 30.0, 21)
    load_b = (0.5, 0.2, 0.01, 0.0, 0.0, 50.0)
    chained = truth.propagate_schedule(
        REF_STATE,
        REF_BODY,
        [(0.0, 10.0, REF_LOAD), (10.0, 30.0, load_b)],
        np.concatenate((t1, t2[1:])),
    ).stack()
    first = truth.propagate_schedule(REF_STATE, REF_BODY, [(0.0, 10.0, REF_LOAD)], t1).stack()
    second = truth.propagate_schedule(first[-1], REF_BODY, [(10.0, 30.0, load_b)], t2).stack()
    np.testing.assert_allclose(chained[:11], first, rtol=0, atol=1e-13)
    np.testing.assert_allclose(chained[10:], second, rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------------------
# Closed-form special cases
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "body",
    [
        (10.0, 10.0, 16.0, 1.5, 100.0),  # oblate: Omega = 1.35 rad/s
        (16.0, 16.0, 10.0, 0.0, 100.0),  # prolate: Omega = -0.75 rad/s
        (10.0, 10.0, 16.0, -20.0, 100.0),  # negative momentum: Omega = -0.8 rad/s
    ],
)
@pytest.mark.parametrize("kinematics", truth.KINEMATICS)
def test_axisymmetric_torque_free_rates(body, kinematics):
    """D1 = D2, M = 0: r' = 0 exactly, so seed eq. (1) is linear in (p, q):
    p' = -a q, q' = a p with a = ((D3 - D1) r0 + lam)/D1, i.e.
    (p + i q)' = i a (p + i q) and p + i q = (p0 + i q0) e^{i Omega t}, Omega = a."""
    d1, _d2, d3, lam, _m = body
    r0 = 2.0
    omega = ((d3 - d1) * r0 + lam) / d1
    state0 = (0.01, -0.005, r0, 0.02, -0.01, 0.0) + (0.0,) * 6
    t = np.linspace(0.0, 60.0, 121)
    out = truth.propagate_schedule(
        state0, body, [(0.0, 60.0, (0, 0, 0, 0.3, -0.2, 50.0))], t, rtol=1e-12, atol=1e-14, kinematics=kinematics
    ).stack()
    expected = (0.01 - 0.005j) * np.exp(1j * omega * t)
    # Relative to |p0 + i q0|; measured <= 9e-12 (phase error accumulates over 60 s).
    error = np.abs(out[:, 0] + 1j * out[:, 1] - expected) / abs(0.01 - 0.005j)
    assert np.max(error) < 1e-10
    np.testing.assert_allclose(out[:, 2], r0, rtol=1e-14)


@pytest.mark.parametrize("kinematics", truth.KINEMATICS)
def test_pure_spin_translation_and_axial_torque(kinematics):
    """p = q = psi = phi = 0 stays so for any D1, D2 and M1 = M2 = 0.  With an
    axial torque M3, r = r0 + M3 t/D3 and theta = theta0 + r0 t + M3 t^2/(2 D3);
    for M3 = 0 the transverse velocity is
    w = w0 + e^{i theta0} f (e^{i r0 t} - 1)/(i r0 m), and v3 = v30 + f3 t/m."""
    body = (10.0, 12.0, 16.0, 0.8, 100.0)
    r0, theta0, mass = 2.0, 0.4, body[4]
    f = 0.3 - 0.2j
    f3 = 50.0
    w0, v30, xi0, x30 = 0.1 - 0.3j, 2.0, 5.0 + 1.0j, -3.0
    state0 = (0.0, 0.0, r0, 0.0, 0.0, theta0, w0.real, w0.imag, v30, xi0.real, xi0.imag, x30)
    t = np.linspace(0.0, 30.0, 61)
    out = truth.propagate_schedule(
        state0, body, [(0.0, 30.0, (0, 0, 0, f.real, f.imag, f3))], t, rtol=1e-12, atol=1e-14, kinematics=kinematics
    ).stack()
    k = np.exp(1j * theta0) * f / (1j * r0 * mass)
    w = w0 + k * (np.exp(1j * r0 * t) - 1)
    xi = xi0 + w0 * t + k * ((np.exp(1j * r0 * t) - 1) / (1j * r0) - t)
    np.testing.assert_allclose(out[:, 6] + 1j * out[:, 7], w, rtol=0, atol=1e-11)
    np.testing.assert_allclose(out[:, 8], v30 + f3 * t / mass, rtol=1e-12)
    np.testing.assert_allclose(out[:, 9] + 1j * out[:, 10], xi, rtol=0, atol=1e-10)
    np.testing.assert_allclose(out[:, 11], x30 + v30 * t + f3 * t**2 / (2 * mass), rtol=1e-12)
    np.testing.assert_allclose(out[:, 5], theta0 + r0 * t, rtol=1e-12)

    m3 = 0.4
    out = truth.propagate_schedule(
        state0, body, [(0.0, 30.0, (0, 0, m3, 0, 0, 0))], t, rtol=1e-12, atol=1e-14, kinematics=kinematics
    ).stack()
    np.testing.assert_allclose(out[:, 2], r0 + m3 * t / body[2], rtol=1e-12)
    np.testing.assert_allclose(out[:, 5], theta0 + r0 * t + m3 * t**2 / (2 * body[2]), rtol=1e-11)
    np.testing.assert_allclose(out[:, [0, 1, 3, 4]], 0.0, atol=1e-15)


# ---------------------------------------------------------------------------
# Argument checking
# ---------------------------------------------------------------------------

GOOD = {
    "state0": REF_STATE,
    "body": REF_BODY,
    "schedule": [(0.0, 1.0, REF_LOAD)],
    "t": [0.0, 0.5, 1.0],
}


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("state0", REF_STATE[:11], "state0"),
        ("state0", (np.nan,) + REF_STATE[1:], "state0: must be finite"),
        ("body", (10.0, 10.0, -16.0, 1.5, 100.0), "body: inertias"),
        ("body", (10.0, 10.0, 16.0, 1.5, 0.0), "body: mass"),
        ("schedule", [], "schedule"),
        ("schedule", [(0.0, 1.0, REF_LOAD[:5])], r"schedule\[0\] load"),
        ("schedule", [(1.0, 1.0, REF_LOAD)], r"schedule\[0\]"),
        ("schedule", [(0.0, 0.5, REF_LOAD), (0.6, 1.0, REF_LOAD)], "contiguous"),
        ("t", [0.0, 2.0], "t: must lie within"),
        ("t", [0.5, 0.2], "t: must be sorted"),
        ("t", [], "t"),
    ],
)
def test_bad_arguments_name_the_argument(name, value, message):
    kwargs = dict(GOOD, **{name: value})
    with pytest.raises(ModelError, match=message):
        truth.propagate_schedule(kwargs["state0"], kwargs["body"], kwargs["schedule"], kwargs["t"]).stack()


@pytest.mark.parametrize(
    ("option", "value"),
    [("rtol", 0.0), ("atol", -1.0), ("method", "Euler"), ("kinematics", "rodrigues")],
)
def test_bad_options_name_the_option(option, value):
    with pytest.raises(ModelError, match=option) as info:
        truth.propagate_schedule(*GOOD.values(), **{option: value}).stack()
    assert isinstance(info.value, (SpinaxisError, ValueError))


def test_solver_failure_is_reported_with_its_message(monkeypatch):
    """A failed solve_ivp (status -1) must not pass silently."""
    real_solve_ivp = truth.solve_ivp

    def failing(*args, **kwargs):
        sol = real_solve_ivp(*args, **kwargs)
        sol.status = -1
        sol.message = "Required step size is less than spacing between numbers."
        return sol

    monkeypatch.setattr(truth, "solve_ivp", failing)
    with pytest.raises(ModelError, match="solve_ivp failed.*Required step size"):
        truth.propagate_schedule(*GOOD.values()).stack()
