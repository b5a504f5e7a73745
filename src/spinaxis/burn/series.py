r"""The adiabatic series on one interval, and the interval's node count (numpy).

On an interval ``[a, b]`` of half-length ``T = (b - a) / 2`` every slow
function is held by its values at ``n`` Chebyshev-Lobatto nodes
(:mod:`spinaxis.chebyshev`); derivatives and the antiderivative from ``a``
are matrix products on the node axis.  Every forced integral of the burn
predictor is ``int e^{Psi} h`` with a fast phase rate ``mu = Psi'`` and a
slow forcing ``h``; :meth:`Calculus.series` sums the adiabatic series

.. math::

    \int e^{\Psi} h\, dt = e^{\Psi} K,\qquad K = \sum_k (-1)^k L_k,\quad
    L_0 = h/\mu,\; L_{k+1} = L_k'/\mu

(``docs/theory/burn.md``, eq. (eq-burn-series)) to :data:`ORDER` terms after
the first, and records the size of the last kept term as the truncation
estimate (of the first term left out, where round-off keeps none after the
leading one).  :func:`nodes_for` picks ``n`` for an interval;
:func:`interval_reach` and :func:`run_truncation` turn the intervals'
estimates into the run's, a fraction of its motion (eq. (eq-burn-reach)).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from ..chebyshev import _product
from ..chebyshev import basis as chebyshev_basis

__all__ = [
    "NODES",
    "ORDER",
    "ROUNDOFF",
    "PhaseRate",
    "Reference",
    "SeriesItem",
    "Calculus",
    "nodes_for",
    "interval_nodes",
    "interval_reach",
    "run_truncation",
]

#: Chebyshev-Lobatto nodes per interval (the most :func:`~spinaxis.burn.series.nodes_for` picks).
NODES = 10
#: Terms of each adiabatic series after the leading one.
ORDER = 3
#: Round-off a series may reach before it stops adding terms (short intervals).
ROUNDOFF = 3e-10
EPS = float(np.finfo(float).eps)
#: ``log(ROUNDOFF / EPS)``: the digits a series' round-off growth may use up.
_DIGITS = math.log(ROUNDOFF / EPS)


def _size(values):
    """Per-case size of nodal values: the largest real or imaginary part (no square root)."""
    if np.iscomplexobj(values):
        if values.flags.c_contiguous:  # real and imaginary parts interleaved along the node axis
            return np.abs(values.view(float)).max(axis=-1)
        return np.max(np.maximum(np.abs(values.real), np.abs(values.imag)), axis=-1)
    return np.max(np.abs(values), axis=-1)


def _complex(real, imag):
    """``real + i imag`` of two real arrays, written in place of two products."""
    shape = np.shape(real)
    if np.shape(imag) != shape:
        shape = np.broadcast_shapes(shape, np.shape(imag))
    out = np.empty(shape, dtype=complex)
    out.real = real
    out.imag = imag
    return out


def _reciprocal(z):
    """``1 / z`` as ``conj(z) / |z|^2`` in real arithmetic (a complex division costs ten products)."""
    re, im = z.real, z.imag
    scale = 1.0 / (re * re + im * im)
    return _complex(re * scale, -im * scale)


def _negative(z):
    """``-z`` of a complex array, negated as interleaved reals (numpy's complex negative is not vectorised)."""
    if isinstance(z, np.ndarray) and z.flags.c_contiguous:
        return np.negative(z.view(float)).view(complex)
    return -z


def _scaled(z, scale):
    """``z * scale`` of a complex array and a real one, as interleaved reals (no complex cast of ``scale``).

    ``scale`` has a trailing axis of length one (a per-case factor)."""
    if isinstance(z, np.ndarray) and z.flags.c_contiguous and np.shape(scale)[-1:] == (1,):
        return (z.view(float) * scale).view(complex)
    return z * scale


def _shifted_reciprocal(re, im):
    """``1 / (re + i im)`` and ``min |re + i im|`` of a phase rate given by its real and imaginary parts."""
    size2 = re * re + im * im
    scale = 1.0 / size2
    return _complex(re * scale, -im * scale), float(np.sqrt(np.min(size2)))


def _nodal(value):
    """A case array with a trailing node axis."""
    return np.asarray(value, dtype=float)[..., None]


def _case(constant, nodal):
    """A per-case constant times a nodal array (a trailing node axis)."""
    if np.ndim(constant) == 0:
        return constant * nodal
    return np.asarray(constant)[..., None] * nodal


class PhaseRate(NamedTuple):
    """A phase rate ``mu`` of the adiabatic series, prepared once per interval (:meth:`Calculus.rate`).

    Attributes
    ----------
    inverse : ndarray or None
        ``1 / mu`` at the nodes, s (None for a series that is never summed).
    step : ndarray or None
        ``1 / (mu T)``: a derivative on the reference interval ``[-1, 1]``,
        then over ``mu`` (None when no term after the first is kept).
    terms : int
        Terms kept after the leading one (:meth:`Calculus.terms`).
    roundoff : float
        The round-off those terms reach, relative to the sum.
    """

    inverse: Any
    step: Any
    terms: int
    roundoff: float


class Reference(NamedTuple):
    """The scale of a series' truncation estimate, when it is not the series' own leading term.

    Attributes
    ----------
    index : int
        The item (of the same :meth:`Calculus.series` call) whose size counts.
    total : bool
        True: the size of that item's sum ``K``; False: of its leading term ``L_0``.
    """

    index: int
    total: bool


class SeriesItem(NamedTuple):
    """One series of a :meth:`Calculus.series` call.

    Attributes
    ----------
    forcing : ndarray
        The slow forcing ``h`` at the nodes.
    rate : PhaseRate
        Its phase rate ``mu``.
    reference : Reference or None
        The scale of the truncation estimate (None: the item's own leading term).
    """

    forcing: Any
    rate: PhaseRate
    reference: Reference | None = None


class Calculus:
    """Derivatives, antiderivatives and adiabatic series on one interval.

    The methods run inside the caller's ``np.errstate``
    (:func:`spinaxis.burn.forced.coefficients` holds one around the whole
    interval): a phase rate may vanish or be NaN in some case, and its
    estimate is then infinite, not a warning.

    Parameters
    ----------
    half_length : float or ndarray
        ``T = (b - a) / 2`` per case, s (positive).
    nodes : int
        Chebyshev-Lobatto nodes ``n``.
    order : int, optional
        Terms of each series after the leading one (default :data:`ORDER`).
    estimate : bool, optional
        If False, no truncation estimate is formed (``error`` stays zero).

    Attributes
    ----------
    basis : spinaxis.chebyshev.Basis
        The interval's Chebyshev basis.
    error : ndarray
        The largest relative size of the last kept term of any series so
        far (of the first term left out where only the leading one is
        kept), per case: the truncation estimate.
    """

    def __init__(self, half_length, nodes, order=ORDER, estimate=True):
        self.basis = chebyshev_basis(nodes)
        self.order = order
        self.estimate = estimate
        self.error = np.zeros(np.shape(half_length))
        self._inverse_half_length = (1.0 / np.asarray(half_length, dtype=float))[..., None]
        self._half_length = np.asarray(half_length, dtype=float)[..., None]  # the antiderivative's factor
        self._shortest = float(np.min(half_length))

    def derivative(self, values):
        """``d/dt`` of nodal values (a trailing node axis), 1/s times their unit.

        Parameters
        ----------
        values : ndarray
            Values at the nodes.

        Returns
        -------
        ndarray
        """
        out = _product(values, self.basis._derivative)
        out *= self._inverse_half_length
        return out

    def antiderivative(self, values):
        """``int_a^t`` of nodal values, s times their unit, at the nodes.

        Parameters
        ----------
        values : ndarray
            Values at the nodes.

        Returns
        -------
        ndarray
        """
        return _product(values, self.basis._antiderivative) * self._half_length  # T may have more cases

    def rate(self, inverse, slowest, series=True) -> PhaseRate:
        """Prepare the phase rate ``mu`` given by its reciprocal.

        Parameters
        ----------
        inverse : ndarray or None
            ``1 / mu`` at the nodes (None when ``series`` is False).
        slowest : float
            ``min |mu|`` over the nodes and the cases, rad/s.
        series : bool, optional
            If False, only the round-off of its series is kept (:meth:`skip`).

        Returns
        -------
        PhaseRate
        """
        terms, roundoff = self.terms(slowest)
        if not series:
            return PhaseRate(None, None, terms, roundoff)
        probed = self.estimate and self.order > 0  # a series cut to its leading term still sizes the next
        step = _scaled(inverse, self._inverse_half_length) if terms or probed else None
        return PhaseRate(inverse, step, terms, roundoff)

    def terms(self, slowest):
        """Series terms worth computing against a phase rate, and their round-off.

        Each differentiation on the nodes multiplies round-off by about
        ``n^2 / (T |mu|)``; on a short interval that growth would swamp the
        terms it adds, so the series stops before the round-off passes
        :data:`ROUNDOFF`.  The terms left out are small only if the rate is
        fast against the changes of the forcing: :meth:`series` sizes the
        first of them when none is kept.

        Parameters
        ----------
        slowest : float
            ``min |mu|``, rad/s.

        Returns
        -------
        terms : int
            Between 0 and the calculus's order.
        roundoff : float
            The relative round-off of those terms.
        """
        slowest = float(slowest) * self._shortest
        growth = self.basis.n**2 / slowest if slowest > 0 else math.inf
        if growth <= 1.0:
            return self.order, 0.0
        terms = int(min(self.order, max(0.0, math.floor(_DIGITS / math.log(growth)))))
        return terms, EPS * growth**terms

    def skip(self, rate: PhaseRate) -> None:
        """Account for a series whose forcing is zero in every case: only its round-off.

        Parameters
        ----------
        rate : PhaseRate
            The phase rate of the series left out.
        """
        if self.estimate:
            self.error = np.fmax(self.error, rate.roundoff)

    def series(self, items):
        """``K`` with ``d/dt[e^Psi K] = e^Psi h`` for ``Psi' = mu``, for several series.

        ``docs/theory/burn.md``, eq. (eq-burn-series).

        Parameters
        ----------
        items : list of SeriesItem
            The forcings, their phase rates and the scales of their
            truncation estimates.

        Returns
        -------
        list of ndarray
            The sums ``K``, in the order of ``items``.

        Notes
        -----
        The series of one call are independent, so they share each
        differentiation: one product per term for all of them.  The size of
        the last term (the first term left out when round-off keeps none
        after the leading one: with a slow rate or a fast-changing forcing
        it is as large as the leading term or larger), relative to the first (or to the item's
        :class:`Reference` when that is larger: a series whose whole
        contribution is small against its partner's, the conjugate mode of a
        nearly symmetric body), is the truncation estimate.  The estimate
        arrays of all the items (first and last sizes, scales, round-off) are
        formed together, one numpy call each.
        """
        rates = [item.rate for item in items]
        shape = np.shape(items[0].forcing)
        if any(np.shape(item.forcing) != shape for item in items) or np.shape(rates[0].inverse) != shape:
            shape = np.broadcast_shapes(*(np.shape(item.forcing) for item in items), np.shape(rates[0].inverse))
        count = len(items)
        terms = [rate.terms for rate in rates]
        groups = [list(range(count))] if min(terms) == max(terms) else None
        if groups is None:
            by_terms = {}
            for i, n in enumerate(terms):
                by_terms.setdefault(n, []).append(i)
            groups = list(by_terms.values())
        totals = [None] * count
        estimate = self.estimate
        if estimate:
            cases = shape[:-1]
            first = np.empty((count,) + cases)
            last = np.zeros((count,) + cases)
        for index in groups:
            total = np.empty((len(index),) + shape, dtype=complex)
            for k, i in enumerate(index):
                np.multiply(items[i].forcing, rates[i].inverse, out=total[k])
            whole = len(index) == count
            if estimate:
                if whole:
                    first[...] = _size(total)
                else:
                    first[index] = _size(total)
            n_terms = terms[index[0]]
            # Cut to its leading term by round-off: the first term left out is its truncation.
            probe = not n_terms and estimate and self.order > 0
            if n_terms or probe:
                steps = [rates[i].step for i in index]
                matrix = self.basis._derivative
                term = total
                for k in range(max(n_terms, 1)):
                    term = _product(term, matrix)
                    for j, step in enumerate(steps):  # in place per item: no stacked copy of the steps
                        np.multiply(term[j], step, out=term[j])
                    if probe:
                        break  # sized only, not added
                    if k % 2:
                        total += term
                    else:
                        total -= term
                if estimate:
                    if whole:
                        last[...] = _size(term)
                    else:
                        last[index] = _size(term)
            elif estimate:
                last[index] = 0.0 * first[index]  # NaN where the first term is not finite
            for k, i in enumerate(index):
                totals[i] = total[k]
        if not estimate:
            return totals
        scale = first.copy()
        referenced = [(i, item.reference) for i, item in enumerate(items) if item.reference is not None]
        if referenced:
            sizes = {}
            for i, (j, whole_sum) in referenced:
                if whole_sum:
                    if j not in sizes:
                        sizes[j] = _size(totals[j])
                    other = sizes[j]
                else:
                    other = first[j]
                scale[i] = np.fmax(scale[i], other)
        roundoff = np.array([rate.roundoff for rate in rates]).reshape((-1,) + (1,) * len(cases))
        # A zero scale is a zero series (its last term is zero too).  A NaN in either is no
        # estimate at all: it stays NaN here (a NaN scale fails ``scale > 0``), and infinite below.
        ratio = np.divide(last, scale, out=np.where(scale == 0, 0.0 * last, np.nan), where=scale > 0)
        ratio += roundoff
        worst = ratio.max(axis=0)  # NaN if any item's is: then infinite, as a non-finite estimate
        self.error = np.fmax(self.error, np.where(np.isfinite(worst), worst, np.inf))
        return totals


def nodes_for(half_length, rate) -> int:
    """Chebyshev nodes for an interval of half-length ``T`` against its slowest phase rate.

    ``n = round(6 sqrt(T |mu|))`` between 3 and :data:`NODES`.  Each
    differentiation multiplies round-off by about ``n^2 / (T |mu|)``;
    :data:`ORDER` of them must stay far below ``1 / eps``, so a short
    interval (the tail-off cut in pieces) takes fewer nodes.  A short
    interval also needs fewer: its coefficients are nearly polynomial.

    Parameters
    ----------
    half_length : float or ndarray
        ``T``, s (the smallest ``T |mu|`` over the cases counts).
    rate : float or ndarray
        The slowest phase rate (``min(|Omega|, |r|)``), rad/s.

    Returns
    -------
    int
        Between 3 and :data:`NODES`.
    """
    if isinstance(half_length, float) and isinstance(rate, float):
        product = half_length * abs(rate)  # one case: Python floats, without numpy's per-call cost
    else:
        product = float(np.min(np.asarray(half_length) * np.abs(np.asarray(rate))))
    return int(min(max(round(6.0 * math.sqrt(max(product, 0.0))), 3), NODES))


def interval_nodes(r_a, body, half_length) -> int:
    """:func:`nodes_for` an interval, from the nutation rate and the spin at its start.

    Parameters
    ----------
    r_a : float or ndarray
        Spin rate at the interval's start, rad/s.
    body : sequence of 5
        ``D1, D2, D3, lam, mass`` (kg m^2, N m s, kg).
    half_length : float or ndarray
        ``T`` per case, s (cases with ``T = 0`` do not count).

    Returns
    -------
    int
        Between 3 and :data:`NODES`; 5 when no case moves.

    Notes
    -----
    The nutation rate is the constant-coefficient ``a1`` of the symmetric
    body, ``((D3 - D1) r + lam) / D1`` (the seed paper's eq. (3)).  One case
    (every input a scalar, ``D1`` non-zero) is computed on Python floats.
    """
    if np.ndim(half_length) == 0 and np.ndim(r_a) == 0 and all(np.ndim(x) == 0 for x in body[:4]) and body[0] != 0:
        half, spin_a = float(half_length), float(r_a)
        if not half > 0:
            return 5
        d1, d3, lam = float(body[0]), float(body[2]), float(body[3])
        nutation = abs(((d3 - d1) * spin_a + lam) / d1)
        rate = abs(spin_a) if math.isnan(nutation) else nutation if math.isnan(spin_a) else min(nutation, abs(spin_a))
        return nodes_for(half, rate)
    d1, _d2, d3, lam = (np.asarray(x, dtype=float) for x in body[:4])
    r_a = np.asarray(r_a, dtype=float)
    nutation = ((d3 - d1) * r_a + lam) / d1
    moving = half_length > 0
    if not np.any(moving):
        return 5
    return nodes_for(np.where(moving, half_length, np.inf), np.fmin(np.abs(nutation), np.abs(r_a)))


def interval_reach(half_length, nutation_size, r):
    r"""The share of its quasi-static scale an interval's motion reaches: ``min(1, 2 T min(|Lambda| + |r|))``.

    ``docs/theory/burn.md``, eq. (eq-burn-reach).  A series truncated after
    ``N`` terms misses ``int e^{Psi} L_N'``, at most ``2 T |mu| max|L_{N+1}|``:
    on an interval short against ``1 / |mu|`` its error is the truncation
    ratio times ``2 T |mu|`` of the leading term ``L_0``, and so is the
    motion the series gives there.  ``|Lambda| + |r|`` bounds every phase
    rate of the interval (``+-Lambda``, ``+-i r``, ``Lambda + i r``, ...).

    Parameters
    ----------
    half_length : ndarray
        ``T`` per case, s.
    nutation_size : ndarray
        ``|Lambda|`` at the nodes (a trailing node axis), 1/s.
    r : ndarray
        The spin rate at the nodes, rad/s.

    Returns
    -------
    ndarray
        In ``(0, 1]`` per case: 1 where the product is not a positive
        number (no rate to weight by: the interval counts in full).
    """
    reach = 2.0 * half_length * np.min(nutation_size + np.abs(r), axis=-1)
    return np.where(reach > 0, np.fmin(1.0, reach), 1.0)


def run_truncation(error, reach):
    r"""The run's truncation estimate, a fraction of its motion, from its intervals' worst error and reach.

    ``docs/theory/burn.md``, eq. (eq-burn-reach): the worst interval's error
    (its truncation ratio times its :func:`interval_reach`, in units of the
    series' leading terms) over the largest reach of the run's intervals,
    which scales the run's own motion.  A run of one interval gets its
    truncation ratio unweighted; a short interval (a tail-off piece) inside
    a run that reaches its quasi-static scale is weighted by its reach.

    Parameters
    ----------
    error : ndarray
        The largest :attr:`~spinaxis.burn.forced.Coefficients.error` of the
        run's intervals, per case.
    reach : ndarray
        The largest :attr:`~spinaxis.burn.forced.Coefficients.reach` of the
        run's moving intervals, per case (0 where none moves).

    Returns
    -------
    ndarray
        ``error / reach`` (``error`` where ``reach`` is 0); exactly
        ``error`` where an interval reaches its whole quasi-static scale.
    """
    return error / np.where(reach > 0, reach, 1.0)
