r"""The plant at an interval's nodes, the spin and the rate modes of a burn (numpy).

On an interval the transverse rates ``w = (p, q)`` obey ``w' = A(t) w + u(t)``
with

.. math::

    A = \begin{pmatrix} -\sigma_1 & -a_1 \\ a_2 & -\sigma_2 \end{pmatrix},\quad
    a_1 = \frac{(D_3 - D_2) r + \lambda}{D_1},\;
    a_2 = \frac{(D_3 - D_1) r + \lambda}{D_2},\;
    \sigma_i = \frac{D_i' + \dot m l_e^2}{D_i}

(``docs/theory/burn.md``, eq. (eq-burn-rates-system); ``a1, a2`` are the seed
paper's, eq. (1) linearised).  :func:`rate_modes` gives its frozen
eigenvalues ``-sigma_bar +- i Omega``, the left eigenvector ``l``, the right
eigenvector ``r_+`` and the complex rate ``Lambda`` of the nutation mode
(eq. (eq-burn-nutation)); :func:`spin` solves the axial equation
``d(D3 r)/dt = M3 - mdot re^2 r`` (eq. (eq-burn-spin)).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .series import Calculus, _complex, _nodal

__all__ = ["RateModes", "plant_at_nodes", "rate_modes", "spin"]


def plant_at_nodes(body, load, burn, t, mid):
    """Body, loads and jet damping at an interval's nodes.

    Parameters
    ----------
    body : sequence of 5
        ``D1, D2, D3, lam, mass`` at ignition (kg m^2, N m s, kg); with no
        burn, the constant body.
    load : sequence of 6
        ``M1, M2, M3, f1, f2, f3`` of the loads on the interval (N m, N).
    burn : spinaxis.propulsion.Burn or None
        The motor; its thrust and misalignment torque add to ``load``.
    t : ndarray
        The nodes, s (a trailing node axis).
    mid : float or ndarray
        The interval's midpoint, s: it picks the thrust-table segment.

    Returns
    -------
    body_now : tuple of 5 ndarray
        The body at the nodes (``lam`` is constant).
    load_now : tuple of 6 ndarray
        The loads and the thrust's at the nodes.
    drag : tuple of 3 ndarray
        ``D_i' + mdot l_e^2`` (``D_3' + mdot r_e^2`` for the third), kg m^2/s
        (:attr:`spinaxis.propulsion.BurnState.drag`).
    axial_jet_damping : ndarray
        ``mdot r_e^2``, kg m^2/s.

    Notes
    -----
    ``docs/theory/burn.md``, "The equations of motion of a burning body".
    """
    ones = np.ones(np.shape(t))
    if burn is None:
        body_now = tuple(_nodal(x) * ones for x in body)
        load_now = tuple(_nodal(x) * ones for x in load)
        zero = 0.0 * ones
        return body_now, load_now, (zero, zero, zero), zero
    piece = tuple(_nodal(v) for v in burn.piece(mid))
    now = burn.nodal().state(t, piece)
    shape = ones.shape

    def full(v):
        """``v`` at every node (already there when it has the nodes' shape: a new array of ``state``)."""
        return v if np.shape(v) == shape else v * ones

    body_now = (*(full(d) for d in now.inertia), _nodal(body[3]) * ones, full(now.mass))
    load_now = tuple(_nodal(x) + y for x, y in zip(load, (*now.torque, *now.force)))
    return body_now, load_now, tuple(full(d) for d in now.drag), now.mass_flow * _nodal(burn.re2) * ones


def spin(r_a, axial_torque, inertia3, axial_jet_damping, calculus: Calculus):
    """Spin rate on an interval: ``d(D3 r)/dt = M3 - mdot re^2 r``.

    ``docs/theory/burn.md``, eq. (eq-burn-spin).

    Parameters
    ----------
    r_a : ndarray
        Spin rate at the interval's start, rad/s.
    axial_torque, inertia3, axial_jet_damping : ndarray
        ``M3`` (N m), ``D3`` (kg m^2) and ``mdot re^2`` (kg m^2/s) at the nodes.
    calculus : Calculus
        The interval's calculus.

    Returns
    -------
    ndarray
        ``r`` at the nodes, rad/s.

    Notes
    -----
    With ``y = D3 r`` and the integrating factor ``E = exp(int mdot re^2 /
    D3)``, ``y = (y_a + int E M3) / E``; the ``(D2 - D1) p q`` term of the
    seed paper's eq. (1) is second order and dropped, as in the
    linearisation.
    """
    factor = np.exp(calculus.antiderivative(axial_jet_damping / inertia3))
    momentum = inertia3[..., :1] * np.asarray(r_a)[..., None] + calculus.antiderivative(factor * axial_torque)
    return momentum / factor / inertia3


class RateModes(NamedTuple):
    """The rate modes at an interval's nodes (:func:`rate_modes`).

    ``z = l . w`` is the nutation amplitude; ``p + i q = rho_+ z + rho_-
    conj(z)`` (``docs/theory/burn.md``, eq. (eq-burn-rates)).

    Attributes
    ----------
    omega : ndarray
        ``Omega``, the nutation frequency, rad/s (NaN where the spin is
        unstable, ``Omega^2 < 0``).
    l1, l2 : ndarray
        The left eigenvector ``l = (delta - i Omega, a1)``.
    r_plus1, r_plus2 : ndarray
        The right eigenvector ``r_+`` with ``l . r_+ = 1``:
        ``p = 2 Re(r_plus1 z)``, ``q = 2 Re(r_plus2 z)``.
    nutation_rate : ndarray
        ``Lambda = -sigma_bar + i Omega + l' . r_+``, 1/s.
    rho_plus, rho_minus : ndarray
        ``rho_+ = r_plus1 + i r_plus2`` and ``rho_- = conj(r_plus1) + i conj(r_plus2)``.
    symmetric : ndarray of bool
        Per case: ``rho_-`` is zero at every node (no conjugate mode).
    all_symmetric : bool
        Symmetric in every case.
    mixed : bool
        Symmetric in some cases, not all.
    """

    omega: Any
    l1: Any
    l2: Any
    r_plus1: Any
    r_plus2: Any
    nutation_rate: Any
    rho_plus: Any
    rho_minus: Any
    symmetric: Any
    all_symmetric: bool
    mixed: bool


def rate_modes(body_now, drag, r, calculus: Calculus) -> RateModes:
    """Eigenvalues and eigenvectors of ``A = [[-sigma1, -a1], [a2, -sigma2]]`` at the nodes.

    ``docs/theory/burn.md``, eqs. (eq-burn-rates-system) and (eq-burn-nutation).

    Parameters
    ----------
    body_now : tuple of 5 ndarray
        ``D1, D2, D3, lam, mass`` at the nodes.
    drag : tuple of 3 ndarray
        ``D_i' + mdot l_e^2`` at the nodes, kg m^2/s.
    r : ndarray
        The spin rate at the nodes, rad/s (:func:`spin`).
    calculus : Calculus
        The interval's calculus (for ``l'``).

    Returns
    -------
    RateModes

    Notes
    -----
    With ``l = (delta - i Omega, a1)`` and ``l . r_+ = 1``: ``r_plus1 = i /
    (2 Omega)``, ``r_plus2 = (Omega - i delta) / (2 Omega a1)``, in real
    arithmetic.  ``l`` generalises the seed's ``Pi = s2 p + i s1 q`` (they
    agree up to the factor ``-i s1`` when ``delta = 0``).
    """
    d1, d2, d3, lam = body_now[:4]
    sigma1, sigma2 = drag[0] / d1, drag[1] / d2
    sigma_bar, delta = 0.5 * (sigma1 + sigma2), 0.5 * (sigma1 - sigma2)
    a1 = ((d3 - d2) * r + lam) / d1
    a2 = ((d3 - d1) * r + lam) / d2
    omega_squared = a1 * a2 - delta * delta
    omega = np.sqrt(np.where(omega_squared > 0, omega_squared, np.nan))
    half_inverse_omega = 0.5 / omega  # Im r_plus1
    r_plus2_re = 0.5 / a1
    r_plus2_im = -delta * half_inverse_omega / a1
    # Lambda = -sigma_bar + i Omega + l1' r_plus1 + l2' r_plus2 with l1' = delta' - i Omega', l2' = a1'.
    slow = np.empty((3,) + np.broadcast_shapes(np.shape(delta), np.shape(omega), np.shape(a1)))
    slow[0], slow[1], slow[2] = delta, omega, a1
    d_delta, d_omega, d_a1 = calculus.derivative(slow)
    nutation_rate = _complex(
        -sigma_bar + d_omega * half_inverse_omega + d_a1 * r_plus2_re,
        omega + d_delta * half_inverse_omega + d_a1 * r_plus2_im,
    )
    rho_plus = _complex(-r_plus2_im, half_inverse_omega + r_plus2_re)  # r_plus1 + i r_plus2
    rho_minus = _complex(r_plus2_im, r_plus2_re - half_inverse_omega)  # conj(r_plus1) + i conj(r_plus2)
    symmetric = np.all(np.abs(rho_minus) <= 1e-13 * np.abs(rho_plus), axis=-1, keepdims=True)
    all_symmetric = bool(symmetric.all())
    return RateModes(
        omega=omega,
        l1=_complex(delta, -omega),
        l2=a1,
        r_plus1=_complex(0.0 * omega, half_inverse_omega),
        r_plus2=_complex(r_plus2_re, r_plus2_im),
        nutation_rate=nutation_rate,
        rho_plus=rho_plus,
        rho_minus=rho_minus,
        symmetric=symmetric,
        all_symmetric=all_symmetric,
        mixed=not all_symmetric and bool(symmetric.any()),
    )
