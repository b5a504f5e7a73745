"""Demo step of the optimiser (entry point ``spinaxis.demo_steps``).

``spinaxis demo`` calls :func:`step` after the core's closed-form-versus-
truth comparison: it optimises the scenario (on its burn when it has
``[propulsion]``, as the embedded default does, and its report line says
so), prints the controlled and uncontrolled metrics side by side and writes
the profile, the summary and the figures.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["format_burn", "step"]


def step(out_dir: Path, scenario) -> dict:
    """Optimise ``scenario`` and write ``optimiser_*`` files into ``out_dir``.

    Parameters
    ----------
    out_dir : pathlib.Path
        Demo output folder (exists).
    scenario : Scenario
        The demo's scenario (the embedded default: a burn, designed on the
        burn predictor and checked on the burning truth model).

    Returns
    -------
    dict
        ``summary`` (the optimiser summary), ``files`` (paths written),
        ``report`` (the side-by-side table printed by ``spinaxis demo``) and,
        on a burning scenario, ``burn``: the constant-mass, burn-aware and
        robust designs flown on the burning truth
        (:func:`~spinaxis.controllers.design.robustness.burn_comparison`).
    """
    from spinaxis.jsonio import json_safe

    from . import io
    from .cli import format_report
    from .optimise import optimise
    from .plots import write_figures
    from .verification import compare_trajectories

    out_dir = Path(out_dir)
    result = optimise(scenario)
    profile, summary = io.write_result(result, out_dir / "optimiser_profile.csv", out_dir / "optimiser_summary.json")
    files = {"profile": profile, "summary": summary}
    controlled, uncontrolled = compare_trajectories(scenario, result)
    files.update(write_figures(result, controlled, uncontrolled, os.fspath(out_dir), prefix="optimiser_"))
    report = format_report(result.summary)
    step = {"summary": json_safe(result.to_dict()), "files": files}
    if scenario.propulsion is not None:
        comparison, burn_files = _burn(out_dir, scenario, result)
        files.update(burn_files)
        step["burn"] = json_safe(comparison.to_dict())
        report += "\n" + format_burn(comparison)
    return {**step, "report": report}


def _burn(out_dir: Path, scenario, result):
    """The burn's comparison of designs, its figures and its JSON."""
    from spinaxis.jsonio import write_json

    from .plots import burn_figure, interval_figure
    from .robustness import burn_comparison

    comparison = burn_comparison(scenario, result)
    shown = {k: comparison.tolerances[k] for k in ("coning", "drift") if k in comparison.tolerances}
    files = {
        "burn_coning": burn_figure(
            comparison.runs,
            out_dir / "optimiser_burn_coning.png",
            comparison.tolerances.get("coning"),
            comparison.tail_off,
        ),
        "burn_interval": interval_figure(comparison.curves(), shown, out_dir / "optimiser_burn_interval.png"),
        "burn_summary": str(write_json(out_dir / "optimiser_burn.json", comparison.to_dict())),
    }
    return comparison, files


def format_burn(comparison) -> str:
    """The burn lines of the demo report: each design on the burning truth, across the burn-time interval.

    Parameters
    ----------
    comparison : BurnComparison

    Returns
    -------
    str
        One line per design (nominal burn, then the worst case over the
        interval and whether it meets the requested tolerances), the
        tolerances the robust design reaches at best, and its effort
        against the burn-aware design's.
    """
    tol = comparison.tolerances
    lines = [
        "on the burning truth model (coning rad/s, drift m/s; nominal burn | worst over the burn-time interval "
        f"+-{comparison.level:g} sigma of {comparison.dispersion:.0%}):"
    ]
    for name in comparison.designs:
        nominal = comparison.nominal[name]
        worst = (comparison.worst(name, "coning"), comparison.worst(name, "drift"))
        lines.append(
            f"  {name:<22} {nominal.coning:.2e} {nominal.drift:.2e} | {worst[0]:.2e} {worst[1]:.2e}"
            f"  {'meets' if comparison.met(name) else 'misses'} the tolerances"
        )
    point = comparison.robust
    relaxed = {k: v for k, v in point.tolerances.items() if v != tol.get(k)}
    if relaxed:
        lines.append(
            "  the robust design cannot meet "
            + ", ".join(f"{k} {tol[k]:g}" for k in relaxed)
            + " over the interval within max_torque; it is designed to "
            + ", ".join(f"{k} {v:.3g}" for k, v in relaxed.items())
        )
    effort = comparison.effort
    lines.append(
        f"  the robust design takes {effort['robust design'] / effort['burn-aware design']:.1f}x the effort of the "
        "burn-aware design"
    )
    return "\n".join(lines)
