r"""Closed-form predictor of the burning motion: adiabatic modes (numpy).

The seed's closed form (:mod:`spinaxis.analytic`, the seed paper's eqs. (3)
to (29)) holds for constant mass, inertia, spin and loads.  In a burn the
inertias shrink, jet damping acts, the thrust and its misalignment torque
follow the thrust curve and the spin changes (``docs/theory/burn.md``, "The
equations of motion of a burning body").  The linearised equations then
have slowly varying coefficients; this package solves them in closed form
by following the forced response adiabatically and propagating only the
free motion (``docs/theory/burn.md``, "The adiabatic closed form"; the
symbols below are that page's).

Formulation
-----------
On an interval where every coefficient is smooth (between rows of the
thrust table and breakpoints of the loads) the transverse rates
``w = (p, q)`` obey ``w' = A(t) w + u(t)`` (eq. (eq-burn-rates-system)).
The nutation amplitude ``z = l . w`` along the left eigenvector ``l`` of the
frozen ``A`` obeys ``z' = Lambda z + g`` (eq. (eq-burn-nutation)); the term
``l' . r_-`` that couples ``z`` to its conjugate is zero for a symmetric
body and is neglected (order ``(D1 - D2)/D1`` times the slow rate).  The
spin follows ``d(D3 r)/dt = M3 - mdot re^2 r`` (eq. (eq-burn-spin)).

Every forced integral is of the form ``int e^{Psi} h`` with a fast phase
rate ``mu = Psi'`` and a slow forcing ``h``; integrating by parts gives the
adiabatic series ``e^{Psi} K`` (eq. (eq-burn-series)), whose terms shrink
like ``(d/dt)/mu``.  Every state component is then a quasi-static part plus
free modes (nutation ``e^{Phi}``, precession ``e^{-i vartheta}``) whose
constants are fixed by the state at the interval's start
(eq. (eq-burn-constants)) and projected again at the next interval, where a
jump in the forcing is the real excitation (the thrust tail-off).
Non-oscillatory integrals (the thrust along the tilted axis, the rocket
equation) and the phases ``Phi = int Lambda``, ``vartheta = int r`` are
taken exactly on the interval's Chebyshev interpolant
(:mod:`spinaxis.chebyshev`).

With constant coefficients every derivative vanishes and the solution is
the seed's closed form; :func:`spinaxis.analytic.propagate_schedule` uses
its divided-difference form there, exact at the singular cases, and this
package only where the body burns or the spin changes.

Modules
-------
:mod:`~spinaxis.burn.series`
    The adiabatic series on the nodes of one interval and the node count.
:mod:`~spinaxis.burn.modes`
    The plant at the nodes, the spin and the rate modes.
:mod:`~spinaxis.burn.forced`
    The forced response: an interval's slow
    :class:`~spinaxis.burn.forced.Coefficients`.
:mod:`~spinaxis.burn.slow`
    The modal constants and the slow parts of the state.
:mod:`~spinaxis.burn.sampler`
    The slow parts at sample times and the state assembled from them.
:mod:`~spinaxis.burn.kernels`
    The public kernels: intervals, trajectories, final states, affine maps.
:mod:`~spinaxis.burn.accuracy`
    The truncation as fractions of each quantity's motion, and the error a
    closed-form run reports.

Where it holds
--------------
The series needs ``|mu|`` large against the coefficients' rates: ``Omega``,
``r`` and ``r + Omega`` away from zero (``r - Omega`` instead for a
symmetric prolate body, whose rates the conjugate mode carries, and both
for a non-symmetric body; ``docs/theory/burn.md``, "The adiabatic closed form"), a
stable spin (``Omega^2 > 0``), and coefficients that
change slowly on the nutation time scale.  Each interval's
``error`` (:class:`~spinaxis.burn.forced.Coefficients`) is the size of the
last kept term of every series relative to the first (the first term left
out where round-off keeps only the leading one; and the Chebyshev tail of
the phase rates), times the interval's ``reach``: the truncation error in
units of the quasi-static scale.
:func:`~spinaxis.burn.kernels.propagate_schedule` and
:func:`~spinaxis.burn.kernels.final_state` return its worst value over the
largest reach of the run, per case: a fraction of the run's motion
(``docs/theory/burn.md``, eq. (eq-burn-reach)); an unstable spin gives an
infinite estimate.  :func:`~spinaxis.burn.accuracy.truncation_fractions`
turns it into fractions of each quantity's motion and
:func:`~spinaxis.burn.accuracy.reported_error` adds the small-angle
estimate (eq. (eq-burn-reported)).  Nothing refines the
intervals automatically (``subdivide`` cuts each thrust-table segment into
equal parts).  :func:`spinaxis.analytic.propagate_schedule` refuses a
result whose estimate reaches :data:`spinaxis.guard.SERIES_LIMIT` with a
:class:`~spinaxis.errors.ModelError` that points to the numeric model, and
so do :func:`spinaxis.analytic.final_state`,
:func:`~spinaxis.burn.kernels.final_state`,
:func:`~spinaxis.burn.kernels.affine_map` and
:func:`~spinaxis.burn.kernels.affine_final_state` (one rule,
:func:`spinaxis.guard.closed_form`; ``check=False`` skips it for speed).
"""

from __future__ import annotations

from .accuracy import reported_error, truncation_fractions
from .forced import Coefficients, Parts, coefficients
from .kernels import (
    AFFINE_LOAD,
    AFFINE_STATE,
    COAST_NODES,
    affine_final_state,
    affine_map,
    final_state,
    intervals,
    propagate_interval,
    propagate_schedule,
)
from .modes import spin
from .series import NODES, ORDER, nodes_for, run_truncation

__all__ = [
    "NODES",
    "ORDER",
    "COAST_NODES",
    "AFFINE_STATE",
    "AFFINE_LOAD",
    "nodes_for",
    "run_truncation",
    "Coefficients",
    "Parts",
    "coefficients",
    "spin",
    "propagate_interval",
    "intervals",
    "propagate_schedule",
    "final_state",
    "affine_map",
    "affine_final_state",
    "truncation_fractions",
    "reported_error",
]
