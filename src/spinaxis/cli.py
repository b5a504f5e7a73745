"""Command-line front end: ``spinaxis <command> ...``.

Each command is a :class:`Command` in the :data:`COMMANDS` registry: a name,
help texts, a function that adds its arguments, and a function that runs
it and returns the exit status. A later feature adds a command with::

    register(Command(name="optimise", help=..., description=..., epilog=...,
                     add_arguments=_optimise_arguments, run=_run_optimise))

Commands only parse arguments, call the library and print; the numerics live
in the library modules. Any :class:`~spinaxis.errors.SpinaxisError`, an
unreadable/unwritable file or memory running out ends the program with exit
status 2 and a single line ``spinaxis: error: <message>`` on stderr, without
a traceback (Ctrl-C: one line ``spinaxis: error: interrupted``, status 130).
"""

from __future__ import annotations

import argparse
import sys
import textwrap
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from . import __version__
from .errors import ModelError, SpinaxisError
from .scenario import EXAMPLES, Scenario, default_scenario, default_toml, load_scenario, scenario_to_toml
from .simulate import CHUNK, MODELS

__all__ = [
    "Command",
    "COMMANDS",
    "PLUGIN_GROUP",
    "register",
    "load_plugins",
    "build_parser",
    "main",
    "scenario_from",
    "positive_float",
]

EXIT_OK = 0
EXIT_USAGE = 2
#: Exit status after Ctrl-C (128 + SIGINT), as a shell reports it.
EXIT_INTERRUPTED = 130


@dataclass(frozen=True)
class Command:
    """One ``spinaxis`` subcommand.

    Parameters
    ----------
    name : str
        Subcommand name.
    help : str
        One line shown in ``spinaxis --help``.
    description : str
        Paragraph shown at the top of ``spinaxis <name> --help``.
    epilog : str
        Examples and notes shown at the bottom of ``spinaxis <name> --help``.
    add_arguments : callable
        ``add_arguments(parser)`` adds the command's arguments.
    run : callable
        ``run(args) -> int`` executes the command and returns the exit status.
    """

    name: str
    help: str
    description: str
    epilog: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


#: Registered subcommands, in the order they appear in ``--help``.
COMMANDS: dict[str, Command] = {}


def register(command: Command) -> Command:
    """Add a command to :data:`COMMANDS`.

    Parameters
    ----------
    command : Command
        The command; its name must not be registered yet.

    Returns
    -------
    Command
        ``command``, so that the call can wrap a definition.
    """
    if command.name in COMMANDS:
        raise ValueError(f"command {command.name!r} is already registered")
    COMMANDS[command.name] = command
    return command


#: Entry-point group through which subpackages (``spinaxis.controllers``,
#: ``spinaxis.estimators``) add commands, so the core never imports them.
#: Each entry point names a :class:`Command` or a sequence of them.
PLUGIN_GROUP = "spinaxis.commands"


def load_plugins() -> None:
    """Register the commands declared under :data:`PLUGIN_GROUP`.

    Raises
    ------
    SpinaxisError
        If a declared plugin cannot be imported (a broken installation).
    """
    from importlib.metadata import entry_points

    for ep in sorted(entry_points(group=PLUGIN_GROUP), key=lambda e: e.name):
        if ep.name in COMMANDS:
            continue
        try:
            loaded = ep.load()
        except ImportError as exc:  # a broken install, reported in one line
            raise SpinaxisError(f"command {ep.name!r} could not be loaded ({exc}); reinstall spinaxis") from exc
        for command in loaded if isinstance(loaded, (list, tuple)) else [loaded]:
            if command.name not in COMMANDS:
                register(command)


def scenario_from(path: str | None) -> Scenario:
    """The scenario a command was given.

    Parameters
    ----------
    path : str or None
        Scenario TOML file, or None for the embedded default.

    Returns
    -------
    Scenario
    """
    return default_scenario() if path is None else load_scenario(path)


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0.

    Parameters
    ----------
    text : str
        The argument as typed.

    Returns
    -------
    float

    Raises
    ------
    argparse.ArgumentTypeError
        With a message argparse prints as a one-line usage error.
    """
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0.0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """argparse type: a whole number from 1 to 1024 (an interval count).

    Parameters
    ----------
    text : str
        The argument as typed.

    Returns
    -------
    int

    Raises
    ------
    argparse.ArgumentTypeError
        With a message argparse prints as a one-line usage error.
    """
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if not 1 <= value <= 1024:
        raise argparse.ArgumentTypeError(f"must be from 1 to 1024, got {text!r}")
    return value


# ---------------------------------------------------------------------------
# simulate
# ---------------------------------------------------------------------------


def _simulate_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "scenario",
        nargs="?",
        metavar="SCENARIO",
        help="scenario TOML file (default: the embedded default scenario)",
    )
    parser.add_argument(
        "--model",
        choices=MODELS,
        default="analytic",
        help="analytic: closed forms (default); numeric: nonlinear truth model "
        "(solve_ivp); linear: LTI state-space model",
    )
    parser.add_argument(
        "--out",
        default="traj.csv",
        metavar="CSV",
        help="output trajectory CSV, columns t,p,q,r,psi,phi,theta,vx,vy,vz,x,y,z "
        "in s, rad/s, rad, m/s, m (default: traj.csv)",
    )
    parser.add_argument("--plot", metavar="PNG", help="also write a coning figure (psi, phi trace)")
    parser.add_argument(
        "--second-order",
        action="store_true",
        help="analytic only: include the second-order axial (cosine loss) term",
    )
    parser.add_argument(
        "--intervals",
        type=positive_int,
        metavar="N",
        help="analytic and linear, with a burn or an axial torque: intervals per thrust-table segment "
        "(default 1 for analytic, whose error is then the small-angle one; 64 for linear, frozen per interval)",
    )
    parser.add_argument(
        "--validity-threshold",
        type=positive_float,
        metavar="FRACTION",
        help="analytic and linear: flag the result when the estimate of the small-angle model's own error "
        "passes this fraction of the motion (default 0.01)",
    )
    parser.add_argument(
        "--quiet", action="store_true", help="no progress bar (a long grid is written in chunks with one)"
    )
    parser.add_argument("--rtol", type=positive_float, help="numeric only: relative tolerance (default 1e-10)")
    parser.add_argument("--atol", type=positive_float, help="numeric only: absolute tolerance (default 1e-12)")
    parser.add_argument(
        "--kinematics",
        choices=("euler", "quaternion"),
        help="numeric only: attitude kinematics (default euler; quaternion for large angles)",
    )


def _run_simulate(args: argparse.Namespace) -> int:
    from .simulate import simulate
    from .trajectory import terminal_metrics

    scenario = scenario_from(args.scenario)
    options: dict[str, object] = {}
    if args.second_order:
        options["second_order"] = True
    for name in ("rtol", "atol", "kinematics", "intervals"):
        if getattr(args, name) is not None:
            options[name] = getattr(args, name)
    unused = [
        flag
        for flag, value, models in (
            ("--second-order", args.second_order, ("analytic",)),
            ("--rtol", args.rtol, ("numeric",)),
            ("--atol", args.atol, ("numeric",)),
            ("--kinematics", args.kinematics, ("numeric",)),
            ("--intervals", args.intervals, ("analytic", "linear")),
            ("--validity-threshold", args.validity_threshold, ("analytic", "linear")),
        )
        if value not in (None, False) and args.model not in models
    ]
    if unused:
        raise ModelError(f"{', '.join(unused)}: not used by the {args.model} model")
    if scenario.steps > CHUNK:
        traj, ends = _simulate_in_chunks(scenario, args, options)
    else:
        traj = simulate(scenario, model=args.model, validity_threshold=args.validity_threshold, **options)
        traj.to_csv(args.out)
        ends = traj
    print(f"wrote {args.out} ({scenario.steps} samples, {args.model} model)")
    if args.plot:
        from . import plots

        written = plots.coning_figure([traj], [args.model], args.plot)
        print(f"wrote {written}")
    metrics = terminal_metrics(ends, scenario.body)
    print(
        "terminal: "
        f"coning {metrics['coning']:.4e} rad/s, nutation {metrics['nutation']:.4e} rad, "
        f"pointing {metrics['pointing']:.4e} rad, drift {metrics['drift']:.4e} m/s, "
        f"vpe {metrics['vpe']:.4e} rad"
    )
    if traj.unstable:
        print("note: the linearised spin is unstable (a1 a2 < 0)")
    if traj.validity is not None:
        v = traj.validity
        print(
            f"validity: estimated error of the small-angle model, fraction of the motion: rates {v.rates:.1e}, "
            f"attitude {v.attitude:.1e}, velocity {v.velocity:.1e}" + (" (FLAGGED)" if v.quantities() else "")
        )
    return EXIT_OK


def _simulate_in_chunks(scenario: Scenario, args: argparse.Namespace, options: dict[str, object]):
    """A long grid written piece by piece; returns a coarse trajectory and the two ends.

    The coarse trajectory (:func:`spinaxis.simulate.validity_grid`) carries
    the validity estimate and feeds ``--plot``; the ends give the terminal
    metrics."""
    import numpy as np

    from .csvio import table_writer
    from .progress import progress_bar, report
    from .quantities import CSV_COLUMNS
    from .resources import CSV_BYTES_PER_SAMPLE, check_disk
    from .simulate import simulate, simulate_chunks, validity_grid
    from .trajectory import Trajectory

    check_disk("time.steps", scenario.steps * CSV_BYTES_PER_SAMPLE, args.out)
    coarse = simulate(
        scenario, model=args.model, t=validity_grid(scenario), validity_threshold=args.validity_threshold, **options
    )
    bar = progress_bar(getattr(args, "quiet", False))
    done, first, last = 0, None, None
    try:
        with table_writer(args.out, CSV_COLUMNS) as write:
            for piece in simulate_chunks(scenario, args.model, **options):
                write(piece.table())
                first = piece if first is None else first
                last, done = piece, done + len(piece)
                report(bar, "simulate", done, scenario.steps)
    finally:
        if bar is not None:
            bar.close()
    ends = Trajectory.from_states(
        np.array([first.t[0], last.t[-1]]), np.array([first.states[0], last.states[-1]]), body=scenario.body
    )
    return coarse, ends


register(
    Command(
        name="simulate",
        help="propagate a scenario and write the trajectory as CSV",
        description=(
            "Propagate a scenario (SI units, radians) with one of three models of the "
            "same motion and write the trajectory on the scenario's time grid "
            "(linspace(0, time.duration, time.steps)). With a [propulsion] section the "
            "body burns (variable mass, jet damping, misalignment torque, tail-off); an "
            "axial torque M3 changes the spin. The small-angle models (analytic, linear) "
            "estimate their own error and warn when it passes 1 % of the motion; an "
            "initial tilt beyond 0.5 rad is refused (use --model numeric)."
        ),
        epilog=(
            "examples:\n"
            "  spinaxis simulate --out traj.csv\n"
            "  spinaxis simulate burn.toml --model numeric --rtol 1e-11 --out truth.csv\n"
            "  spinaxis simulate burn.toml --model analytic --plot coning.png\n"
        ),
        add_arguments=_simulate_arguments,
        run=_run_simulate,
    )
)

# ---------------------------------------------------------------------------
# scenario
# ---------------------------------------------------------------------------


def _scenario_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument(
        "file",
        nargs="?",
        metavar="SCENARIO",
        help="validate this scenario file and print it with all defaults filled in",
    )
    group.add_argument(
        "--default",
        action="store_true",
        help="print the embedded default scenario file (a solid-motor burn) with every section's defaults",
    )
    group.add_argument(
        "--example",
        choices=sorted(EXAMPLES),
        help="print a named example scenario file (constant-mass: the seed's body that does not burn)",
    )


def _run_scenario(args: argparse.Namespace) -> int:
    if args.default:
        sys.stdout.write(default_toml())
    elif args.example:
        sys.stdout.write(EXAMPLES[args.example])
    else:
        sys.stdout.write(scenario_to_toml(load_scenario(args.file)))
    return EXIT_OK


register(
    Command(
        name="scenario",
        help="print the default scenario file, or validate one",
        description=(
            "Scenario files are TOML in SI units and radians. Every section except "
            "[body] is optional; omitted values take the defaults printed by "
            "--default. Validation errors name the field, e.g. body.inertia."
        ),
        epilog=(
            "examples:\n"
            "  spinaxis scenario --default > burn.toml\n"
            "  spinaxis scenario --example constant-mass > seed.toml\n"
            "  spinaxis scenario burn.toml      # check it, print with defaults filled in\n"
        ),
        add_arguments=_scenario_arguments,
        run=_run_scenario,
    )
)

# ---------------------------------------------------------------------------
# demo
# ---------------------------------------------------------------------------


def _demo_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        default="demo_output",
        metavar="DIR",
        help="output folder, created if needed (default: demo_output)",
    )


def _run_demo(args: argparse.Namespace) -> int:
    from .demo import format_summary, run_demo

    summary = run_demo(args.out)
    print(format_summary(summary))
    return EXIT_OK


register(
    Command(
        name="demo",
        help="closed form vs truth model on the default scenario, with figures",
        description=(
            "Run the embedded default scenario (a spin-stabilised solid-motor burn) with "
            "the analytic closed forms and the numerical truth model, and write "
            "traj_analytic.csv, traj_numeric.csv, summary.json (terminal metrics, max "
            "abs error per variable, wall times) and PNG figures into DIR."
        ),
        epilog="example:\n  spinaxis demo --out demo_output\n",
        add_arguments=_demo_arguments,
        run=_run_demo,
    )
)

# ---------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with one subparser per registered command.

    Returns
    -------
    argparse.ArgumentParser
    """
    parser = argparse.ArgumentParser(
        prog="spinaxis",
        description=(
            "Dynamics of spinning spacecraft: closed-form small-angle solutions for a "
            "charged, nearly axisymmetric gyrostat under constant body-fixed torques and "
            "forces, with a numerical truth model and a linear state-space model. "
            "Units: SI, angles in radians."
        ),
        epilog="Run 'spinaxis <command> --help' for a command's options and examples.",
    )
    parser.add_argument("--version", action="version", version=f"spinaxis {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="<command>", required=True)
    for command in COMMANDS.values():
        sub = subparsers.add_parser(
            command.name,
            help=command.help,
            description=textwrap.fill(command.description, width=79),
            epilog=command.epilog,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        command.add_arguments(sub)
        sub.set_defaults(_run=command.run)
    return parser


def _error(message: str) -> int:
    one_line = " ".join(str(message).split())
    print(f"spinaxis: error: {one_line}", file=sys.stderr)
    return EXIT_USAGE


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
    one_line = " ".join(str(message).split())
    print(f"spinaxis: warning: {one_line}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 2 on bad input or when memory runs out (one
        ``spinaxis: error:`` line on stderr), the ``exit_code`` attribute of
        the error when it has one, 130 when interrupted (Ctrl-C).
    """
    try:
        load_plugins()
    except SpinaxisError as exc:
        return _error(str(exc))
    parser = build_parser()
    args = parser.parse_args(argv)
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        try:
            return int(args._run(args))
        except SpinaxisError as exc:
            status = _error(str(exc))
            # A subclass may carry its own exit status (3: optimisation failed).
            return int(getattr(exc, "exit_code", status))
        except OSError as exc:
            if exc.filename is not None:
                return _error(f"{exc.filename}: {exc.strerror or exc}")
            return _error(str(exc))
        except MemoryError as exc:
            # The resource checks refuse what cannot fit before it starts; this is the last line of defence.
            return _error(f"out of memory ({exc or 'an allocation failed'}): reduce time.steps, --cases or --duration")
        except KeyboardInterrupt:
            _error("interrupted")
            return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
