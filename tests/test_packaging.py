"""Packaging: a real wheel carries spinaxis and both root-level subpackages.

The wheel is built from a clean copy of the source tree (so stale ``build/``
output cannot leak into it), installed with ``pip --target`` into an empty
folder, and imported from there in a fresh interpreter.
"""

from __future__ import annotations

import ast
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SUBPACKAGES = ("spinaxis.controllers", "spinaxis.estimators")
_IGNORE = shutil.ignore_patterns(
    ".venv",
    ".git",
    "build",
    "dist",
    "*.egg-info",
    "__pycache__",
    ".hypothesis",
    ".pytest_cache",
    "demo_output",
    "notebooks",
    "tests",
)


def _run(args: list[str], **kwargs) -> subprocess.CompletedProcess:
    result = subprocess.run(args, capture_output=True, text=True, timeout=600, **kwargs)
    assert result.returncode == 0, f"{args}\n{result.stdout}\n{result.stderr}"
    return result


@pytest.mark.slow
def test_wheel_installs_and_imports_all_three_packages(tmp_path: Path) -> None:
    source = tmp_path / "source"
    shutil.copytree(ROOT, source, ignore=_IGNORE)
    dist = tmp_path / "dist"
    _run([sys.executable, "-m", "build", "--wheel", "--outdir", str(dist), str(source)])
    wheels = list(dist.glob("spinaxis-*.whl"))
    assert len(wheels) == 1, wheels

    target = tmp_path / "site"
    _run([sys.executable, "-m", "pip", "install", "--no-deps", "--target", str(target), str(wheels[0])])

    probe = textwrap.dedent(
        """
        import json, sys
        import spinaxis, spinaxis.controllers, spinaxis.estimators, spinaxis.cli
        print(json.dumps({
            "spinaxis": spinaxis.__file__,
            "controllers": spinaxis.controllers.__file__,
            "estimators": spinaxis.estimators.__file__,
            "version": spinaxis.__version__,
            "scenario_ok": spinaxis.example_scenario("constant-mass").steps == 2001,
        }))
        """
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(target)
    result = _run([sys.executable, "-c", probe], env=env, cwd=tmp_path)
    info = json.loads(result.stdout)
    for key in ("spinaxis", "controllers", "estimators"):
        assert Path(info[key]).resolve().is_relative_to(target.resolve()), (key, info[key])
    assert info["version"] == "0.1.0"
    assert info["scenario_ok"] is True
    assert (target / "bin" / "spinaxis").exists()  # console script


def test_editable_install_imports_the_subpackages() -> None:
    import spinaxis.controllers
    import spinaxis.estimators

    assert Path(spinaxis.controllers.__file__).resolve() == ROOT / "controllers" / "__init__.py"
    assert Path(spinaxis.estimators.__file__).resolve() == ROOT / "estimators" / "__init__.py"


def test_import_is_light() -> None:
    probe = (
        "import sys, spinaxis; "
        "heavy = [m for m in ('matplotlib', 'casadi') if m in sys.modules]; "
        "print(','.join(heavy))"
    )
    result = _run([sys.executable, "-c", probe])
    assert result.stdout.strip() == ""


def test_public_api_is_explicit() -> None:
    import spinaxis

    expected = {
        "load_scenario",
        "default_scenario",
        "simulate",
        "Trajectory",
        "terminal_metrics",
        "Body",
        "Loads",
        "State",
        "Charge",
        "Segment",
        "ScenarioError",
        "ModelError",
    }
    assert expected <= set(spinaxis.__all__)
    for name in spinaxis.__all__:
        assert hasattr(spinaxis, name), name


def test_core_never_imports_controllers_or_estimators() -> None:
    offenders = []
    for path in sorted((ROOT / "src" / "spinaxis").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                names = [base] + [f"{base}.{alias.name}" for alias in node.names]
            for name in names:
                parts = name.replace("spinaxis.", "").lstrip(".").split(".")
                if parts and parts[0] in ("controllers", "estimators"):
                    offenders.append(f"{path.relative_to(ROOT)}: {name}")
    assert offenders == []
