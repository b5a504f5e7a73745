"""Fixtures the whole suite shares, and how the suite is spread over workers.

``make test`` runs the suite with pytest-xdist (``-n auto --dist loadgroup``).
A module- or session-scoped fixture is built once per worker, so every test
that uses one is put in one xdist group (:func:`pytest_collection_modifyitems`):
the tests of a module that share a module fixture run on one worker, and the
tests of several modules that share a session fixture of this file run on one
worker too.  Tests with only function-scoped fixtures go wherever a worker is
free.

The session fixtures here are expensive objects the suite reads in more
than one test: the optimised designs of the two shipped scenarios (the
optimiser tests) and one run of ``spinaxis demo`` (the command-line and the
optimiser tests).  Each is defined once, here.
"""

from __future__ import annotations

import inspect
import os
import subprocess
from pathlib import Path

import pytest

# One BLAS thread per process.  With a worker on every core, a multi-threaded
# BLAS oversubscribes them, and its threads spin while they wait (the filters'
# small matrix exponentials ran several times slower beside another worker
# than alone).  Set here, before pytest-xdist starts its workers and before
# any test starts a subprocess, so all of them inherit it; a value the
# caller set is kept.
for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

TESTS = Path(__file__).resolve().parent

#: Session fixtures of this file that several modules share: their tests form one group each.
SHARED = ("constant_mass_design", "default_design", "demo")

#: Module fixtures that cost nothing to build again (a scratch folder with the environment set,
#: a kernelspec file): they do not tie their tests to one worker.
CHEAP = ("work", "kernel_environment")


def _defined_in_tests(fixturedef) -> bool:
    try:
        return Path(inspect.getfile(fixturedef.func)).resolve().is_relative_to(TESTS)
    except (TypeError, OSError):
        return False


def _group(item: pytest.Item) -> str | None:
    """The xdist group of a test: a shared session fixture's name, else its module when it
    uses a module- or session-scoped fixture of the suite, else None."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return None
    names = set(info.names_closure)
    for name in SHARED:
        if name in names:
            return name
    for name in names.difference(CHEAP):
        defs = info.name2fixturedefs.get(name)
        if defs and defs[-1].scope in ("module", "package", "session") and _defined_in_tests(defs[-1]):
            return item.nodeid.split("::", 1)[0]
    return None


def pytest_collection_modifyitems(config, items) -> None:  # noqa: ARG001 - pytest's hook signature
    """Put the tests that share an expensive fixture in one xdist group (a test's own
    ``xdist_group`` marker wins)."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            group = _group(item)
            if group is not None:
                item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture(scope="session")
def constant_mass_design():
    """The optimised design of the constant-mass example, verified on the truth model."""
    from spinaxis.controllers.design.optimise import optimise
    from spinaxis.scenario import example_scenario

    return optimise(example_scenario("constant-mass"))


@pytest.fixture(scope="session")
def default_design():
    """The optimised design of the burning default, verified on the truth model."""
    from spinaxis.controllers.design.optimise import optimise
    from spinaxis.scenario import default_scenario

    return optimise(default_scenario())


@pytest.fixture(scope="session")
def demo(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """``spinaxis demo --out <folder>`` run once: the folder and the finished process."""
    out = tmp_path_factory.mktemp("demo") / "demo"
    from clirun import run_cli

    result = run_cli("demo", "--out", str(out), timeout=600)
    return out, result
