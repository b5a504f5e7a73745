"""``spinaxis closed-loop`` and the closed-loop demo step (entry points in pyproject.toml).

Only argument parsing and printing; the work is done by
:func:`spinaxis.controllers.feedback.loop.closed_loop`.  Bad input (an invalid
``[loop]`` or ``[truth]`` value) raises a :class:`~spinaxis.errors.SpinaxisError`,
which the core CLI reports in one line with exit status 2.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from spinaxis.cli import Command, scenario_from
from spinaxis.controllers.feedback.settings import CONTROLLERS
from spinaxis.progress import progress_bar

__all__ = ["COMMAND", "demo_step", "format_metrics"]


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "scenario", nargs="?", metavar="SCENARIO", help="scenario TOML file (default: the embedded default scenario)"
    )
    parser.add_argument(
        "--controller",
        choices=CONTROLLERS,
        default=None,
        help="overrides loop.controller (default: the scenario's, else mpc)",
    )
    parser.add_argument("--seed", type=int, default=0, metavar="K", help="seed of the sensor noise (default 0)")
    parser.add_argument("--out", default="run.csv", metavar="CSV", help="time series (default run.csv)")
    parser.add_argument(
        "--summary",
        default="summary.json",
        metavar="JSON",
        help="terminal metrics, effort, NEES, LQR poles and margins (default summary.json)",
    )
    parser.add_argument("--plot", metavar="PNG", help="also write a figure")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def format_metrics(result) -> str:
    """One line per terminal metric: controlled, uncontrolled and the reduction.

    Parameters
    ----------
    result : ClosedLoopResult
        The run (its ``metrics``, ``uncontrolled`` and ``reduction``).

    Returns
    -------
    str
        A header and one line per metric, joined by newlines.
    """
    free = {} if result.uncontrolled is None else result.uncontrolled.to_dict()
    ratio = {} if result.reduction is None else result.reduction.to_dict()
    lines = [f"{'metric':<10} {'closed loop':>12} {'uncontrolled':>13} {'reduction':>10}"]
    for name, value in result.metrics.to_dict().items():
        unc, red = free.get(name), ratio.get(name)
        lines.append(
            f"{name:<10} {value:>12.3e} {'-' if unc is None else format(unc, '13.3e'):>13} "
            f"{'-' if red is None else format(red, '9.1f') + 'x':>10}"
        )
    return "\n".join(lines)


def _run(args: argparse.Namespace) -> int:
    from .io import write_run, write_summary
    from .loop import closed_loop

    scenario = scenario_from(args.scenario)
    bar = progress_bar(args.quiet, units={"periods": "period"})
    try:
        result = closed_loop(scenario, args.controller, seed=args.seed, progress=bar)
    finally:
        if bar is not None:
            bar.close()
    write_run(result, args.out)
    write_summary(result, args.summary)
    if args.plot:
        from .plots import closed_loop_figure

        closed_loop_figure([result], args.plot)
    print(
        f"closed loop ({result.controller}), {result.periods} periods at {result.settings.control_rate:g} Hz, "
        f"{result.real_time_factor:.1f}x real time"
    )
    print(format_metrics(result))
    print(
        f"peak torque {result.peak_torque_Nm:.3g} N m, effort {result.control_effort_Nms:.4g} N m s, "
        f"final NEES {result.nees_final:.3g} (n = {result.nees_dof})"
    )
    print(f"wrote {args.out}, {args.summary}" + (f", {args.plot}" if args.plot else ""))
    return 0


COMMAND = Command(
    name="closed-loop",
    help="fly a scenario in closed loop (truth plant, sensors, kf, MPC/LQR/open loop, actuators)",
    description="Closed-loop simulation against the [truth] plant: nonlinear truth model (burning "
    "with [propulsion], its motor changed by the [truth] motor keys), noisy sensors, the kf, an MPC, "
    "LQR or open-loop controller on the model and saturating (optionally on-off) torquers with one "
    "control period of delay.",
    epilog="Outputs: run.csv (truth state, est_<name>, cmd_M1,cmd_M2,app_M1,app_M2) and "
    "summary.json (true terminal metrics, effort, peak torque, final NEES, LQR poles and margins).",
    add_arguments=_arguments,
    run=_run,
)


def demo_step(out_dir: Path, scenario) -> dict:
    """Demo: the scenario closed loop with MPC, beside the open-loop profile.

    ``spinaxis demo`` gives the burning default (docs/theory/burn.md): the MPC then
    predicts with the burn and the profile is designed on it.

    Parameters
    ----------
    out_dir : pathlib.Path
        Folder for ``closed_loop_mpc.csv`` and ``closed_loop.png``.
    scenario : spinaxis.scenario.Scenario

    Returns
    -------
    dict
        ``mpc``, ``open`` and ``uncontrolled`` terminal metrics (name to
        value), the ``files`` written and a ``report`` string.
    """
    from .io import write_run
    from .loop import closed_loop
    from .plots import closed_loop_figure

    out_dir = Path(out_dir)
    mpc = closed_loop(scenario, "mpc", seed=0)
    opened = closed_loop(scenario, "open", seed=0, uncontrolled=False)
    files = {
        "run": str(write_run(mpc, out_dir / "closed_loop_mpc.csv")),
        "figure": str(out_dir / "closed_loop.png"),
    }
    closed_loop_figure([mpc, opened], files["figure"], labels=["mpc", "open loop"])
    plant = "burning truth plant" if scenario.propulsion is not None else "truth plant"
    lines = [
        f"closed loop ({plant}, kf, 5 Hz): MPC beside the open-loop profile",
        f"{'metric':<10} {'mpc':>11} {'open loop':>11} {'uncontrolled':>13}",
    ]
    terminal = {
        "mpc": mpc.metrics.to_dict(),
        "open": opened.metrics.to_dict(),
        "uncontrolled": mpc.uncontrolled.to_dict(),
    }
    for name, value in terminal["mpc"].items():
        lines.append(
            f"{name:<10} {value:>11.3e} {terminal['open'][name]:>11.3e} {terminal['uncontrolled'][name]:>13.3e}"
        )
    return {**terminal, "files": files, "report": "\n".join(lines)}


#: Run after the optimiser's demo step (see spinaxis.demo.demo_steps).
demo_step.order = 90
