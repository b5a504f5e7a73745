"""Figures of the optimiser: torque profile, coning and transverse velocity.

Every figure compares the controlled run with the uncontrolled one. The
numbers come from :func:`spinaxis.controllers.design.verification.compare_trajectories`
(the truth model by default); this module only draws (matplotlib, Agg
canvas, no global pyplot state).  Log axes span the decades the data
reach: from the first meaningful value (the samples after ``t = 0``, where
the drift is exactly zero, and each curve's terminal value) to the largest,
the tolerance included.  Every axis names its unit.
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from spinaxis.quantities import METRIC_UNITS

__all__ = [
    "make_optimisation_figure",
    "make_corners_figure",
    "make_trade_figure",
    "trade_figure",
    "make_burn_figure",
    "burn_figure",
    "corners_figure",
    "make_interval_figure",
    "interval_figure",
    "draw_torque_profile",
    "draw_coning",
    "draw_transverse_velocity",
    "optimisation_figure",
    "write_figures",
]

_CONTROLLED = {"color": "tab:blue", "label": "controlled"}
_UNCONTROLLED = {"color": "tab:gray", "label": "uncontrolled", "alpha": 0.8}

#: Percentile of the positive samples taken as the bottom of a log axis (a
#: single sample passing close to zero does not stretch the axis).
_LOW_PERCENTILE = 1.0
#: Room left above and below the data on a log axis (a factor).
_LOG_MARGIN = 1.5


def _steps(profile, column):
    t = np.concatenate([profile[:, 0], profile[-1:, 1]])
    values = np.concatenate([profile[:, column], profile[-1:, column]])
    return t, values


def draw_torque_profile(ax, result) -> None:
    """Control torque (solid) and disturbance torque (dashed) per axis, N m.

    Parameters
    ----------
    ax : matplotlib Axes
    result : OptimisationResult
    """
    profile = result.profile
    disturbance = np.array([(a, b, load[0], load[1]) for a, b, load in result.problem.disturbance])
    for column, name, color in ((2, "M1", "tab:blue"), (3, "M2", "tab:orange")):
        t, values = _steps(profile, column)
        ax.step(t, values, where="post", color=color, label=f"{name} control")
        td, vd = _steps(disturbance, column)
        ax.step(td, vd, where="post", color=color, linestyle="--", alpha=0.6, label=f"{name} disturbance")
    for bound in result.problem.max_torque:
        ax.axhline(bound, color="k", linewidth=0.5, linestyle=":")
        ax.axhline(-bound, color="k", linewidth=0.5, linestyle=":")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("torque (N m)")
    ax.set_title(f"torque profile ({result.problem.mode}, {result.problem.cost})")
    ax.legend(fontsize="small", ncol=2)


def draw_coning(ax, controlled, uncontrolled, tolerance=None) -> None:
    """Coning rate ``sqrt(p^2 + q^2)`` against time, log scale, rad/s.

    Parameters
    ----------
    ax : matplotlib Axes
    controlled, uncontrolled : Trajectory
    tolerance : float, optional
        Terminal coning tolerance (rad/s), drawn at the final time.
    """
    values = [np.hypot(traj.p, traj.q) for traj in (uncontrolled, controlled)]
    _log_curves(ax, (uncontrolled.t, controlled.t), values, tolerance)
    ax.set_ylabel(f"coning sqrt(p^2+q^2) ({METRIC_UNITS['coning']})")
    ax.set_title("coning")


def draw_transverse_velocity(ax, controlled, uncontrolled, tolerance=None) -> None:
    """Transverse velocity change ``|(v1, v2)(t) - (v1, v2)(0)|``, log scale, m/s.

    Parameters
    ----------
    ax : matplotlib Axes
    controlled, uncontrolled : Trajectory
    tolerance : float, optional
        Terminal drift tolerance (m/s).
    """
    values = []
    for traj in (uncontrolled, controlled):
        dv = traj.velocity[:, :2] - traj.velocity[0, :2]
        values.append(np.hypot(dv[:, 0], dv[:, 1]))
    _log_curves(ax, (uncontrolled.t, controlled.t), values, tolerance)
    ax.set_ylabel(f"transverse velocity change ({METRIC_UNITS['drift']})")
    ax.set_title("transverse velocity (drift)")


def _log_curves(ax, times, values, tolerance) -> None:
    """Uncontrolled and controlled curves on a log axis, with the tolerance line."""
    for t, v, style in zip(times, values, (_UNCONTROLLED, _CONTROLLED)):
        ax.semilogy(t, _positive(v), **style)
    if tolerance is not None:
        ax.axhline(tolerance, color="tab:red", linestyle=":", label="tolerance")
    _log_limits(ax, [v[1:] for v in values], tolerance)
    ax.set_xlabel("t (s)")
    ax.legend(fontsize="small")


def _positive(values) -> np.ndarray:
    """The values with the non-positive ones masked (a log axis cannot show them)."""
    values = np.asarray(values, dtype=float)
    return np.where(values > 0.0, values, np.nan)


def _log_limits(ax, values, tolerance=None) -> None:
    """Y limits of a log axis: the decades the positive data reach.

    The bottom is the lowest of the :data:`_LOW_PERCENTILE` percentile of
    the samples, the last sample of each curve (the terminal value) and the
    tolerance; the top is the largest sample or the tolerance.
    """
    curves = [_positive(np.ravel(v)) for v in values]
    marks = [] if tolerance is None else [float(tolerance)]
    marks += [float(c[-1]) for c in curves if c.size and np.isfinite(c[-1])]
    samples = np.concatenate(curves or [np.zeros(0)])
    samples = samples[np.isfinite(samples)]
    if not samples.size and not marks:
        return
    floor = [float(np.percentile(samples, _LOW_PERCENTILE))] if samples.size else []
    low = min(floor + marks)
    high = max(float(np.max(samples, initial=-np.inf)), *marks) if marks else float(np.max(samples))
    ax.set_ylim(low / _LOG_MARGIN, high * _LOG_MARGIN)


def _save(fig: Figure, path) -> str:
    from spinaxis.atomic import replacing

    if fig.canvas is None or not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    fig.tight_layout()
    with replacing(path, "wb") as handle:
        fig.savefig(handle, format="png", dpi=110)
    return os.fspath(path)


def make_optimisation_figure(result, controlled, uncontrolled) -> Figure:
    """Three panels: torque profile, coning, transverse velocity.

    Parameters
    ----------
    result : OptimisationResult
    controlled, uncontrolled : Trajectory
        From :func:`~spinaxis.controllers.design.verification.compare_trajectories`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    tol = result.problem.tolerances
    fig = Figure(figsize=(8.0, 9.0))
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1)
    draw_torque_profile(axes[0], result)
    draw_coning(axes[1], controlled, uncontrolled, tol.get("coning"))
    draw_transverse_velocity(axes[2], controlled, uncontrolled, tol.get("drift"))
    fig.tight_layout()
    return fig


def optimisation_figure(result, controlled, uncontrolled, path) -> str:
    """:func:`make_optimisation_figure` written as a PNG file.

    Parameters
    ----------
    result : OptimisationResult
    controlled, uncontrolled : Trajectory
    path : str or path-like

    Returns
    -------
    str
        The path written.
    """
    return _save(make_optimisation_figure(result, controlled, uncontrolled), path)


def make_corners_figure(labels, designs, tolerances) -> Figure:
    """Terminal metrics of several designs at every body of a robust problem.

    Parameters
    ----------
    labels : sequence of str
        Body labels (``"nominal"``, ``"D1+ D2- D3+"``...).
    designs : dict
        ``{design name: list of metric dicts, one per body}`` (from
        :func:`~spinaxis.controllers.design.verification.evaluate_profile`).
    tolerances : dict
        ``{metric: tolerance}``; one panel per metric, the tolerance drawn.

    Returns
    -------
    matplotlib.figure.Figure
    """
    names = list(tolerances)
    fig = Figure(figsize=(10.0, 2.6 * len(names) + 0.6))
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(len(names), 1))
    x = np.arange(len(labels))
    width = 0.8 / max(1, len(designs))
    for ax, name in zip(axes, names):
        drawn = []
        for k, (design, metrics) in enumerate(designs.items()):
            values = _positive([m[name] for m in metrics])
            ax.bar(x + (k - (len(designs) - 1) / 2) * width, values, width, label=design)
            drawn.append(values)
        ax.axhline(tolerances[name], color="tab:red", linestyle=":", label="tolerance")
        ax.set_yscale("log")
        _log_limits(ax, drawn, tolerances[name])
        ax.set_ylabel(f"{name} ({METRIC_UNITS[name]})")
        ax.set_xticks(x)
        ax.set_xticklabels(labels, rotation=30, fontsize="small")
        ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[-1].set_xlabel("body (nominal, then the dispersion corners)")
    axes[0].set_title("truth-model terminal metrics at the dispersion corners")
    fig.tight_layout()
    return fig


#: Line styles of :func:`make_interval_figure`, in the order the designs are given.
_INTERVAL_STYLES = ({"color": "tab:gray"}, {"color": "tab:orange"}, {"color": "tab:blue"}, {"color": "tab:green"})


def make_interval_figure(curves, tolerances) -> Figure:
    """Terminal metrics of several designs against the burn-time error, across the interval.

    Parameters
    ----------
    curves : dict
        ``{design name: {"burn_time": [...], metric: [...]}}``: relative
        burn-time errors and, at each, the truth-model metric (the worse of
        its burnout and the end of its horizon), for example
        :meth:`~spinaxis.controllers.design.verification.IntervalCheck.curve`.
    tolerances : dict
        ``{metric: tolerance}``; one panel per metric (its unit,
        :data:`spinaxis.quantities.METRIC_UNITS`), the tolerance drawn.

    Returns
    -------
    matplotlib.figure.Figure
        Log y axes over the decades the curves reach; the x axis is the
        burn-time error in percent of the nominal burn time.
    """
    names = list(tolerances)
    fig = Figure(figsize=(8.0, 2.8 * len(names) + 0.6))
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(len(names), 1, sharex=True))
    for ax, name in zip(axes, names):
        drawn = []
        for k, (design, curve) in enumerate(curves.items()):
            errors = 100.0 * np.asarray(curve["burn_time"], dtype=float)
            values = _positive(curve[name])
            ax.semilogy(errors, values, ".-", label=design, **_INTERVAL_STYLES[k % len(_INTERVAL_STYLES)])
            drawn.append(values)
        ax.axhline(tolerances[name], color="tab:red", linestyle=":", label="tolerance")
        _log_limits(ax, drawn, tolerances[name])
        ax.set_ylabel(f"{name} ({METRIC_UNITS[name]})")
        ax.legend(fontsize="small")
    axes[-1].set_xlabel("burn-time error (% of the nominal burn time)")
    axes[0].set_title("truth-model terminal metrics across the burn-time interval")
    fig.tight_layout()
    return fig


def interval_figure(curves, tolerances, path) -> str:
    """:func:`make_interval_figure` written as a PNG file.

    Parameters
    ----------
    curves, tolerances
        As :func:`make_interval_figure`.
    path : str or path-like
        PNG file to write.

    Returns
    -------
    str
        The path written.
    """
    return _save(make_interval_figure(curves, tolerances), path)


def _trade_panel(ax, percent, points, name, ylabel) -> None:
    """One metric of the trade study against the dispersion: met (filled) and relaxed (open) designs."""
    values = _positive([np.nan if getattr(p, name) is None else getattr(p, name) for p in points])
    met = np.array([p.met for p in points])
    ax.plot(percent, values, color="tab:blue", linewidth=0.8)
    ax.plot(percent[met], values[met], "o", color="tab:blue", label="tolerances met over the interval")
    ax.plot(percent[~met], values[~met], "o", mfc="none", color="tab:red", label="best achievable (relaxed)")
    requested = [p.requested.get(name) for p in points if p.requested.get(name) is not None]
    tolerance = requested[0] if requested else None
    if tolerance is not None:
        ax.axhline(tolerance, color="tab:red", linestyle=":", label="requested tolerance")
    ax.set_yscale("log")
    _log_limits(ax, [values], tolerance)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize="small")


def make_trade_figure(points) -> Figure:
    """The burn-time trade study: worst coning, worst drift and effort against the dispersion.

    Parameters
    ----------
    points : sequence of TradePoint
        From :func:`~spinaxis.controllers.design.robustness.burn_time_trade`.

    Returns
    -------
    matplotlib.figure.Figure
        Three panels sharing a log axis of the relative 1-sigma dispersion
        (%): the worst truth-model coning (rad/s) and drift (m/s) over the
        cases with the requested tolerances, and the cost of the robust
        and of the nominal design.
    """
    points = list(points)
    percent = np.array([100.0 * p.dispersion for p in points])
    fig = Figure(figsize=(7.0, 8.5))
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    _trade_panel(axes[0], percent, points, "coning", f"worst coning ({METRIC_UNITS['coning']})")
    _trade_panel(axes[1], percent, points, "drift", f"worst drift ({METRIC_UNITS['drift']})")
    kind, unit = (points[0].cost_kind, points[0].cost_unit) if points else ("effort", "N^2 m^2 s")
    cost = _positive([np.nan if p.cost is None else p.cost for p in points])
    nominal = _positive([np.nan if p.nominal_cost is None else p.nominal_cost for p in points])
    axes[2].plot(percent, cost, "o-", color="tab:blue", label="robust design")
    axes[2].plot(percent, nominal, "s--", color="tab:gray", label="nominal design")
    axes[2].set_yscale("log")
    _log_limits(axes[2], [cost, nominal])
    axes[2].set_ylabel(f"{kind} ({unit})")
    axes[2].legend(fontsize="small")
    axes[2].set_xscale("log")
    if percent.size:
        axes[2].set_xlim(percent.min() / _LOG_MARGIN, percent.max() * _LOG_MARGIN)
    axes[2].set_xlabel("burn-time dispersion, relative 1-sigma (%)")
    level = points[0].level if points else 3.0
    axes[0].set_title(f"robust design, worst case over +-{level:g} sigma of burn time (truth model)")
    fig.tight_layout()
    return fig


#: Line styles of :func:`make_burn_figure`, in the order the designs are given.
_BURN_STYLES = (
    {"color": "tab:gray", "alpha": 0.8},
    {"color": "tab:orange"},
    {"color": "tab:blue"},
    {"color": "tab:green"},
)


def make_burn_figure(runs, tolerance=None, tail_off=None) -> Figure:
    """Coning through the burn of several designs flown on the burning truth.

    Parameters
    ----------
    runs : dict
        ``{label: Trajectory}`` (for example uncontrolled, the constant-mass
        design and the burn-aware design, each on the burning truth model).
    tolerance : float, optional
        Terminal coning tolerance, rad/s.
    tail_off : tuple of 2 float, optional
        Start and end of the thrust tail-off, s (shaded).

    Returns
    -------
    matplotlib.figure.Figure
        Coning ``sqrt(p^2 + q^2)`` (rad/s, log scale) against time (s).
    """
    fig = Figure(figsize=(7.5, 4.2))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    values = []
    for (label, traj), style in zip(runs.items(), _BURN_STYLES * 2):
        coning = np.hypot(traj.p, traj.q)
        ax.semilogy(traj.t, _positive(coning), label=label, **style)
        values.append(coning[1:])
    if tail_off is not None:
        ax.axvspan(*tail_off, color="tab:red", alpha=0.08, label="thrust tail-off")
    if tolerance is not None:
        ax.axhline(tolerance, color="tab:red", linestyle=":", label="tolerance")
    _log_limits(ax, values, tolerance)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"coning sqrt(p^2+q^2) ({METRIC_UNITS['coning']})")
    ax.set_title("coning through the burn (burning truth model)")
    ax.legend(fontsize="small")
    fig.tight_layout()
    return fig


def burn_figure(runs, path, tolerance=None, tail_off=None) -> str:
    """:func:`make_burn_figure` written as a PNG file.

    Parameters
    ----------
    runs : dict
        ``{label: Trajectory}``.
    path : str or path-like
    tolerance : float, optional
        rad/s.
    tail_off : tuple of 2 float, optional
        s.

    Returns
    -------
    str
        The path written.
    """
    return _save(make_burn_figure(runs, tolerance, tail_off), path)


def corners_figure(labels, designs, tolerances, path) -> str:
    """:func:`make_corners_figure` written as a PNG file.

    Parameters
    ----------
    labels, designs, tolerances
        As :func:`make_corners_figure`.
    path : str or path-like

    Returns
    -------
    str
        The path written.
    """
    return _save(make_corners_figure(labels, designs, tolerances), path)


def trade_figure(points, path) -> str:
    """:func:`make_trade_figure` written as a PNG file.

    Parameters
    ----------
    points : sequence of TradePoint
    path : str or path-like

    Returns
    -------
    str
        The path written.
    """
    return _save(make_trade_figure(points), path)


def write_figures(result, controlled, uncontrolled, out_dir, prefix: str = "") -> dict[str, str]:
    """One PNG per panel plus the combined figure, in ``out_dir``.

    Parameters
    ----------
    result : OptimisationResult
    controlled, uncontrolled : Trajectory
    out_dir : str or path-like
        Existing folder.
    prefix : str, default ""
        File-name prefix.

    Returns
    -------
    dict
        ``{"torque_profile", "coning", "transverse_velocity", "optimisation"}`` -> path.
    """
    tol = result.problem.tolerances
    out = {}
    for name, draw in (
        ("torque_profile", lambda ax: draw_torque_profile(ax, result)),
        ("coning", lambda ax: draw_coning(ax, controlled, uncontrolled, tol.get("coning"))),
        ("transverse_velocity", lambda ax: draw_transverse_velocity(ax, controlled, uncontrolled, tol.get("drift"))),
    ):
        fig = Figure(figsize=(7.0, 3.6))
        draw(fig.subplots())
        out[name] = _save(fig, os.path.join(out_dir, f"{prefix}{name}.png"))
    out["optimisation"] = optimisation_figure(
        result, controlled, uncontrolled, os.path.join(out_dir, f"{prefix}optimisation.png")
    )
    return out
