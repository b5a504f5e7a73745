"""The README's two commands and its Python example run as written.

The README is the landing page: what it tells a new user to type must work.
The example is executed in a temporary folder (it writes a CSV there) and
its printed output is checked; the two commands must be ``make demo`` and
``make test``, and the Makefile must define both (``make docs`` too, which
the README names for the documentation).
"""

from __future__ import annotations

import ast
import math
import re
from pathlib import Path

from clirun import run_script

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", README, flags=re.DOTALL)


def test_readme_names_the_two_commands() -> None:
    (first,) = _blocks("sh")[:1]
    commands = [line.split("#", 1)[0].strip() for line in first.splitlines() if line.strip()]
    assert commands == ["make demo", "make test"]
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    for target in ("demo", "test", "docs"):
        assert re.search(rf"^{target}:", makefile, flags=re.MULTILINE), target


def test_readme_python_example_runs_as_written(tmp_path: Path) -> None:
    (example,) = _blocks("python")
    script = tmp_path / "example.py"
    script.write_text(example, encoding="utf-8")
    run = run_script(script, timeout=120, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.strip().splitlines()
    metrics = ast.literal_eval(lines[0])
    assert set(metrics) == {"coning", "nutation", "pointing", "drift", "vpe"}
    assert all(math.isfinite(value) and value >= 0.0 for value in metrics.values())
    # The closed form against the truth model on the default burn: psi to
    # about 1.6e-6 rad of 3e-3 rad of motion; 1e-5 rad is a loose bound.
    assert 0.0 < float(lines[1]) < 1e-5
    header = (tmp_path / "traj.csv").read_text(encoding="utf-8").splitlines()[0]
    assert header == "t,p,q,r,psi,phi,theta,vx,vy,vz,x,y,z"
