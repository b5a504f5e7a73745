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


def _keys(item: pytest.Item) -> set[str]:
    """What ties a test to one worker: the shared session fixtures it uses, and its module
    when it uses a module- or session-scoped fixture of the suite."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return set()
    names = set(info.names_closure)
    keys = names.intersection(SHARED)
    for name in names.difference(CHEAP, SHARED):
        defs = info.name2fixturedefs.get(name)
        if defs and defs[-1].scope in ("module", "package", "session") and _defined_in_tests(defs[-1]):
            keys.add(item.nodeid.split("::", 1)[0])
            break
    return keys


def _groups(items) -> dict[str, str]:
    """Key -> its xdist group: keys that one test holds together are one group.

    A test that uses a module's fixture and a shared session fixture joins the two, so
    neither fixture is built on two workers (the burn-time trade of
    ``test_optimiser_burn.py``, built once, was built twice when one of its tests also
    used ``default_design``)."""
    parent: dict[str, str] = {}

    def root(key: str) -> str:
        while parent.setdefault(key, key) != key:
            key = parent[key]
        return key

    for item in items:
        keys = sorted(_keys(item))
        for key in keys[:1]:
            root(key)
        for other in keys[1:]:
            a, b = root(keys[0]), root(other)
            if a != b:
                parent[max(a, b)] = min(a, b)
    return {key: root(key) for key in parent}


def pytest_collection_modifyitems(config, items) -> None:  # noqa: ARG001 - pytest's hook signature
    """Put the tests that share an expensive fixture in one xdist group (a test's own
    ``xdist_group`` marker wins)."""
    groups = _groups(items)
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            keys = _keys(item)
            if keys:
                item.add_marker(pytest.mark.xdist_group(groups[min(keys)]))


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
