"""Decision variables and torque profiles, both ways.

The solver's decision is the torque of each axis on each segment (N m,
segments mode) or the pulse switching times (s, pulse mode); the profile is
the rows ``t_start, t_end, M1, M2`` (s, s, N m, N m) of
:mod:`spinaxis.torque_profile`.  :func:`decode` turns a solve into both,
:func:`segment_torques` averages a profile back onto the segments (a warm
start), and :func:`profile_integrals` gives the effort and the impulse of a
profile.
"""

from __future__ import annotations

import numpy as np

from .problem import DesignProblem
from .transcription import Transcription

__all__ = ["segment_profile", "pulse_list", "pulse_profile", "decode", "segment_torques", "profile_integrals"]


def segment_profile(problem: DesignProblem, torques: np.ndarray) -> np.ndarray:
    """Profile rows of segment torques.

    Parameters
    ----------
    problem : DesignProblem
    torques : ndarray, shape (segments * len(axes),)
        Torque of axis ``j`` on segment ``k`` at ``k * len(axes) + j``, N m.

    Returns
    -------
    ndarray, shape (segments, 4)
        ``t_start, t_end, M1, M2``; 0 on an axis without a torquer.
    """
    edges = problem.edges
    na = len(problem.axes)
    rows = np.zeros((problem.segments, 4))
    rows[:, 0], rows[:, 1] = edges[:-1], edges[1:]
    for j, index in enumerate(problem.axis_index):
        rows[:, 2 + index] = torques[j::na]
    return rows


def pulse_list(problem: DesignProblem, times: np.ndarray, signs) -> list[dict]:
    """The pulses of switching times and signs.

    Parameters
    ----------
    problem : DesignProblem
    times : ndarray
        On and off times (s) in the layout of
        :func:`~spinaxis.controllers.design.predictors.pulse_predictor`.
    signs : sequence of sequences of float
        Sign of each pulse per axis.

    Returns
    -------
    list of dict
        ``{"axis", "t_on", "t_off", "torque"}`` per pulse (s, s, N m).
    """
    K = problem.pulses
    pulses = []
    for j, axis in enumerate(problem.axes):
        for k in range(K):
            on = float(np.clip(times[j * 2 * K + 2 * k], 0.0, problem.duration))
            off = float(np.clip(times[j * 2 * K + 2 * k + 1], on, problem.duration))
            pulses.append(
                {"axis": axis, "t_on": on, "t_off": off, "torque": float(signs[j][k] * problem.max_torque[j])}
            )
    return pulses


def pulse_profile(problem: DesignProblem, pulses: list[dict]) -> np.ndarray:
    """Profile rows of pulses: one row per interval between switching times.

    Parameters
    ----------
    problem : DesignProblem
    pulses : list of dict
        From :func:`pulse_list`.

    Returns
    -------
    ndarray, shape (n, 4)
        Rows tiling ``[0, duration]`` (the gaps between pulses hold zero).
    """
    T = problem.duration
    points = sorted({0.0, T} | {p["t_on"] for p in pulses} | {p["t_off"] for p in pulses})
    rows = []
    for a, b in zip(points[:-1], points[1:]):
        if b - a <= 1e-12 * T:
            continue
        mid = 0.5 * (a + b)
        m = [0.0, 0.0]
        for p in pulses:
            if p["t_on"] <= mid < p["t_off"]:
                m["xy".index(p["axis"])] += p["torque"]
        rows.append((a, b, m[0], m[1]))
    rows = np.array(rows, dtype=float)
    rows[1:, 0] = rows[:-1, 1]
    return rows


def decode(tr: Transcription, out: dict) -> tuple[np.ndarray, np.ndarray, list[dict] | None]:
    """Decision, profile and pulses of a solve (clipped to the bounds, times ordered).

    Parameters
    ----------
    tr : Transcription
    out : dict
        A :func:`~spinaxis.controllers.design.solvers.solve_transcription` result.

    Returns
    -------
    decision : ndarray
        Torques (N m) or switching times (s).
    profile : ndarray, shape (n, 4)
    pulses : list of dict or None
        Pulse mode only.
    """
    problem = tr.problem
    decision = tr.physical(out["x"])
    if problem.mode == "segments":
        bound = np.tile(problem.max_torque, problem.segments)
        decision = np.clip(decision, -bound, bound)
        return decision, segment_profile(problem, decision), None
    K = problem.pulses
    decision = np.clip(decision, 0.0, problem.duration)
    for j in range(len(problem.axes)):  # enforce the ordering exactly
        block = decision[j * 2 * K : (j + 1) * 2 * K]
        decision[j * 2 * K : (j + 1) * 2 * K] = np.maximum.accumulate(block)
    pulses = pulse_list(problem, decision, tr.signs)
    return decision, pulse_profile(problem, pulses), pulses


def segment_torques(problem: DesignProblem, profile: np.ndarray) -> np.ndarray:
    """Mean torque of a profile on each control segment, within the bounds.

    Parameters
    ----------
    problem : DesignProblem
    profile : ndarray, shape (n, 4)
        Rows ``t_start, t_end, M1, M2``.

    Returns
    -------
    ndarray, shape (segments * len(axes),)
        N m, in the layout of :func:`segment_profile` (each segment gets the
        profile's impulse over it divided by its length).
    """
    edges = problem.edges
    na = len(problem.axes)
    torques = np.zeros(problem.segments * na)
    for j, index in enumerate(problem.axis_index):
        for k in range(problem.segments):
            a, b = edges[k], edges[k + 1]
            overlap = np.clip(np.minimum(profile[:, 1], b) - np.maximum(profile[:, 0], a), 0.0, None)
            torques[k * na + j] = float(np.sum(overlap * profile[:, 2 + index]) / (b - a))
    bound = np.tile(problem.max_torque, problem.segments)
    return np.clip(torques, -bound, bound)


def profile_integrals(profile: np.ndarray) -> tuple[float, float]:
    """Effort and impulse of a profile.

    Parameters
    ----------
    profile : ndarray, shape (n, 4)
        Rows ``t_start, t_end, M1, M2``.

    Returns
    -------
    effort : float
        ``integral M1^2 + M2^2 dt``, N^2 m^2 s.
    impulse : float
        ``integral |M1| + |M2| dt``, N m s (the fuel cost).
    """
    widths = profile[:, 1] - profile[:, 0]
    effort = float(np.sum(widths * (profile[:, 2] ** 2 + profile[:, 3] ** 2)))
    impulse = float(np.sum(widths * (np.abs(profile[:, 2]) + np.abs(profile[:, 3]))))
    return effort, impulse
