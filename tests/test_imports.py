"""Every module of the installed package imports on its own.

Each module is imported as the first spinaxis import of a fresh process,
so a module that works only because another one was imported first (a
missing import, a circular import that happens to resolve in one order, a
registry filled as a side effect) fails here.  The processes are forked,
one per module, from a parent interpreter that has imported only the
third-party libraries (:data:`PRELOAD`) and no spinaxis module: a module
binds its own names when it runs, so a missing ``import numpy`` still fails
in the child, while the children skip the libraries' own start-up (about
0.4 s of the 0.45 s an interpreter takes for one module).

The walk of the package (:func:`module_names`) is shared with the docstring
and doctest contracts.
"""

from __future__ import annotations

import importlib
import json
import os
import pkgutil
import subprocess
import sys

import pytest

#: Packages whose modules are walked: the core, the scenario package and
#: each feature (``controllers`` and ``estimators`` live outside src/spinaxis,
#: so the walk of ``spinaxis`` alone does not reach them).
PACKAGES = ("spinaxis", "spinaxis.scenario", "spinaxis.montecarlo", "spinaxis.controllers", "spinaxis.estimators")

#: Modules the docstring and doctest walks do not import: ``python -m
#: spinaxis`` runs the command line on import.
NOT_IMPORTED: tuple[str, ...] = ()


def module_names() -> list[str]:
    """Every module of :data:`PACKAGES`, subpackages included, sorted.

    Returns
    -------
    list of str
        Dotted module names, :data:`NOT_IMPORTED` left out.
    """
    names = set()
    for package in PACKAGES:
        module = importlib.import_module(package)
        names.add(package)
        for info in pkgutil.walk_packages(module.__path__, prefix=package + "."):
            if info.name not in NOT_IMPORTED:
                names.add(info.name)
    return sorted(names)


MODULES = module_names()
WORKERS = max(2, min(4, os.cpu_count() or 2))

#: Third-party libraries the forked processes inherit already imported.
PRELOAD = (
    "numpy",
    "scipy.integrate",
    "scipy.interpolate",
    "scipy.linalg",
    "scipy.optimize",
    "scipy.special",
    "scipy.stats",
    "casadi",
    "control",
    "filterpy.kalman",
    "matplotlib",
    "pydantic",
    "dask",
    "tqdm",
)

#: The parent: import PRELOAD, check that no spinaxis module came with it, then import each
#: module in a process of its own (``maxtasksperchild=1``: a new fork per module) and write
#: module -> traceback or None as JSON.
_PARENT = r"""
import importlib, json, multiprocessing, sys, traceback
preload, modules, workers, out = sys.argv[1].split(","), sys.argv[2].split(","), int(sys.argv[3]), sys.argv[4]
for name in preload:
    importlib.import_module(name)
early = sorted(m for m in sys.modules if m == "spinaxis" or m.startswith("spinaxis."))
if early:
    raise SystemExit(f"the preload imported {early}")

def check(module):
    try:
        importlib.import_module(module)
    except BaseException:
        return traceback.format_exc()
    return None

with multiprocessing.get_context("fork").Pool(workers, maxtasksperchild=1) as pool:
    results = pool.map(check, modules, chunksize=1)
with open(out, "w", encoding="utf-8") as file:
    json.dump(dict(zip(modules, results)), file)
"""


def import_each_alone(modules: list[str], cwd: str) -> dict[str, str | None]:
    """Import each of ``modules`` as the first spinaxis import of a forked process.

    Parameters
    ----------
    modules : list of str
        Dotted module names.
    cwd : str
        Working directory (a scratch folder, so it cannot shadow the installed package).

    Returns
    -------
    dict
        Module name -> the traceback of its import, or None when it imported.
    """
    out = os.path.join(cwd, "imports.json")
    args = [",".join(PRELOAD), ",".join(modules), str(WORKERS), out]
    run = subprocess.run(
        [sys.executable, "-c", _PARENT, *args], capture_output=True, text=True, cwd=cwd, timeout=300, check=False
    )
    assert run.returncode == 0, f"the import parent failed:\n{run.stderr}"
    with open(out, encoding="utf-8") as file:
        return json.load(file)


@pytest.fixture(scope="module")
def imports(tmp_path_factory):
    """module -> traceback of its import alone (None when it imported)."""
    return import_each_alone(MODULES, str(tmp_path_factory.mktemp("imports")))


@pytest.mark.slow
@pytest.mark.parametrize("module", MODULES)
def test_module_imports_in_a_fresh_interpreter(module, imports):
    assert imports[module] is None, f"import {module} failed on its own:\n{imports[module]}"


def test_the_walk_reaches_every_package():
    for package in (*PACKAGES, "spinaxis.controllers.design", "spinaxis.controllers.feedback"):
        assert package in MODULES
        assert any(name.startswith(package + ".") for name in MODULES), package


def test_a_broken_module_is_caught(tmp_path):
    """The check itself: an import error in a forked process is a failure, and the others still pass."""
    (tmp_path / "broken_module_for_the_test.py").write_text("import spinaxis.no_such_module\n", encoding="utf-8")
    (tmp_path / "unbound_name_for_the_test.py").write_text("x = np.zeros(3)\n", encoding="utf-8")
    results = import_each_alone(["broken_module_for_the_test", "unbound_name_for_the_test", "json"], str(tmp_path))
    assert "ModuleNotFoundError" in results["broken_module_for_the_test"]
    # numpy is preloaded in the parent, yet a module that never imports it cannot use it.
    assert "NameError" in results["unbound_name_for_the_test"]
    assert results["json"] is None


def test_a_module_that_needs_another_spinaxis_module_first_is_caught(tmp_path):
    """A module that uses ``spinaxis.analytic`` without importing it works only after someone else did."""
    (tmp_path / "leaning_module_for_the_test.py").write_text(
        "import spinaxis\nspinaxis.analytic.nutation_frequency\n", encoding="utf-8"
    )
    results = import_each_alone(["leaning_module_for_the_test"], str(tmp_path))
    assert results["leaning_module_for_the_test"] is not None
