r"""The state on an interval at sample times, from its slow parts (stage two of the burn predictor, numpy).

:class:`Sampler` interpolates the slow arrays of an interval
(:mod:`spinaxis.burn.slow`) at sample times in one product, :func:`assemble`
multiplies the fast factors ``e^{Phi}``, ``e^{i vartheta}`` in
(``docs/theory/burn.md``, eqs. (eq-burn-rates) to
(eq-burn-axial-displacement)) and :class:`IntervalSampler` holds both for
one interval and one start state.
"""

from __future__ import annotations

import numpy as np

from ..chebyshev import basis as chebyshev_basis
from ..errors import ModelError
from ..quantities import States
from .forced import Coefficients
from .series import _complex
from .slow import SlowParts, modal_constants, slow_parts

__all__ = ["BLOCK", "Sampler", "IntervalSampler", "assemble"]

#: Samples evaluated together by :class:`IntervalSampler`: the slow values
#: of one block (1024 samples x 36 real columns, 0.3 MB) stay in cache, and
#: the sampling product stays below the size at which a threaded BLAS hands
#: it to several threads (on a busy machine many times slower for this size
#: of product; docs/benchmarks.md, "The burn").
BLOCK = 1024


class Sampler:
    """The slow nodal arrays of an interval at sample times, in one product.

    The nodal arrays are stacked once per interval and turned into
    Chebyshev coefficients; every block of sample times is then evaluated by
    one matrix product ``(samples, n) @ (n, 2 F cases)`` of the Chebyshev
    polynomials at the times (BLAS's fast orientation; real and imaginary
    parts as interleaved columns, read back as complex without a copy)
    instead of one product per array.

    Parameters
    ----------
    slow : SlowParts
        The interval's slow arrays (:func:`~spinaxis.burn.slow.slow_parts`).
    coef : Coefficients
        The interval's coefficients (scalar ends: one burn).

    Raises
    ------
    ModelError
        For interval ends that differ per case.
    """

    def __init__(self, slow: SlowParts, coef: Coefficients) -> None:
        if np.ndim(coef.a) or np.ndim(coef.b):
            raise ModelError("sample times inside an interval need scalar interval ends (one burn)")
        self._coef = coef
        self._basis = chebyshev_basis(coef.r.shape[-1])
        self._slow = slow
        self._columns = slow.columns()
        arrays = [slow.get(column) for column in self._columns]
        shapes = {np.shape(v) for v in arrays}
        shape = shapes.pop() if len(shapes) == 1 else np.broadcast_shapes(*shapes)
        self._cases = shape[:-1]
        self._size = int(np.prod(self._cases, dtype=int))
        stack = np.empty((len(arrays),) + shape, dtype=complex)
        for k, value in enumerate(arrays):
            stack[k] = value
        # Nodal values (F cases, n) -> Chebyshev coefficients (n, F cases), read as interleaved reals.
        self._matrix = np.ascontiguousarray(self._basis.coefficients(stack.reshape(-1, shape[-1])).T).view(float)

    def values(self, t) -> SlowParts:
        """The slow arrays at sample times.

        Parameters
        ----------
        t : ndarray, shape (N,)
            Times inside the interval, s.

        Returns
        -------
        SlowParts
            Every array of shape ``(N,) + cases``.
        """
        coef, size = self._coef, self._size
        t = np.asarray(t, dtype=float)
        half = coef.half_length
        x = t / half - (coef.a / half + 1.0) if half > 0 else np.full(t.shape, -1.0)
        values = (self._basis.polynomials(np.clip(x, -1.0, 1.0)).T @ self._matrix).view(complex)
        sampled = [values[:, k * size : (k + 1) * size].reshape((-1,) + self._cases) for k in range(len(self._columns))]
        return self._slow.replaced(self._columns, sampled)


def assemble(at: SlowParts, start, d, positions, out=None) -> States:
    """The state from the slow arrays ``at`` the sample times (or the end).

    ``docs/theory/burn.md``, eqs. (eq-burn-rates) to (eq-burn-axial-displacement).

    Parameters
    ----------
    at : SlowParts
        The slow arrays at the sample times (shape ``(N,) + cases``) or at
        the end node (shape ``cases``).
    start : sequence of 12
        The state at the interval's start (its ``theta`` is added to the
        precession phase).
    d : ndarray
        The precession constant (:class:`~spinaxis.burn.slow.ModalConstants`).
    positions : bool
        Whether to assemble the displacements.
    out : list of 12 ndarray, optional
        Targets of shape ``(N,) + cases``: the components are written there
        and ``out`` is returned, without temporaries for the real components.

    Returns
    -------
    States
        Or ``out``.

    Notes
    -----
    The fast factors are ``e^{Phi} = e^{Re Phi} (cos Im Phi + i sin Im Phi)``
    and ``e^{i vartheta}``, formed in real arithmetic (a complex exponential
    costs its real exponential, cosine and sine plus a complex pass).
    """
    th0 = start[5]
    phase = at.nutation_phase
    precession_phase = at.spin.imag
    decay = np.exp(phase.real)
    e_phi = _complex(np.cos(phase.imag), np.sin(phase.imag))
    e_phi.real *= decay
    e_phi.imag *= decay
    turn = _complex(np.cos(precession_phase), np.sin(precession_phase))
    back = np.conj(turn)
    conjugate = at.attitude.conjugate is not None  # the conjugate mode (a non-symmetric body)
    e_bar = np.conj(e_phi) if conjugate else None

    def modes(family, third=None, factor=None):
        """steady + nutation e^{Phi} (+ conjugate conj(e^{Phi})) (+ third factor) of one family."""
        total = family.nutation * e_phi
        total += family.steady
        if conjugate:
            total += family.conjugate * e_bar
        if third is not None:
            total += third * factor
        return total

    pq = modes(at.rates)
    gamma = modes(at.attitude, d, back)
    w = modes(at.velocity)
    w *= turn
    w += at.velocity.precession
    v = modes(at.axial_velocity, at.axial_velocity.precession, back)
    xi = z = None
    if positions:
        xi = modes(at.displacement)
        xi *= turn
        xi += at.displacement.precession
        z = modes(at.axial_displacement, at.axial_displacement.precession, back)
    if out is None:
        v3 = np.negative(v.imag)
        theta = precession_phase + th0
        r = at.spin.real
        if not positions:
            return States(pq.real, pq.imag, r, gamma.real, gamma.imag, theta, w.real, w.imag, v3, None, None, None)
        return States(pq.real, pq.imag, r, gamma.real, gamma.imag, theta, w.real, w.imag, v3, xi.real, xi.imag, -z.imag)
    parts = (pq.real, pq.imag, at.spin.real, gamma.real, gamma.imag, None, w.real, w.imag, None)
    if positions:
        parts += (xi.real, xi.imag, None)
    for target, value in zip(out, parts):
        if value is not None:
            np.copyto(target, value)
    np.add(precession_phase, th0, out=out[5])
    np.negative(v.imag, out=out[8])
    if positions:
        np.negative(z.imag, out=out[11])
    return out


class IntervalSampler:
    """``times -> States`` on one interval, the slow parts prepared once.

    The modal constants and the stacked slow columns are computed here; each
    call then costs one sampling product and the fast factors of its times
    (a block of at most :data:`BLOCK` keeps them in cache).

    Parameters
    ----------
    coef : Coefficients
        The interval's coefficients.
    state : sequence of 12
        The state at the interval's start.
    positions : bool, optional
        Whether to include the displacements.
    """

    def __init__(self, coef: Coefficients, state, positions=True) -> None:
        self._start = tuple(np.asarray(x, dtype=float) for x in state)
        self._positions = positions
        self._modal = modal_constants(coef, (self._start[0], self._start[1], *self._start[3:6]))
        self._slow = slow_parts(coef, self._modal, self._start, positions)
        self._sampler = Sampler(self._slow, coef)

    def __call__(self, times, out=None) -> States:
        """The state at sample times.

        Parameters
        ----------
        times : ndarray, shape (N,)
            Times inside the interval, s.
        out : list of 12 ndarray, optional
            Targets (see :func:`assemble`).

        Returns
        -------
        States
        """
        return assemble(self._sampler.values(times), self._start, self._modal.d, self._positions, out)

    def end(self) -> States:
        """The state at the interval's end, from the same slow parts at the last node.

        The values :func:`spinaxis.burn.kernels.propagate_interval` computes
        without sample times (element-wise products taken at that node),
        without building them a second time.

        Returns
        -------
        States
        """
        return assemble(self._slow.map(lambda v: v[..., -1]), self._start, self._modal.d, self._positions)
