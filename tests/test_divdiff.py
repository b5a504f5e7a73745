"""Divided differences of the exponential (spinaxis.divdiff) against mpmath.

The reference is the definition: the divided-difference recursion, with
``e[z^(k+1)] = t^k e^{z t} / k!`` for coincident nodes, in 200-digit
arithmetic on the exact binary values of the double-precision nodes.  The
reference is itself checked against a second, independent formula (Opitz:
the corner of the matrix exponential of the bidiagonal node matrix, mpmath's
``expm`` at 50 digits).

Errors are measured against the natural size of a divided difference of
``e^{z t}`` over ``n`` nodes, ``|t|^(n-1) / (n-1)! * max(1, max_j |e^{z_j t}|)``
(Hermite-Genocchi: the divided difference is the mean of ``t^(n-1) e^{z t}``
over the simplex of the nodes, so it never exceeds that for nodes on the
imaginary axis).  Tolerances are stated per test.

Nodes and cases are those of docs/theory/seed-model.md (via the seven node keys of
``spinaxis.analytic``): resonance ``Omega = r0``, no spin, ``Omega -> 0``,
their near neighbours, repeated nodes with multiplicity, and seeded random
nodes.  Every evaluation branch is exercised and seen to run: the residue
formula, the Taylor series of a combination, and the Opitz matrix
exponential (with and without squarings).
"""

from __future__ import annotations

import concurrent.futures
import math
import threading

import casadi as ca
import mpmath as mp
import numpy as np
import pytest

from spinaxis import backend as bk
from spinaxis import divdiff
from spinaxis.divdiff import SEPARATION, SERIES_RADIUS, ExpBasis, dd_exp
from spinaxis.errors import ModelError, SpinaxisError

#: Largest error of dd_exp, relative to the size of the divided difference.
DD_TOL = 1e-13
#: Largest error of an ExpBasis combination, relative to the summed sizes of its terms.
COMBO_TOL = 1e-13
#: Agreement of the two mpmath references (digits well beyond double).
REFERENCE_TOL = 1e-40


# --------------------------------------------------------------------------
# the references
# --------------------------------------------------------------------------


def reference_dd(nodes, t, dps=200):
    """``e[nodes](t)`` by the divided-difference recursion in ``dps`` digits.

    ``nodes`` is a sequence of ``(z, multiplicity)``; equal values (given as
    separate entries or with a multiplicity) use the confluent rule
    ``e[z^(k+1)] = t^k e^{z t} / k!``.  Returns an mpmath complex.
    """
    with mp.workdps(dps):
        zs = []
        for z, m in nodes:
            zs += [mp.mpc(complex(z))] * int(m)
        zs.sort(key=lambda z: (z.real, z.imag))  # equal nodes side by side
        tt = mp.mpf(float(t))
        n = len(zs)
        table = [mp.exp(z * tt) for z in zs]
        for k in range(1, n):
            table = [
                tt**k * mp.exp(zs[i] * tt) / mp.factorial(k)
                if zs[i] == zs[i + k]
                else (table[i + 1] - table[i]) / (zs[i + k] - zs[i])
                for i in range(n - k)
            ]
        return +table[0]


def opitz_reference(nodes, t, dps=50):
    """``e[nodes](t) = expm(t T)[0, n-1]`` with ``T = diag(z) + superdiag(1)``."""
    with mp.workdps(dps):
        zs = [mp.mpc(complex(z)) for z, m in nodes for _ in range(int(m))]
        n = len(zs)
        T = mp.matrix(n, n)
        for i, z in enumerate(zs):
            T[i, i] = z * mp.mpf(float(t))
            if i + 1 < n:
                T[i, i + 1] = mp.mpf(float(t))
        # T = t (diag(z) + superdiag(1)): expm(T) is f(diag(z) + superdiag(1))
        # for f(z) = e^{z t}, whose corner is the divided difference of f.
        return mp.expm(T)[0, n - 1]


def size_of(nodes, t):
    """Natural size of ``e[nodes](t)`` (module notes)."""
    n = sum(int(m) for _, m in nodes)
    growth = max(abs(np.exp(complex(z) * t)) for z, _ in nodes)
    return abs(t) ** (n - 1) / math.factorial(n - 1) * max(1.0, growth)


def dd_error(nodes, t):
    """|dd_exp - reference| / size, for one scalar time."""
    got = complex(np.asarray(dd_exp(nodes, t)))
    return abs(got - complex(reference_dd(nodes, t))) / size_of(nodes, t)


def node_values(r0, omega):
    """The seven nodes of spinaxis.analytic (its module notes, "The nodes")."""
    return {
        "0": 0.0,
        "R": 1j * r0,
        "P": 1j * (r0 + omega),
        "M": 1j * (r0 - omega),
        "+": 1j * omega,
        "-": -1j * omega,
        "-R": -1j * r0,
    }


#: Divided differences the closed form evaluates (rates, Lambda and its two
#: integrals, and the axial terms), as node-key specs.
CLOSED_FORM_SPECS = [
    [("+", 1), ("-", 1)],
    [("+", 1), ("-", 1), ("0", 1)],
    [("R", 1), ("0", 1)],
    [("P", 1), ("M", 1), ("0", 2)],
    [("P", 1), ("M", 1), ("R", 1), ("0", 3)],
    [("R", 1), ("0", 2)],
    [("-R", 1), ("0", 2)],
    [("+", 1), ("-", 1), ("-R", 1), ("0", 1)],
    [("+", 1), ("-", 1), ("-R", 1), ("0", 3)],
]

TIMES = (1e-4, 0.3, 2.0, 17.0, 60.0)


# --------------------------------------------------------------------------
# the reference itself
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "nodes",
    [
        [(1j, 1), (0.0, 1)],
        [(2j, 1), (-2j, 1), (0.0, 3)],
        [(0.5j, 3), (0.0, 2)],
        [(1j + 0.3, 2), (1j + 0.3 + 1e-7, 1), (-0.2j, 1)],
    ],
)
@pytest.mark.parametrize("t", [0.7, 6.0])
def test_the_recursion_reference_agrees_with_the_opitz_matrix_exponential(nodes, t):
    """Two independent high-precision formulas of the same divided difference."""
    a = reference_dd(nodes, t)
    b = opitz_reference(nodes, t)
    assert abs(a - b) <= REFERENCE_TOL * size_of(nodes, t)


def test_the_reference_reproduces_known_closed_forms():
    """phi_1(w, t) = (e^{iwt} - 1)/(iw), phi_2(0, t) = t^2/2 and
    e[z^m] = t^(m-1) e^{zt} / (m-1)! (the seed model's phi_k, docs/theory/seed-model.md,
    eq. (eq-phi-k))."""
    w, t = 1.3, 2.5
    with mp.workdps(60):
        iw, tt = mp.mpc(0, w), mp.mpf(t)
        assert abs(reference_dd([(1j * w, 1), (0.0, 1)], t) - (mp.exp(iw * tt) - 1) / iw) < 1e-45
        assert abs(reference_dd([(0.0, 3)], t) - tt**2 / 2) < 1e-45
        assert abs(reference_dd([(0.4j, 4)], t) - tt**3 * mp.exp(mp.mpc(0, 0.4) * tt) / 6) < 1e-45


# --------------------------------------------------------------------------
# dd_exp at the seed model's singular cases and their neighbours
# --------------------------------------------------------------------------

#: (name, r0 rad/s, Omega rad/s): the cases of docs/theory/seed-model.md, "The
#: cases a real implementation must survive", as coalescing nodes, with near
#: neighbours.
SINGULAR_NODES = [
    ("well separated", 2.0, 1.35),
    ("resonance Omega = r0", 2.0, 2.0),
    ("near resonance 1e-12", 2.0, 2.0 + 1e-12),
    ("near resonance 1e-8", 2.0, 2.0 + 1e-8),
    ("near resonance 1e-4", 2.0, 2.0 + 1e-4),
    ("near resonance 1e-1", 2.0, 2.1),
    ("negative spin resonance", -2.0, 2.0),
    ("no spin", 0.0, 1.35),
    ("tiny spin", 1e-9, 1.35),
    ("zero nutation frequency", 2.0, 0.0),
    ("Omega 1e-9", 2.0, 1e-9),
    ("Omega 1e-5", 2.0, 1e-5),
    ("no spin and Omega 0", 0.0, 0.0),
    ("unstable, imaginary Omega", 2.0, 0.4j),
]


@pytest.mark.parametrize("name,r0,omega", SINGULAR_NODES, ids=[c[0] for c in SINGULAR_NODES])
def test_dd_exp_matches_mpmath_at_coalescing_and_near_coalescing_nodes(name, r0, omega):
    """Every divided difference of the closed form, every time: error below
    DD_TOL of its size."""
    z = node_values(r0, omega)
    worst = 0.0
    for spec in CLOSED_FORM_SPECS:
        nodes = [(z[k], m) for k, m in spec]
        for t in TIMES:
            worst = max(worst, dd_error(nodes, t))
    assert worst < DD_TOL, worst


@pytest.mark.parametrize(
    "nodes",
    [
        [(0.0, 1)],
        [(0.0, 5)],
        [(0.5j, 3), (0.0, 2)],
        [(1j, 2), (-1j, 2), (0.0, 3)],
        [(2j, 4), (2j + 1e-10, 1)],
        [(-0.3 + 1j, 3), (0.1, 2)],
    ],
    ids=["one zero", "zero x5", "0.5i x3, 0 x2", "+-i x2, 0 x3", "2i x4 and a neighbour", "off the axis"],
)
def test_dd_exp_with_repeated_nodes(nodes):
    """Multiplicities: the confluent divided difference, exact for the
    residue formula and handled by the robust branch when entries meet."""
    worst = max(dd_error(nodes, t) for t in TIMES)
    assert worst < DD_TOL, worst


def test_dd_exp_of_one_repeated_node_is_the_confluent_formula():
    """e[z^m](t) = t^(m-1) e^{z t} / (m-1)!, to 1e-14 relative."""
    t = np.linspace(0.0, 30.0, 61)
    for z in (0.0, 0.7j, -1.1j, -0.05 + 0.3j):
        for m in (1, 2, 3, 5):
            expected = t ** (m - 1) * np.exp(z * t) / math.factorial(m - 1)
            got = dd_exp([(z, m)], t)
            np.testing.assert_allclose(got, expected, rtol=1e-14, atol=1e-300)


def test_dd_exp_on_seeded_random_nodes():
    """Random multisets (imaginary nodes, some off the axis, some pushed to
    within 1e-13 ... 1e-1 of another node), random multiplicities and times."""
    rng = np.random.default_rng(20240611)
    worst = 0.0
    for _ in range(150):
        count = int(rng.integers(1, 5))
        zs = list(1j * rng.uniform(-4.0, 4.0, count))
        if rng.random() < 0.3:
            zs[0] = zs[0] + rng.uniform(-0.1, 0.1)
        if count > 1 and rng.random() < 0.6:
            zs[1] = zs[0] + 10.0 ** rng.uniform(-13, -1) * np.exp(1j * rng.uniform(0, 2 * np.pi))
        nodes = [(z, int(rng.integers(1, 4))) for z in zs]
        t = float(10.0 ** rng.uniform(-3, 1.6))
        worst = max(worst, dd_error(nodes, t))
    assert worst < DD_TOL, worst


# --------------------------------------------------------------------------
# dd_exp: which branch runs
# --------------------------------------------------------------------------


class Spy:
    """Counts the calls of a module function and forwards them."""

    def __init__(self, monkeypatch, name):
        self.calls = []
        self.original = getattr(divdiff, name)
        monkeypatch.setattr(divdiff, name, self)

    def __call__(self, *args, **kwargs):
        self.calls.append(args)
        return self.original(*args, **kwargs)


def test_dd_exp_uses_the_residue_formula_for_separated_nodes(monkeypatch):
    robust = Spy(monkeypatch, "_robust")
    nodes = [(2j, 1), (-1j, 1), (0.0, 2)]
    t = np.linspace(SEPARATION, 20.0, 9)  # every pair at least 1 rad/s apart: |dz| t >= SEPARATION
    got = dd_exp(nodes, t)
    assert not robust.calls
    for k, tk in enumerate(t):
        assert abs(got[k] - complex(reference_dd(nodes, tk))) < DD_TOL * size_of(nodes, tk)


def test_dd_exp_uses_the_robust_branch_only_where_nodes_are_close(monkeypatch):
    robust = Spy(monkeypatch, "_robust")
    nodes = [(2j, 1), (2j + 1e-6, 1), (0.0, 1)]
    t = np.array([0.5, 5.0, 1e5, 3e6])  # |dz| t = 5e-7, 5e-6, 0.1 (close) and 3 (separated)
    got = dd_exp(nodes, t)
    assert len(robust.calls) == 1
    assert robust.calls[0][2].shape == (3,)  # only the three close elements
    for k, tk in enumerate(t):
        assert abs(got[k] - complex(reference_dd(nodes, tk))) < DD_TOL * size_of(nodes, tk)


def test_the_opitz_branch_is_accurate_with_and_without_squarings(monkeypatch):
    """The robust branch scales t by 2^-s until the node spread is within its
    Taylor radius: s = 0 for a small spread, s > 0 for a large one."""
    opitz = Spy(monkeypatch, "_opitz")
    small = [(0.1j, 1), (0.1j, 1), (0.0, 1)]
    large = [(3j, 1), (3j + 1e-9, 1), (-2j, 2)]
    for nodes, t in ((small, 1.0), (large, 40.0)):
        assert dd_error(nodes, t) < DD_TOL
    squarings = [call[2] for call in opitz.calls]
    assert squarings[0] == 0 and squarings[-1] > 0


# --------------------------------------------------------------------------
# ExpBasis.combo: linear combinations over shared nodes
# --------------------------------------------------------------------------


def closed_form_combination(rng):
    """Random complex coefficients on the closed form's divided differences."""
    return [(complex(*rng.normal(size=2)), spec) for spec in CLOSED_FORM_SPECS]


def combo_reference(terms, z, t):
    """sum_i coef_i e[nodes_i](t) in high precision, and the summed sizes."""
    value = mp.mpc(0)
    size = 0.0
    for coef, spec in terms:
        nodes = [(z[k], m) for k, m in spec]
        value += mp.mpc(coef) * reference_dd(nodes, t)
        size += abs(coef) * size_of(nodes, t)
    return complex(value), size


@pytest.mark.parametrize("name,r0,omega", SINGULAR_NODES, ids=[c[0] for c in SINGULAR_NODES])
def test_combo_matches_mpmath_on_a_time_axis(name, r0, omega):
    """A time axis starting at 0, as the closed form evaluates it: error
    below COMBO_TOL of the summed sizes at the end of the axis (the scale of
    the motion over the call, see ExpBasis._horizon)."""
    rng = np.random.default_rng(7)
    z = node_values(r0, omega)
    t = np.concatenate(([0.0, 1e-6, 1e-3, 0.05], np.linspace(0.5, 30.0, 12)))
    terms = closed_form_combination(rng)
    got = ExpBasis(z, t).combo(terms)
    _, horizon_size = combo_reference(terms, z, t[-1])
    for k, tk in enumerate(t):
        expected, _ = combo_reference(terms, z, tk)
        assert abs(got[k] - expected) < COMBO_TOL * horizon_size, (k, tk)


@pytest.mark.parametrize("name,r0,omega", SINGULAR_NODES, ids=[c[0] for c in SINGULAR_NODES])
def test_combo_matches_mpmath_at_single_times(name, r0, omega):
    """Scalar times (the final state of a segment): error below COMBO_TOL of
    the summed sizes at that time."""
    rng = np.random.default_rng(8)
    z = node_values(r0, omega)
    terms = closed_form_combination(rng)
    for t in TIMES:
        got = complex(np.asarray(ExpBasis(z, t).combo(terms)))
        expected, size = combo_reference(terms, z, t)
        assert abs(got - expected) < COMBO_TOL * size, t


@pytest.mark.parametrize("name,r0,omega", SINGULAR_NODES, ids=[c[0] for c in SINGULAR_NODES])
def test_scalar_combinations_equal_the_general_path_and_are_computed_once(name, r0, omega, monkeypatch):
    """Scalar nodes at a scalar time take the divided differences one by one
    from a shared cache: the same values as the general path (one-element
    arrays, which do not take it) to 1e-14 of the summed sizes, and a second
    combination over the same nodes and time, with other coefficients,
    computes no divided difference again."""
    monkeypatch.setattr(divdiff, "_SCALAR_CACHE", {})
    computed = []
    original = ExpBasis._combo_one
    monkeypatch.setattr(ExpBasis, "_combo_one", lambda self, spec: computed.append(spec) or original(self, spec))
    rng = np.random.default_rng(11)
    z = node_values(r0, omega)
    terms = closed_form_combination(rng)
    for t in TIMES:
        computed.clear()
        got = complex(np.asarray(ExpBasis(z, t).combo(terms)))
        general = complex(ExpBasis({k: np.atleast_1d(v) for k, v in z.items()}, np.atleast_1d(t)).combo(terms)[0])
        _, size = combo_reference(terms, z, t)
        assert abs(got - general) < 1e-14 * size, t
        assert 0 < len(computed) <= len(terms)
        computed.clear()
        other = [(2.0 * coef - 1.0, spec) for coef, spec in terms]
        again = complex(np.asarray(ExpBasis(z, t).combo(other)))
        assert not computed, t
        expected, size = combo_reference(other, z, t)
        assert abs(again - expected) < COMBO_TOL * size, t


def test_combo_runs_each_branch(monkeypatch):
    """Residues where the nodes are apart on the scale of the horizon, the
    Taylor series of the combination where they are close and t is short,
    the Opitz form where they are close and t is long."""
    series = Spy(monkeypatch, "_homogeneous_prefix")
    robust = Spy(monkeypatch, "_robust")
    rng = np.random.default_rng(9)
    terms = closed_form_combination(rng)

    apart = node_values(2.0, 1.35)
    ExpBasis(apart, np.linspace(0.0, 30.0, 7)).combo(terms)
    assert not series.calls and not robust.calls

    resonance = node_values(2.0, 2.0)  # "M" = "0", "-" = "-R"
    spread = max(abs(v - np.mean(list(resonance.values()))) for v in resonance.values())
    short = SERIES_RADIUS / spread / 2
    ExpBasis(resonance, np.array([0.0, short])).combo(terms)
    assert series.calls and not robust.calls

    long = 20.0 * SERIES_RADIUS / spread
    values = ExpBasis(resonance, np.array([long])).combo(terms)
    assert robust.calls
    expected, size = combo_reference(terms, resonance, long)
    assert abs(values[0] - expected) < COMBO_TOL * size


def test_combo_over_parameter_arrays_equals_one_by_one():
    """Nodes as arrays (one body per column) broadcast with a time column;
    each column equals the scalar-node evaluation to 1e-14 of its size,
    including columns at resonance."""
    rng = np.random.default_rng(10)
    omegas = np.array([1.35, 2.0, 2.0 + 1e-9, 0.0, 3.1])
    r0 = 2.0
    z = {k: np.asarray(v) for k, v in node_values(r0, omegas).items()}
    z["0"] = 0.0
    t = np.linspace(0.0, 20.0, 9)[:, None]
    terms = closed_form_combination(rng)
    whole = ExpBasis(z, t).combo(terms)
    assert whole.shape == (9, omegas.size)
    for j, omega in enumerate(omegas):
        one = ExpBasis(node_values(r0, omega), t[:, 0]).combo(terms)
        scale = max(np.max(np.abs(one)), 1.0)
        np.testing.assert_allclose(whole[:, j], one, rtol=0, atol=1e-14 * scale)


def test_phasors_follow_their_derive_rules():
    """A derived phasor (product, reciprocal) equals e^{z t} of its node."""
    z = node_values(2.0, 1.35)
    t = np.linspace(0.0, 10.0, 5)
    derive = {"P": ("mul", "R", "+"), "M": ("mul", "R", "-"), "-": ("inv", "+"), "-R": ("inv", "R")}
    basis = ExpBasis(z, t, derive=derive)
    for key, value in z.items():
        np.testing.assert_allclose(basis.phasor(key), np.exp(value * t), rtol=0, atol=1e-14)


# --------------------------------------------------------------------------
# CasADi: the same divided differences with a symbolic time
# --------------------------------------------------------------------------

CASADI_CASES = [
    ("separated", [(1.35j, 1), (-1.35j, 1), (0.0, 2)]),
    ("resonance", [(0.0, 1), (-2j, 1), (0.0, 2)]),
    ("near resonance", [(1e-7j, 1), (-2j, 1), (0.0, 1)]),
    ("repeated", [(0.5j, 3), (0.0, 2)]),
    ("unstable", [(0.4 + 2j, 1), (-0.4 + 2j, 1), (0.0, 1)]),
]


@pytest.mark.parametrize("name,nodes", CASADI_CASES, ids=[c[0] for c in CASADI_CASES])
def test_casadi_dd_exp_with_symbolic_time_equals_numpy(name, nodes):
    """dd_exp on an SX time, wrapped in a casadi.Function and evaluated,
    equals the numpy evaluation to 1e-12 of the size (both if_else branches
    are built; the selected one is the numpy one's equal)."""
    ts = ca.SX.sym("t")
    value = dd_exp(nodes, ts, t_max=60.0)
    assert isinstance(value, bk.Cplx)
    fn = ca.Function("dd", [ts], [value.re, value.im])
    for t in (0.0, 1e-4, 0.3, 2.0, 17.0, 60.0):
        re, im = (float(x) for x in fn(t))
        expected = complex(np.asarray(dd_exp(nodes, t)))
        assert abs(complex(re, im) - expected) <= 1e-12 * size_of(nodes, max(t, 1e-300))


def test_casadi_time_derivative_drops_a_zero_node_at_resonance():
    """d/dt e[Z, 0](t) = e[Z](t) (rule (a) of spinaxis.analytic read
    backwards).  At resonance the node i (r0 - Omega) is 0 too; the CasADi
    jacobian of both if_else branches stays finite and equals the numpy
    divided difference with one zero fewer, to 1e-12."""
    resonance = [(0.0, 1), (-2j, 1), (0.0, 2)]  # e[M, -, 0, 0] with M = 0
    fewer = [(0.0, 1), (-2j, 1), (0.0, 1)]
    ts = ca.SX.sym("t")
    value = dd_exp(resonance, ts, t_max=60.0)
    grad = ca.Function("g", [ts], [ca.jacobian(value.re, ts), ca.jacobian(value.im, ts)])
    for t in (0.0, 0.5, 9.0, 60.0):
        d_re, d_im = (float(x) for x in grad(t))
        expected = complex(np.asarray(dd_exp(fewer, t)))
        assert abs(complex(d_re, d_im) - expected) <= 1e-12 * max(size_of(fewer, t), 1.0)


# --------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------


def test_bad_multiplicity_is_a_model_error():
    with pytest.raises(ModelError, match="multiplicity"):
        dd_exp([(1j, 0)], 1.0)
    assert issubclass(ModelError, SpinaxisError)


def test_symbolic_time_needs_a_bound():
    with pytest.raises(ModelError, match="t_max"):
        dd_exp([(1j, 1), (0.0, 1)], ca.SX.sym("t"))


def test_symbolic_nodes_are_refused():
    with pytest.raises(ModelError, match="numbers"):
        dd_exp([(ca.SX.sym("z"), 1), (0.0, 1)], 1.0)


def test_separation_is_the_documented_threshold():
    """The residue formula is trusted from |dz| t = SEPARATION on."""
    assert SEPARATION == pytest.approx(1.5)


@pytest.mark.parametrize("node", [complex(0.0, math.inf), 1e309j, complex(1e300, 1e300)])
def test_nodes_that_overflow_give_a_non_finite_result_not_an_overflow_error(node):
    # |z - mean| t is infinite: its squaring count, an integer cast of infinity, was meaningless
    # and raised OverflowError in the Taylor step; the result is not finite, for the caller to refuse.
    with np.errstate(all="ignore"):
        out = dd_exp([(node, 1), (0.0, 2)], np.array([1.0, 10.0]))
    assert not np.any(np.isfinite(out))
    assert divdiff._squarings_for(np.array([math.inf, 0.4, 1.0])).tolist() == [0, 0, 1]


class _EvictedAfterCheck(dict):
    """The shared spec cache, emptied by another thread right after each membership test."""

    def __contains__(self, key):
        found = super().__contains__(key)
        evictor = threading.Thread(target=self.clear)
        evictor.start()
        evictor.join()
        return found


def test_the_shared_spec_cache_survives_an_eviction_by_another_thread(monkeypatch):
    # The closed form evaluates its blocks on a ThreadPoolExecutor (spinaxis.analytic); a check
    # ("key in cache") then a read ("cache[key]") raised KeyError when another thread cleared the
    # cache in between.  The eviction is forced at that moment, on every lookup.
    monkeypatch.setattr(divdiff, "_SPEC_CACHE", _EvictedAfterCheck())
    monkeypatch.setattr(divdiff, "_SPEC_CACHE_SIZE", 2)
    t = np.linspace(0.0, 3.0, 7)
    terms = [(1.0, [("W", 1), ("0", 1)]), (0.5, [("V", 1), ("0", 2)]), (2.0, [("W", 1), ("V", 1)])]

    def combo(k):
        w = 1.0 + 0.25 * (k % 3)
        return ExpBasis({"0": 0.0, "W": 1j * w, "V": 1j * (w + 2.0)}, t).combo(terms)

    expected = [combo(k) for k in range(3)]  # fills the cache
    with concurrent.futures.ThreadPoolExecutor(4) as pool:
        results = list(pool.map(combo, range(48)))
    for k, got in enumerate(results):
        np.testing.assert_array_equal(got, expected[k % 3])
