r"""Chebyshev calculus on nodal values: the slow functions of a burn.

On an interval ``[a, b]`` a smooth function is held by its values at the
``n`` Chebyshev-Lobatto points ``t_j = a + h (x_j + 1)``, ``h = (b - a)/2``,
``x_j = -cos(pi j / (n - 1))`` (increasing, so ``t_0 = a`` and
``t_{n-1} = b``).  Through the interpolating polynomial, derivatives and
antiderivatives are matrix products on those values, exact for polynomials
of degree < n and spectrally accurate for analytic functions (Trefethen,
*Approximation Theory and Approximation Practice*, 2013, ch. 3, 8 and 19).

Every array carries the nodes on its last axis, so one product serves any
number of cases (the leading axes), and ``h`` broadcasts against them.

Examples
--------
>>> import numpy as np
>>> basis = Basis(12)
>>> t = basis.times(0.0, 2.0)
>>> bool(np.allclose(basis.derivative(t**3, 1.0), 3 * t**2))
True
>>> round(float(basis.antiderivative(np.cos(t), 1.0)[-1]), 12) == round(float(np.sin(2.0)), 12)
True
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.polynomial import chebyshev as cheb

__all__ = ["Basis", "basis"]


class Basis:
    """Nodes and matrices of Chebyshev-Lobatto interpolation with ``n`` points.

    Parameters
    ----------
    n : int
        Number of nodes (>= 3); the interpolant has degree ``n - 1``.

    Attributes
    ----------
    x : ndarray, shape (n,)
        Nodes on [-1, 1], increasing.
    """

    def __init__(self, n: int) -> None:
        if n < 3:
            raise ValueError(f"a Chebyshev basis needs at least 3 nodes, got {n}")
        self.n = int(n)
        self.x = -np.cos(np.pi * np.arange(n) / (n - 1))
        vander = cheb.chebvander(self.x, n - 1)
        self._to_coef = np.linalg.inv(vander)
        self._to_coef_t = np.ascontiguousarray(self._to_coef.T)
        eye = np.eye(n)
        dcoef = np.stack([np.pad(cheb.chebder(eye[k]), (0, 1)) for k in range(n)], axis=1)
        icoef = np.stack([cheb.chebint(eye[k], lbnd=-1) for k in range(n)], axis=1)
        # d/dx and int_{-1}^{x} on nodal values (the antiderivative has degree n;
        # its values at the nodes are exact, its interpolant drops the top term).
        self._derivative = (vander @ dcoef @ self._to_coef).T
        self._antiderivative = np.ascontiguousarray((cheb.chebvander(self.x, n) @ icoef @ self._to_coef).T)
        self._antiderivative[:, 0] = 0.0  # exactly zero at the interval's start, not round-off

    def times(self, a, b):
        """The nodes on ``[a, b]``, s: shape ``broadcast(a, b) + (n,)``.

        Parameters
        ----------
        a, b : float or ndarray
            Interval ends, s.

        Returns
        -------
        ndarray
        """
        a = np.asarray(a, dtype=float)[..., None]
        b = np.asarray(b, dtype=float)[..., None]
        return a + 0.5 * (b - a) * (self.x + 1.0)

    def derivative(self, values, h):
        """``d/dt`` of the interpolant, at the nodes.

        Parameters
        ----------
        values : ndarray, shape (..., n)
            Function values at the nodes (real or complex).
        h : float or ndarray
            Half-length of the interval, s (broadcast against the leading axes).

        Returns
        -------
        ndarray, shape (..., n)
        """
        return _product(values, self._derivative) / np.asarray(h)[..., None]

    def derivative_matrix(self, h):
        """``d/dt`` on an interval of half-length ``h``, as a function of nodal values.

        The same as :meth:`derivative` with ``h`` bound, the matrices and the
        inverse of ``h`` prepared once for the many derivatives of one
        interval.

        Parameters
        ----------
        h : float or ndarray
            Half-length of the interval, s.

        Returns
        -------
        callable
            ``values (..., n) -> d/dt values (..., n)``.
        """
        scale = (1.0 / np.asarray(h, dtype=float))[..., None]
        matrix = self._derivative

        def apply(values):
            out = _product(values, matrix)
            out *= scale
            return out

        return apply

    def antiderivative(self, values, h):
        """``int_a^t`` of the interpolant, at the nodes (zero at ``a``).

        Parameters
        ----------
        values : ndarray, shape (..., n)
            Function values at the nodes.
        h : float or ndarray
            Half-length of the interval, s.

        Returns
        -------
        ndarray, shape (..., n)
        """
        return _product(values, self._antiderivative) * np.asarray(h)[..., None]

    def coefficients(self, values):
        """Chebyshev coefficients of the interpolants of nodal values.

        Parameters
        ----------
        values : ndarray, shape (..., n)
            Function values at the nodes (real or complex).

        Returns
        -------
        ndarray, shape (..., n)
            The coefficients of ``T_0 .. T_{n-1}``: the interpolant at ``x``
            is ``coefficients(values) @ polynomials(x)``.
        """
        return _product(values, self._to_coef_t)

    def polynomials(self, x):
        """The Chebyshev polynomials ``T_0 .. T_{n-1}`` at points ``x``, by their recurrence.

        Parameters
        ----------
        x : ndarray, shape (m,)
            Points on the reference interval.

        Returns
        -------
        ndarray, shape (n, m)
            Row ``k`` is ``T_k(x)``; ``T_{k+1} = 2 x T_k - T_{k-1}`` (Trefethen,
            2013, ch. 3).  Its transpose is the fast orientation of a product
            with many samples and a few functions.
        """
        x = np.asarray(x, dtype=float)
        out = np.empty((self.n,) + x.shape)
        out[0] = 1.0
        out[1] = x
        two_x = x + x
        for k in range(2, self.n):
            np.multiply(two_x, out[k - 1], out=out[k])
            out[k] -= out[k - 2]
        return out

    def tail(self, values):
        """Size of the last two Chebyshev coefficients relative to the largest.

        Parameters
        ----------
        values : ndarray, shape (..., n)
            Function values at the nodes.

        Returns
        -------
        ndarray, shape (...)
            A measure of how well ``n`` nodes resolve the function.
        """
        coef = np.abs(_product(values, self._to_coef.T))
        return np.max(coef[..., -2:], axis=-1) / np.maximum(np.max(coef, axis=-1), 1e-300)


def _product(values, matrix):
    """``values @ matrix`` for a real ``(n, n)`` matrix and real or complex values.

    Complex values are multiplied as interleaved real pairs by ``kron(matrix,
    I2)`` (one real product, read back as complex without a copy): a complex
    product of many short rows goes to a multithreaded complex BLAS kernel,
    which is much slower when the cores are shared (docs/benchmarks.md, "The
    burn")."""
    kind = values.dtype.kind if isinstance(values, np.ndarray) else np.asarray(values).dtype.kind
    if kind != "c":
        return values @ matrix
    pairs = np.ascontiguousarray(values).view(float)
    return (pairs @ _interleaved(matrix)).view(complex)


_INTERLEAVED: dict = {}


def _interleaved(matrix):
    """``kron(matrix, I2)`` of one of the basis matrices, kept (keyed by identity)."""
    key = id(matrix)
    cached = _INTERLEAVED.get(key)
    if cached is None or cached[0] is not matrix:
        if len(_INTERLEAVED) > 64:
            _INTERLEAVED.clear()
        cached = _INTERLEAVED[key] = (matrix, np.ascontiguousarray(np.kron(matrix, np.eye(2))))
    return cached[1]


@functools.cache
def basis(n: int) -> Basis:
    """The shared :class:`Basis` of ``n`` nodes.

    Parameters
    ----------
    n : int
        Number of nodes.

    Returns
    -------
    Basis
    """
    return Basis(n)
