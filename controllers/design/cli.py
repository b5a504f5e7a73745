"""``spinaxis optimise``: the torque-profile optimiser on the command line.

Registered through the ``spinaxis.commands`` entry point (the core never
imports this package). An infeasible or failed solve raises
:class:`~spinaxis.controllers.design.errors.OptimisationError`, which the core CLI
prints as one line and turns into exit status 3.
"""

from __future__ import annotations

import argparse

from spinaxis.cli import Command, scenario_from
from spinaxis.quantities import METRIC_NAMES, METRIC_UNITS

__all__ = ["COMMAND", "format_report"]

#: Unit shown by the progress bar per stage of :func:`~spinaxis.controllers.design.optimise.optimise`.
_PROGRESS_UNITS = {"starts": "start", "corners": "body", "uncontrolled": "body", "interval": "body"}


def _fmt(value) -> str:
    return "-" if value is None else f"{value:.3e}"


def format_report(summary: dict) -> str:
    """Controlled against uncontrolled metrics, side by side.

    Parameters
    ----------
    summary : dict
        :attr:`~spinaxis.controllers.design.optimise.OptimisationResult.summary`.

    Returns
    -------
    str
        A few lines of text: solver line (saying when the design predicts a
        burn), then one row per metric with the tolerance, predicted (closed
        form), verified (truth model) and uncontrolled (truth model) values
        and their ratio (the reduction); a robust design adds its worst
        verified metrics and its cost against the nominal design's.
    """
    burn = summary.get("burn")
    plant = "" if not burn else f" on the burn ({burn['burnout_s']:g} s, {burn['propellant_kg']:.4g} kg of propellant)"
    head = (
        f"{summary['mode']} design{plant}, {summary['solver']}: {summary['status']}, "
        f"{summary['iterations']} iterations, {summary['wall_time_s']:.3f} s; "
        f"{summary['cost_kind']} {summary['cost']:.6g} {summary['cost_unit']}"
    )
    if summary.get("corrections"):
        head += f" ({summary['corrections']} truth-model correction(s))"
    lines = [head]
    title = (
        f"{'metric':<9} {'unit':<6} {'tolerance':>10} {'predicted':>10} {'verified':>10} "
        f"{'uncontrolled':>12} {'unc./ver.':>10}"
    )
    lines += [title, "-" * len(title)]
    tol = summary.get("tolerances", {})
    for name in METRIC_NAMES:
        pred = summary["predicted"][name]
        ver = None if summary["verified"] is None else summary["verified"][name]
        unc = None if summary["uncontrolled"] is None else summary["uncontrolled"][name]
        ratio = "-" if ver in (None, 0.0) or unc is None else f"{unc / ver:.3g}x"
        lines.append(
            f"{name:<9} {METRIC_UNITS[name]:<6} {_fmt(tol.get(name)):>10} {_fmt(pred):>10} {_fmt(ver):>10} "
            f"{_fmt(unc):>12} {ratio:>10}"
        )
    robust = summary.get("robust")
    if robust and robust.get("worst_verified"):
        worst = robust["worst_verified"]
        interval = robust.get("interval")
        where = "" if interval is None else f" and {len(interval['points'])} across the burn-time interval"
        lines.append(
            f"robust: {len(robust['cases'])} bodies{where}; worst verified "
            + ", ".join(f"{k} {_fmt(worst[k])}" for k in tol)
            + ("; tolerances met" if robust.get("met") else "; tolerances missed")
        )
        if interval is not None:
            lines.append(
                "worst over the burn-time interval: "
                + ", ".join(
                    f"{k} {_fmt(w['value'])} at a burn-time error of {w['burn_time']:+.3%} (t = {w['time']:.4g} s)"
                    for k, w in interval["worst"].items()
                    if k in ("coning", "drift")
                )
            )
    if robust and robust.get("nominal_cost") is not None:
        ratio = robust.get("robustness_cost")
        lines.append(
            f"robustness costs {summary['cost_kind']} {summary['cost']:.6g} against {robust['nominal_cost']:.6g} "
            f"{summary['cost_unit']} for the nominal design" + ("" if ratio is None else f" ({ratio:.3g}x)")
        )
    return "\n".join(lines)


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "scenario",
        nargs="?",
        metavar="SCENARIO",
        help="scenario TOML file with a [control] section (default: the embedded default scenario)",
    )
    parser.add_argument(
        "--out",
        default="profile.csv",
        metavar="CSV",
        help="torque profile, columns t_start,t_end,M1,M2 in s, s, N m, N m: the control only (default: profile.csv)",
    )
    parser.add_argument(
        "--summary",
        default="summary.json",
        metavar="JSON",
        help="solver, status, iterations, wall time, cost and the predicted / verified / uncontrolled "
        "terminal metrics (default: summary.json)",
    )
    parser.add_argument(
        "--plot",
        metavar="PNG",
        help="also draw the torque profile, coning and transverse velocity, controlled against uncontrolled",
    )
    parser.add_argument(
        "--solver",
        choices=("ipopt", "qp"),
        help="override control.solver: ipopt, or qp (convex path: segments mode, effort cost)",
    )
    parser.add_argument("--segments", type=int, metavar="N", help="override control.segments")
    parser.add_argument("--mode", choices=("segments", "pulses"), help="override control.mode")
    parser.add_argument("--warm-start", metavar="CSV", help="start from a profile CSV written by an earlier run")
    parser.add_argument(
        "--no-verify", action="store_true", help="skip the truth-model check (verified and uncontrolled become null)"
    )
    parser.add_argument(
        "--quiet", action="store_true", help="no progress bar (pulse-mode starts, robust-corner truth runs)"
    )


def _run(args: argparse.Namespace) -> int:
    from spinaxis.progress import progress_bar

    from . import io
    from .diagnostics import interval_miss
    from .optimise import optimise
    from .verification import compare_trajectories

    scenario = scenario_from(args.scenario)
    overrides = {}
    if args.segments is not None:
        overrides["segments"] = args.segments
    if args.mode is not None:
        overrides["mode"] = args.mode
    warm = io.read_warm_start(args.warm_start) if args.warm_start else None
    bar = progress_bar(args.quiet, units=_PROGRESS_UNITS)
    try:
        result = optimise(
            scenario, verify=not args.no_verify, warm_start=warm, solver=args.solver, progress=bar, **overrides
        )
    finally:
        if bar is not None:
            bar.close()
    written = io.write_result(result, args.out, args.summary)
    if args.plot:
        from .plots import optimisation_figure

        controlled, uncontrolled = compare_trajectories(scenario, result)
        written.append(optimisation_figure(result, controlled, uncontrolled, args.plot))
    print(format_report(result.summary))
    print("wrote " + ", ".join(written))
    missed = interval_miss(result)
    if missed is not None:
        raise missed
    return 0


COMMAND = Command(
    name="optimise",
    help="design the transverse torque profile that nulls coning and drift",
    description=(
        "Find control torques (M1, M2) on the scenario's [control] segments, or on-off pulses, "
        "that meet the terminal tolerances on coning, drift, pointing and nutation at the least "
        "effort or fuel within max_torque. The predictor is the closed-form model inside a "
        "CasADi problem (IPOPT, or the convex QP path), the burn's closed form when the scenario "
        "has [propulsion]; the profile is then re-checked on the nonlinear (burning) truth model. "
        "Exit status 3 when the solve fails or a tolerance cannot be met, and, with [control.robust] "
        "burn_time, when the worst case over the burn-time interval misses a tolerance (the profile and "
        "the summary are written first)."
    ),
    epilog=(
        "examples:\n"
        "  spinaxis optimise --out profile.csv --summary summary.json --plot fig.png\n"
        "  spinaxis optimise burn.toml --solver qp --segments 80\n"
        "  spinaxis optimise burn.toml --mode pulses --warm-start profile.csv --quiet\n"
        "\n"
        "scenario section (defaults shown):\n"
        "  [control]\n"
        '  segments = 40            axes = ["x", "y"]      max_torque = [50.0, 50.0]  # N m\n'
        '  cost = "effort"          mode = "segments"      pulses = 2\n'
        "  [control.terminal]       coning = 1e-5 (rad/s), drift = 1e-3 (m/s), pointing = 1e-4 (rad)\n"
        "  [control.robust]         inertia = 0.03, rotor_momentum = 0.0, burn_time = 0.0  # relative 1-sigma\n"
    ),
    add_arguments=_arguments,
    run=_run,
)
