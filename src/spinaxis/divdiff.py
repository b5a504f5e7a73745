r"""Divided differences of the exponential, stable at coalescing nodes.

Every term of the closed-form solution (docs/theory/seed-model.md, "The
small-angle closed forms") is a
k-fold integral of exponentials.  A convolution of exponentials is a divided
difference of :math:`z \mapsto e^{z t}`:

.. math::

    (e^{z_1 t} * e^{z_2 t} * \dots * e^{z_n t})(t) = e^{(\cdot) t}[z_1, \dots, z_n],

so the seed model's ``phi_k(w, t)`` (docs/theory/seed-model.md,
eq. (eq-phi-k)) is ``DD[i w, 0, ..., 0]`` (k zeros) and its divided
difference ``(phi_1(w - r0, t) - phi_1(-r0, t)) / (i w)``
(eq. (eq-axial-divided-difference)) is ``DD[i w - i r0, -i r0, 0]``.  The
singular cases of the seed model (resonance
Omega = r0, no spin, Omega -> 0) are exactly the cases where two nodes
coalesce; the divided difference itself stays an entire function of the nodes.

Three evaluations are combined:

* **direct**: the residue (partial-fraction) formula, exact for confluent
  nodes given with their multiplicity,

  .. math::

      e^{(\cdot) t}[z_1^{m_1}, \dots, z_n^{m_n}]
      = \sum_j \frac{1}{(m_j - 1)!} \frac{d^{m_j - 1}}{dz^{m_j - 1}}
        \left. \frac{e^{z t}}{\prod_{l \ne j} (z - z_l)^{m_l}} \right|_{z = z_j}.

  Its rounding error grows like ``1 / (|z_j - z_l| t)^k``, so it is used
  only where every pair of distinct nodes is separated by at least
  :data:`SEPARATION` / t.
* **series** (:class:`ExpBasis` only): where all nodes of a combination lie
  within :data:`SERIES_RADIUS` / t of their mean ``mu``, the Taylor series
  ``e^{mu t} sum_m h_m(z - mu) t^(m+n-1) / (m+n-1)!`` (``h_m`` the complete
  homogeneous polynomials of the shifted nodes), summed per power of t.
* **robust**: the Opitz identity ``DD[z_i..z_j] = expm(t T)[i, j]`` for the
  bidiagonal ``T = diag(z) + superdiag(1)``, by a Taylor series of the
  node-centred matrix and scaling and squaring.  Accurate for any nodes, and
  used only on the elements that need it.

numpy evaluates the series and robust forms only on the flagged elements;
CasADi evaluates the direct and robust forms and selects with ``if_else``
(both branches kept finite).
"""

from __future__ import annotations

from functools import cached_property
from math import factorial

import numpy as np

from . import backend as bk
from .errors import ModelError

__all__ = ["dd_exp", "ExpBasis", "SEPARATION"]

#: Smallest ``|z_j - z_l| * |t|`` at which the residue formula is trusted.
SEPARATION = 1.5
#: Largest |z - mean(z)| * t / 2^s in the Taylor step of the robust form.
_TAYLOR_RADIUS = 0.5
#: Taylor terms of the robust form; (0.5)^16 / 16! ~ 1e-18.
_TAYLOR_TERMS = 18


def dd_exp(nodes, t, *, t_max=None):
    r"""Divided difference of :math:`e^{z t}` over a multiset of nodes.

    Parameters
    ----------
    nodes : sequence of (z, m)
        Structurally distinct nodes ``z`` (complex scalars or arrays, rad/s,
        broadcast together and with ``t``; or :class:`spinaxis.backend.Cplx`
        CasADi pairs) with integer multiplicities ``m >= 1``.  Distinct
        entries may coincide numerically; that is the case this module
        exists for.
    t : float, ndarray or casadi.SX/MX
        Time, s.
    t_max : float, optional
        Upper bound of ``|t|``, needed only when ``t`` is a CasADi symbol (it
        fixes the number of squarings of the robust branch).

    Returns
    -------
    complex ndarray or Cplx
        ``DD[nodes](e^{z t})``, shape of the broadcast of nodes and ``t``.

    Raises
    ------
    ModelError
        A multiplicity below 1; symbolic nodes, array nodes with symbolic
        ``t``, or a symbolic ``t`` without ``t_max``.

    Notes
    -----
    For ``n`` nodes the result behaves like ``t^(n-1) / (n-1)!`` as all nodes
    tend to zero; e.g. ``dd_exp([(i w, 1), (0, k)], t)`` is the seed model's
    ``phi_k(w, t)`` (docs/theory/seed-model.md, eq. (eq-phi-k)).

    Examples
    --------
    Three coalesced zero nodes give ``t^2 / 2`` (the seed model's ``phi_2(0, t)``):

    >>> complex(dd_exp([(0.0, 3)], 2.0))
    (2+0j)

    and ``phi_1(1, pi) = (e^{i pi} - 1) / i = 2i``:

    >>> import numpy as np
    >>> complex(np.round(dd_exp([(1j, 1), (0.0, 1)], np.pi), 12))
    2j
    """
    zs = [z for z, _ in nodes]
    ms = [int(m) for _, m in nodes]
    if any(m < 1 for m in ms):
        raise ModelError(f"dd_exp: every node multiplicity must be >= 1 (got {ms})")
    if bk.any_casadi(t, *zs):
        return _dd_casadi(zs, ms, t, t_max)
    return _dd_numpy(zs, ms, t)


# --------------------------------------------------------------------------
# shared formulas (numpy complex arrays or Cplx pairs)
# --------------------------------------------------------------------------


def _node_residue(mj, inverses):
    """Residue coefficients of one node of multiplicity ``mj``.

    ``inverses`` lists ``(1 / (z_j - z_l), m_l)`` for the other nodes.
    ``prod_l (d_l + eps)^-m_l = prod_l d_l^-m_l * sum_k (-eps)^k h_k``, with
    ``h_k`` the complete homogeneous polynomials of the inverses (each
    repeated ``m_l`` times); the result is ``a[n]``, the coefficient of order
    ``mj - 1 - n`` divided by ``n!``."""
    lead = None
    h = [_ONE] + [0.0] * (mj - 1)
    for inv, ml in inverses:
        power = _power(inv, ml)
        lead = power if lead is None else lead * power
        for _ in range(ml):
            for k in range(1, mj):
                h[k] = h[k] + inv * h[k - 1]
    # Products by an exact 1.0 are left out: they change no bit, and on
    # arrays of cases each is a full pass (half the work of a simple node).
    out = []
    for n in range(mj):
        value = 1.0 if lead is None else lead
        if h[mj - 1 - n] is not _ONE:
            value = value * h[mj - 1 - n]
        factor = (-1.0) ** (mj - 1 - n) / factorial(n)
        out.append(value if factor == 1.0 else value * factor)
    return out


_ONE = 1.0  # the leading coefficient h_0 of _node_residue (an identity test skips its product)


def _residue_coefficients(zs, ms, guard=False):
    """Residue formula coefficients: DD = sum_j e^{z_j t} sum_n a[j][n] t^n.

    ``a[j][n]`` is the Taylor coefficient of order ``m_j - 1 - n`` of
    ``prod_{l != j} (z - z_l)^{-m_l}`` at ``z_j``, divided by ``n!``
    (:func:`_node_residue`).  Depends on the nodes only, not on t."""
    out = []
    for j, (zj, mj) in enumerate(zip(zs, ms)):
        inverses = []
        for k, (zl, ml) in enumerate(zip(zs, ms)):
            if k != j:
                delta = bk.safe_denominator(zj - zl, 1e-300) if guard else zj - zl
                inverses.append((1.0 / delta, ml))
        out.append(_node_residue(mj, inverses))
    return out


def _horner(coeffs, t):
    """sum_n coeffs[n] t^n."""
    acc = coeffs[-1]
    for c in reversed(coeffs[:-1]):
        acc = acc * t + c
    return acc


def _direct(zs, ms, t, guard=False):
    """Residue (partial-fraction) formula of DD[nodes](e^{z t})."""
    total = 0.0
    for zj, a in zip(zs, _residue_coefficients(zs, ms, guard)):
        total = total + bk.cexp(zj * t) * _horner(a, t)
    return total


def _power(x, n):
    out = x
    for _ in range(n - 1):
        out = out * x
    return out


def _expand(zs, ms):
    out = []
    for z, m in zip(zs, ms):
        out.extend([z] * m)
    return out


def _opitz(nodes, t, squarings):
    """Robust branch: DD[nodes](e^{z t}) = expm(t T)[0, n-1] with T the
    Opitz bidiagonal matrix, by a Taylor step at t / 2^s and s squarings.
    ``nodes`` is the expanded list (multiplicities repeated)."""
    n = len(nodes)
    mu = sum(nodes, 0.0) * (1.0 / n)
    ys = [z - mu for z in nodes]
    tau = t * (0.5**squarings)
    # E[i][j] = DD[y_i..y_j](e^{y tau}) by Taylor: sum_m tau^(m+d) h_m / (m+d)!
    E = [[None] * n for _ in range(n)]
    for i in range(n):
        E[i][i] = bk.cexp(ys[i] * tau)
        h = [1.0]
        yi_pow = 1.0
        for _ in range(_TAYLOR_TERMS):
            yi_pow = yi_pow * ys[i]
            h.append(yi_pow)
        for j in range(i + 1, n):
            d = j - i
            new = [1.0]
            for m in range(1, _TAYLOR_TERMS + 1):
                new.append(h[m] + ys[j] * new[m - 1])
            h = new
            acc = 0.0
            taupow = _power(tau, d) if d > 0 else 1.0
            for m in range(_TAYLOR_TERMS + 1):
                acc = acc + h[m] * (taupow / factorial(m + d))
                taupow = taupow * tau
            E[i][j] = acc
    for _ in range(squarings):
        E = [
            [sum((E[i][k] * E[k][j] for k in range(i, j + 1)), 0.0) if j >= i else None for j in range(n)]
            for i in range(n)
        ]
    return E[0][n - 1] * bk.cexp(mu * t)


def _squarings_for(radius_t):
    """Number of squarings s with radius_t / 2^s <= _TAYLOR_RADIUS.

    A radius that is not finite (nodes that overflowed) takes none: the
    result is then not finite either, and the caller refuses it, where an
    integer cast of infinity would give a meaningless count."""
    ratio = np.maximum(np.asarray(radius_t, dtype=float) / _TAYLOR_RADIUS, 1.0)
    return np.ceil(np.log2(np.where(np.isfinite(ratio), ratio, 1.0))).astype(int)


# --------------------------------------------------------------------------
# numpy: direct everywhere, robust only where flagged
# --------------------------------------------------------------------------


def _dd_numpy(zs, ms, t):
    zs = [np.asarray(z, dtype=complex) for z in zs]
    t = np.asarray(t, dtype=float)
    shape = np.broadcast_shapes(t.shape, *(z.shape for z in zs))
    abs_t = np.abs(t)
    with np.errstate(all="ignore"):
        out = np.asarray(_direct(zs, ms, t), dtype=complex)
        flag = ~np.isfinite(out)
        for j in range(len(zs)):
            for k in range(j + 1, len(zs)):
                flag = flag | (np.abs(zs[j] - zs[k]) * abs_t < SEPARATION)
    flag = np.broadcast_to(flag, shape).ravel()
    if not flag.any():
        return np.broadcast_to(out, shape)
    out = np.array(np.broadcast_to(out, shape), dtype=complex)
    out[flag.reshape(shape)] = _robust([_take(z, shape, flag) for z in zs], ms, _take(t, shape, flag))
    return out


def _take(x, shape, flag):
    """Elements of ``x`` broadcast to ``shape`` where the raveled ``flag``
    is set, without materialising the broadcast."""
    x = np.asarray(x)
    if x.size == 1:
        return np.full(int(np.count_nonzero(flag)), x.reshape(()))
    return np.broadcast_to(x, shape)[flag.reshape(shape)]


def _robust(zs, ms, t):
    """Robust branch on 1-D arrays of nodes and times (see module notes)."""
    nodes = _expand(zs, ms)
    mu = sum(nodes) / len(nodes)
    radius = np.max([np.abs(z - mu) for z in nodes], axis=0) * np.abs(t)
    s_all = np.broadcast_to(_squarings_for(radius), t.shape)
    result = np.empty(t.shape, dtype=complex)
    with np.errstate(all="ignore"):
        for s in np.unique(s_all):
            sel = s_all == s
            result[sel] = _opitz([np.broadcast_to(z, t.shape)[sel] for z in nodes], t[sel], int(s))
    return result


# --------------------------------------------------------------------------
# CasADi: both branches, selected with if_else
# --------------------------------------------------------------------------


def _dd_casadi(zs, ms, t, t_max):
    import casadi as ca

    if any(bk.is_casadi(z) for z in zs):
        raise ModelError(
            "the CasADi closed form takes symbolic loads, initial states and times, "
            "but the body parameters and spin rate (the nodes) must be numbers"
        )
    zs = [np.asarray(z, dtype=complex) for z in zs]
    if any(z.ndim > 0 and z.size > 1 for z in zs):
        raise ModelError("the CasADi closed form evaluates one body at a time (scalar parameters)")
    zs = [complex(z) for z in zs]
    if not bk.is_casadi(t):
        return _dd_numpy(zs, ms, t)
    if t_max is None:
        raise ModelError("dd_exp needs t_max (an upper bound of |t|) when t is symbolic")
    direct = _direct([bk.Cplx.lift(z) for z in zs], ms, t, guard=True)
    expanded = _expand(zs, ms)
    mu = sum(expanded) / len(expanded)
    radius = max(abs(z - mu) for z in expanded) * float(t_max)
    robust = _opitz([bk.Cplx.lift(z) for z in expanded], t, int(_squarings_for(radius)))
    min_sep = min(
        (abs(zs[j] - zs[k]) for j in range(len(zs)) for k in range(j + 1, len(zs))),
        default=np.inf,
    )
    if not np.isfinite(min_sep):
        return robust
    close = min_sep * ca.fabs(t) < SEPARATION
    return bk.where(close, robust, direct)


# --------------------------------------------------------------------------
# linear combinations sharing nodes: the fast path of the closed forms
# --------------------------------------------------------------------------


#: Residues of divided differences over scalar nodes, shared across calls
#: (keyed by the node names, multiplicities and values; cleared when full).
#: Threads share it: it is read with one ``get`` (a dict operation is atomic).
_SPEC_CACHE: dict = {}
_SPEC_CACHE_SIZE = 4096
#: Divided differences of scalar nodes at a scalar time (:meth:`ExpBasis._scalar_combo`),
#: keyed by the node values, multiplicities and time; shared and cleared like
#: :data:`_SPEC_CACHE`.
_SCALAR_CACHE: dict = {}
_SCALAR_CACHE_SIZE = 16384


class ExpBasis:
    """Linear combinations of divided differences over a shared set of nodes.

    The closed forms need some twenty divided differences, all over nodes
    drawn from a handful of frequencies.  Evaluated one by one, each would
    recompute its exponentials; here every node's phasor ``e^{z t}`` is
    computed once per call, the residue coefficients of a combination are
    summed per node first (they depend on the parameters only), and each
    time sample then costs one short polynomial per node.

    Elements where two nodes of a combination come closer than
    :data:`SEPARATION` / t are re-evaluated stably, on those elements only:
    by the Taylor series of the whole combination about the mean node when
    all its nodes lie within :data:`SERIES_RADIUS` / t of it (the usual case:
    the first samples of a time grid), otherwise term by term by the robust
    Opitz form.

    Parameters
    ----------
    nodes : dict
        Node name -> complex value (rad/s; scalars or arrays broadcast
        with ``t``).  The name ``"0"`` must map to zero.
    t : float, ndarray or casadi.SX/MX
        Time, s.
    derive : dict, optional
        Cheaper phasors: ``name -> ("mul", a, b)`` for ``e^{z_a t} e^{z_b t}``
        or ``name -> ("inv", a)`` for ``1 / e^{z_a t}``; the node values must
        agree (``z = z_a + z_b`` or ``z = -z_a``).
    t_max : float, optional
        Bound of ``|t|`` when ``t`` is a CasADi symbol.

    Attributes
    ----------
    nodes : dict
        Node name -> value, as given (numpy values as ``complex128`` scalars
        or complex arrays).
    t : ndarray or casadi.SX/MX
        Time, s (a float ndarray for numpy).
    symbolic : bool
        True when ``t`` or a node is a CasADi value: :meth:`combo` then
        evaluates term by term with :func:`dd_exp`.

    Notes
    -----
    Each cache has its own attribute, all keyed by node names (the values of
    one basis never change): ``_phasors`` (``e^{z t}`` per node),
    ``_inverses`` (``1 / (z_a - z_b)`` per ordered pair), ``_node_residues``
    (residue coefficients of one node given the others), ``_specs`` (names,
    residues and node pairs of one divided difference), ``_leads`` (the
    products of inverse differences of a node, per sorted prefix of the
    others), ``_distances``
    (``|z_a - z_b|`` per pair) and ``_separations`` (the smallest of them
    over a set of pairs).  The broadcast shape and the time scale of the
    stability test are cached properties.

    Examples
    --------
    ``phi_1(w, t) = (e^{i w t} - 1) / (i w)`` (docs/theory/seed-model.md, eq. (eq-phi-k)) is ``e[i w, 0]``:

    >>> import numpy as np
    >>> basis = ExpBasis({"0": 0.0, "W": 2j}, np.array([0.0, 0.5]))
    >>> phi1 = basis.combo([(1.0, [("W", 1), ("0", 1)])])
    >>> bool(np.allclose(phi1, (np.exp(2j * np.array([0.0, 0.5])) - 1) / 2j))
    True
    """

    def __init__(self, nodes, t, *, derive=None, t_max=None):
        self.t = t
        self.t_max = t_max
        self.derive = dict(derive or {})
        self.symbolic = bk.any_casadi(t, *nodes.values())
        #: node name -> phasor ``e^{z t}``
        self._phasors = {"0": 1.0}
        #: (name a, name b) -> ``1 / (z_a - z_b)``
        self._inverses = {}
        #: (name, multiplicity, other (name, multiplicity) pairs) -> residue coefficients of that node
        self._node_residues = {}
        #: divided-difference spec -> (names, per-node residue coefficients, node pairs)
        self._specs = {}
        #: frozenset of node pairs -> ``min |z_a - z_b|`` over them
        self._separations = {}
        #: (name a, name b) -> ``|z_a - z_b|``
        self._distances = {}
        #: (name, sorted (name, multiplicity) pairs) -> product of the inverse differences (:meth:`_lead`)
        self._leads = {}
        if self.symbolic:
            self.nodes = dict(nodes)
        else:
            self.t = np.asarray(t, dtype=float)
            # 0-d parameters as Python complex: coefficient work is scalar.
            self.nodes = {k: _scalar_or_array(v) for k, v in nodes.items()}

    def phasor(self, key):
        """``e^{z t}`` of a node, computed once.

        Parameters
        ----------
        key : str
            Node name (a key of ``nodes``).

        Returns
        -------
        complex ndarray or Cplx
            The phasor, shape of the broadcast of the node and ``t``; derived
            from other phasors by the ``derive`` rules where given.
        """
        if key not in self._phasors:
            rule = self.derive.get(key)
            if rule is None:
                value = (
                    bk.cexp(bk.Cplx.lift(self.nodes[key]) * self.t)
                    if self.symbolic
                    else _phasor(self.nodes[key], self.t)
                )
            elif rule[0] == "mul":
                value = self.phasor(rule[1]) * self.phasor(rule[2])
            elif not self.symbolic and _is_imaginary_scalar(self.nodes[rule[1]]):
                value = np.conj(self.phasor(rule[1]))  # |e^{i w t}| = 1
            else:
                value = 1.0 / self.phasor(rule[1])
            self._phasors[key] = value
        return self._phasors[key]

    def _inverse(self, a, b):
        """1 / (z_a - z_b), cached; that of ``(b, a)`` is its negative, formed when asked."""
        if (a, b) not in self._inverses:
            if (b, a) in self._inverses:
                self._inverses[(a, b)] = -self._inverses[(b, a)]
            else:
                with np.errstate(all="ignore"):
                    self._inverses[(a, b)] = 1.0 / self._difference(a, b)
        return self._inverses[(a, b)]

    def _difference(self, a, b):
        """z_a - z_b (z_a itself when z_b is the zero node: subtracting 0 changes no bit)."""
        return self.nodes[a] if b == "0" else self.nodes[a] - self.nodes[b]

    def _residues(self, keys, ms):
        """As :func:`_residue_coefficients`, with cached inverse differences
        and per-node results (the terms of the closed forms share most of
        their nodes)."""
        out = []
        for j, (kj, mj) in enumerate(zip(keys, ms)):
            others = tuple(sorted((kl, ml) for i, (kl, ml) in enumerate(zip(keys, ms)) if i != j))
            memo = (kj, mj, others)
            if memo not in self._node_residues:
                if mj == 1:  # a simple node: its residue is the product of the inverse differences alone
                    lead = self._lead(kj, others)
                    self._node_residues[memo] = [1.0 if lead is None else lead]
                else:
                    inverses = [(self._inverse(kj, kl), ml) for kl, ml in others]
                    self._node_residues[memo] = _node_residue(mj, inverses)
            out.append(self._node_residues[memo])
        return out

    def _lead(self, key, others):
        """``prod_l (z_key - z_l)^-m_l`` over ``others`` (sorted), None for none, as
        :func:`_node_residue` forms it (the same products in the same order), cached
        per prefix: the divided differences of the closed forms extend each other by
        one node, so most products are one multiplication away from a cached one."""
        if not others:
            return None
        memo = (key, others)
        if memo not in self._leads:
            kl, ml = others[-1]
            power = _power(self._inverse(key, kl), ml)
            before = self._lead(key, others[:-1])
            self._leads[memo] = power if before is None else before * power
        return self._leads[memo]

    def combo(self, terms):
        """Evaluate ``sum_i coef_i * DD[nodes_i](e^{z t})``.

        Parameters
        ----------
        terms : sequence of (coef, nodes)
            ``coef`` a number, array or CasADi value; ``nodes`` a sequence of
            ``(name, multiplicity)`` with distinct names.

        Returns
        -------
        complex ndarray or Cplx
            The combination, shape of the broadcast of the nodes, ``t`` and
            the coefficients.
        """
        if self.symbolic:
            total = 0.0
            for coef, spec in terms:
                zs = [self.nodes[k] for k, _ in spec]
                total = total + bk.Cplx.lift(coef) * dd_exp(
                    list(zip(zs, (m for _, m in spec))), self.t, t_max=self.t_max
                )
            return total
        if any(bk.is_casadi(c) for c, _ in terms):
            # Numeric nodes and times, symbolic coefficients: numeric basis
            # values combined symbolically.
            total = 0.0
            for coef, spec in terms:
                total = total + bk.Cplx.lift(coef) * self.combo([(1.0, spec)])
            return total
        if self._all_scalar and all(np.ndim(c) == 0 for c, _ in terms):
            return self._scalar_combo(terms)
        t = self.t
        polys = {}
        pairs = set()
        used = set()
        with np.errstate(all="ignore"):
            for coef, spec in terms:
                keys, residues, spec_pairs = self._spec(spec)
                used.update(keys)
                pairs.update(spec_pairs)
                one = _is_one(coef)
                for key, a in residues:
                    _accumulate(polys.setdefault(key, []), a if one else [coef * c for c in a])
            shape = np.broadcast_shapes(self._node_shape, *(np.shape(c) for c, _ in terms))
            total = np.zeros(shape, dtype=complex)
            total += _poly_in_t(polys.pop("0", [0.0]), t)
            for key, acc in polys.items():
                total += self.phasor(key) * _poly_in_t(acc, t)
            close = self._horizon < SEPARATION / self._min_separation(frozenset(pairs)) if pairs else False
            # One reduction detects an overflow anywhere; the mask only then.
            flag = ~np.isfinite(total) if not np.isfinite(total.sum()) else np.zeros(shape, dtype=bool)
            flag = flag | close
        if not flag.any():
            return total
        total = np.array(total)
        total[flag] = self._stable(terms, sorted(used), shape, flag.ravel())
        return total

    @cached_property
    def _all_scalar(self):
        """One body and one time: every node and ``t`` 0-d (a filter's or a loop's step)."""
        return np.ndim(self.t) == 0 and all(np.ndim(z) == 0 for z in self.nodes.values())

    def _scalar_combo(self, terms):
        """:meth:`combo` of scalar nodes at a scalar time, from the divided differences one by one.

        Each divided difference ``DD[nodes](e^{z t})`` depends on the node
        values, their multiplicities and ``t`` alone, not on the
        coefficients, so it is computed once (by :meth:`combo` of that one
        term: the residues, or the stable form where the nodes are close)
        and kept in :data:`_SCALAR_CACHE`.  A filter or a closed loop
        propagates the same body over the same step again and again; there
        the step costs a few dictionary reads instead of the series of the
        stable form (milliseconds per step when the step is short beside
        the node separations).
        """
        t = float(self.t)
        total = 0.0
        for coef, spec in terms:
            key = (tuple((self.nodes[k], m) for k, m in spec), t)
            value = _SCALAR_CACHE.get(key)
            if value is None:
                value = complex(self._combo_one(spec))
                if len(_SCALAR_CACHE) >= _SCALAR_CACHE_SIZE:
                    _SCALAR_CACHE.clear()
                _SCALAR_CACHE[key] = value
            total = total + coef * value
        return np.asarray(total, dtype=complex)

    def _combo_one(self, spec):
        """``DD[spec](e^{z t})`` by the general path of :meth:`combo` (the node values of ``spec``)."""
        single = ExpBasis({k: self.nodes[k] for k, _ in spec}, self.t, t_max=self.t_max)
        single._all_scalar = False
        return single.combo([(1.0, spec)])

    def _spec(self, spec):
        """Keys, per-node residue coefficients and node pairs of one divided
        difference, cached per basis."""
        memo = tuple(spec)
        if memo not in self._specs:
            keys = [k for k, _ in spec]
            values = tuple(self.nodes[k] for k in keys)
            # Scalar nodes (one body): the residues are reused across calls,
            # e.g. by a filter or an optimiser that keeps its body.
            shared = all(np.ndim(v) == 0 for v in values)
            shared_key = (tuple(spec), values) if shared else None
            # One lookup, not a check and a read: the closed form evaluates its blocks on threads
            # (spinaxis.analytic), and another one may clear the cache between the two.
            cached = None if shared_key is None else _SPEC_CACHE.get(shared_key)
            if cached is not None:
                self._specs[memo] = cached
            else:
                residues = list(zip(keys, self._residues(keys, [m for _, m in spec])))
                pairs = tuple((min(a, b), max(a, b)) for i, a in enumerate(keys) for b in keys[i + 1 :])
                self._specs[memo] = (keys, residues, pairs)
                if shared_key is not None:
                    if len(_SPEC_CACHE) >= _SPEC_CACHE_SIZE:
                        _SPEC_CACHE.clear()
                    _SPEC_CACHE[shared_key] = self._specs[memo]
        return self._specs[memo]

    @cached_property
    def _node_shape(self):
        """Broadcast shape of the times and the node values."""
        return np.broadcast_shapes(np.shape(self.t), *(np.shape(z) for z in self.nodes.values()))

    def _min_separation(self, pairs):
        """min |z_a - z_b| over node pairs, cached (and each pair's distance, shared by the sets)."""
        if pairs not in self._separations:
            distances = [self._distance(a, b) for a, b in sorted(pairs)]
            out = distances[0]
            for d in distances[1:]:
                out = np.minimum(out, d)
            self._separations[pairs] = out
        return self._separations[pairs]

    def _distance(self, a, b):
        """|z_a - z_b|, cached per pair."""
        key = (a, b)
        if key not in self._distances:
            self._distances[key] = np.abs(self._difference(a, b))
        return self._distances[key]

    @cached_property
    def _horizon(self):
        """The time scale that decides which elements need the stable form.

        The residue formula's rounding error is about ``eps / (|dz| t)^k``
        relative to the divided difference *at that time*, but its absolute
        error does not depend on t.  So along a time axis (``t`` of shape
        ``(N,)`` or ``(N, 1, ...)``) the early samples are accurate relative
        to the motion over the whole call as soon as the nodes are separated
        on the scale of the horizon ``max |t|``; elsewhere ``|t|`` is used
        element by element.
        """
        abs_t = np.abs(self.t)
        if abs_t.ndim >= 1 and all(d == 1 for d in abs_t.shape[1:]):
            abs_t = np.max(abs_t)
        return abs_t

    def _stable(self, terms, used, shape, flag):
        """Stable re-evaluation of a combination on the flagged elements."""
        sub_t = _take(self.t, shape, flag)
        mu = sum((self.nodes[k] for k in used), 0.0) / len(used)
        radius = _max_abs([self.nodes[k] - mu for k in used])
        series = _take(radius, shape, flag) * np.abs(sub_t) <= SERIES_RADIUS
        result = np.empty(sub_t.shape, dtype=complex)
        if series.any():
            # Taylor series of every term about mu, summed per power of t:
            # DD[Z](t) = e^{mu t} sum_m h_m(Z - mu) t^(m+n-1) / (m+n-1)!.
            sel = np.zeros(flag.shape, dtype=bool)
            sel[np.flatnonzero(flag)[series]] = True
            ts = sub_t[series]
            reach = float(np.max(_take(radius, shape, sel) * np.abs(ts)))
            order = _series_order(reach)
            scalar = all(np.ndim(self.nodes[k]) == 0 for k in used) and all(np.ndim(c) == 0 for c, _ in terms)
            if scalar:
                node = {k: complex(self.nodes[k]) for k in used}
                coefs = [complex(c) for c, _ in terms]
                mu_s = complex(mu)
            else:
                # Restrict everything to the flagged elements once.
                node = {k: _take(np.asarray(self.nodes[k], dtype=complex), shape, sel) for k in used}
                coefs = [_take(np.asarray(c, dtype=complex), shape, sel) for c, _ in terms]
                mu_s = _take(np.asarray(mu, dtype=complex), shape, sel)
            shifted = {k: node[k] - mu_s for k in used}
            memo = {}
            powers = {}
            for c, (_, spec) in zip(coefs, terms):
                seq = _canonical(spec)
                n = len(seq)
                for m, h in enumerate(_homogeneous_prefix(seq, shifted, order, memo)):
                    powers[m + n - 1] = powers.get(m + n - 1, 0.0) + c * h * _INV_FACTORIAL[m + n - 1]
            coeffs = [powers.get(k, 0.0) for k in range(max(powers) + 1)]
            acc = coeffs[-1]
            for c in reversed(coeffs[:-1]):
                acc = acc * ts + c
            result[series] = acc * np.exp(mu_s * ts)
        rest = ~series
        if rest.any():
            sel = np.zeros(flag.shape, dtype=bool)
            sel[np.flatnonzero(flag)[rest]] = True
            ts = sub_t[rest]
            acc = np.zeros(ts.shape, dtype=complex)
            for coef, spec in terms:
                zs = [_take(np.asarray(self.nodes[k], dtype=complex), shape, sel) for k, _ in spec]
                c = _take(np.asarray(coef, dtype=complex), shape, sel)
                acc = acc + c * _robust(zs, [m for _, m in spec], ts)
            result[rest] = acc
        return result


#: Largest (max |z - mean z|) * |t| evaluated by the Taylor series of a combination.
SERIES_RADIUS = 4.5
#: Most Taylor terms of that series: 4.5^52 / 52! ~ 1e-34 of the leading term.
_SERIES_TERMS = 52
_INV_FACTORIAL = [1.0 / factorial(k) for k in range(_SERIES_TERMS + 16)]


def _series_order(reach):
    """Terms m with reach^m / m! below 1e-18 (at most _SERIES_TERMS)."""
    term = 1.0
    for m in range(1, _SERIES_TERMS + 1):
        term = term * reach / m
        if term < 1e-18:
            return m
    return _SERIES_TERMS


def _is_one(x):
    return isinstance(x, float) and x == 1.0


def _is_imaginary_scalar(z):
    return np.ndim(z) == 0 and np.real(z) == 0


def _phasor(z, t):
    """e^{z t} for numpy; cos + i sin when z is a purely imaginary scalar
    (about half the cost of a complex exp)."""
    if _is_imaginary_scalar(z):
        wt = np.imag(z) * t
        out = np.empty(np.shape(wt), dtype=complex)
        out.real = np.cos(wt)
        out.imag = np.sin(wt)
        return out
    return np.exp(z * t)


def _scalar_or_array(v):
    arr = np.asarray(v, dtype=complex)
    return np.complex128(arr) if arr.ndim == 0 else arr


def _accumulate(acc, values):
    for n, v in enumerate(values):
        if n < len(acc):
            acc[n] = acc[n] + v
        else:
            acc.append(v)


def _poly_in_t(coeffs, t):
    """sum_n coeffs[n] t^n with complex coefficients and real t, by two real
    Horner recurrences (cheaper than complex arithmetic on t-sized arrays)."""
    if len(coeffs) == 1:
        return coeffs[0]
    re = _horner([np.real(c) for c in coeffs], t)
    im = _horner([np.imag(c) for c in coeffs], t)
    out = np.empty(np.broadcast_shapes(np.shape(re), np.shape(im)), dtype=complex)
    out.real = re
    out.imag = im
    return out


def _max_abs(values):
    out = np.abs(values[0])
    for v in values[1:]:
        out = np.maximum(out, np.abs(v))
    return out


def _canonical(spec):
    """Expanded node names of a divided difference, zeros first, so that the
    terms of a combination share prefixes (Gamma0 t^k, then + i r0, ...)."""
    zeros = [k for k, m in spec if k == "0" for _ in range(m)]
    others = sorted(k for k, m in spec if k != "0" for _ in range(m))
    return tuple(zeros + others)


def _homogeneous_prefix(seq, shifted, order, memo):
    """h_0..h_order of the shifted nodes named in ``seq``, built on the
    longest prefix already in ``memo`` (symmetric, so order is free)."""
    if seq in memo:
        return memo[seq]
    if not seq:
        memo[seq] = [1.0] + [0.0] * order
        return memo[seq]
    h = list(_homogeneous_prefix(seq[:-1], shifted, order, memo))
    y = shifted[seq[-1]]
    for m in range(1, order + 1):
        h[m] = h[m] + y * h[m - 1]
    memo[seq] = h
    return h
