"""Mutated input files, and the checks every fuzzed run must pass.

Shared by ``tests/test_fuzz_scenario.py`` and ``tests/test_fuzz_csv.py``.
A fuzzed input either runs, or is refused with one
:class:`~spinaxis.errors.SpinaxisError` whose one-line message names the
field (``body.inertia``) or the file position (``path:line``); any other
exception, a run over :data:`TIME_LIMIT` seconds or a NaN or infinity in an
output file is a failure.  :data:`OUTCOMES` counts what happened, by suite
and by kind.

The mutations work on three levels: a parsed document (a TOML table tree
or a CSV table) whose values are replaced, deleted or added; the text
written back from it; and the bytes of that text (encodings, a BOM, CRLF,
truncation, stray bytes).  Everything is drawn by hypothesis, so a seeded
run (``derandomize=True``) generates the same files every time.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import datetime
import io
import json
import math
import re
import signal
import subprocess
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import clirun
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from spinaxis.errors import InputFileError, ModelError, ScenarioError, SpinaxisError

__all__ = [
    "FUZZ",
    "TIME_LIMIT",
    "OUTCOMES",
    "Case",
    "Hang",
    "time_limit",
    "run_case",
    "run_cli",
    "toml_dumps",
    "toml_mutations",
    "csv_mutations",
    "byte_mutations",
    "assert_finite_csv",
    "assert_finite_json",
    "design_and_write",
    "summary",
    "EXTREME",
    "TABLES",
    "durations",
    "spins",
    "thrust_table",
    "run_direct",
]

#: Longest a single fuzzed case may run, s.
TIME_LIMIT = 10.0

#: Settings of every fuzz test: the same files on every run, no example database, no deadline
#: (:data:`TIME_LIMIT` bounds each case instead).
FUZZ = settings(
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.large_base_example],
)

#: Outcomes so far: ``OUTCOMES[suite][kind]``, kind ``"ran"`` or ``"rejected <Error>"``.
OUTCOMES: dict[str, Counter] = {}


@dataclass(frozen=True)
class Case:
    """One fuzzed input file: its bytes and how it was made (for failure reports)."""

    data: bytes
    note: str

    def write(self, path: Path) -> Path:
        path.write_bytes(self.data)
        return path


# ---------------------------------------------------------------------------
# Running a case
# ---------------------------------------------------------------------------


class Hang(BaseException):
    """A case ran past :data:`TIME_LIMIT` (a BaseException, so no ``except Exception`` swallows it)."""


@contextlib.contextmanager
def time_limit(seconds: float = TIME_LIMIT) -> Iterator[None]:
    """Raise :class:`Hang` in the block after ``seconds`` of wall time (main thread, POSIX).

    A long call inside C code is interrupted only when it returns to Python;
    :func:`run_case` also checks the elapsed time afterwards.
    """

    def expire(signum, frame):  # noqa: ARG001 - the signal handler's signature
        raise Hang(f"still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


_WHOLE_FILE = re.compile(r"no data rows|no samples|empty file")
_DOTTED = re.compile(r"\b([A-Za-z_][\w-]*)(\[\d+\])*\.[A-Za-z_]")


def names_field_or_position(message: str, paths: Sequence[str], roots: Sequence[str]) -> bool:
    """Whether a one-line error message names a field or a file position.

    Parameters
    ----------
    message : str
        The message (``str(exc)``, or the CLI's line without its prefix).
    paths : sequence of str
        The input files: ``path:line`` of one of them is a position.
    roots : sequence of str
        Top-level names a field may start with (scenario sections, option
        names such as ``--cases``).
    """
    for path in paths:
        if re.search(re.escape(path) + r":\d+", message):
            return True
        # The file itself: unreadable as UTF-8 TOML (the reason gives the line), or without rows.
        if message.startswith(path + ": ") and (re.search(r"\bline \d+", message) or _WHOLE_FILE.search(message)):
            return True
    head = message.split(": ", 1)[0]
    for root in roots:
        for name in (root, json.dumps(root, ensure_ascii=False)):  # a key that is not bare is quoted
            if head == name or head.startswith((name + ".", name + "[")):
                return True
    return any(m.group(1) in roots for m in _DOTTED.finditer(message))


def _check_error(exc: SpinaxisError, paths: Sequence[str], roots: Sequence[str]) -> None:
    text = str(exc)
    assert "\n" not in text, f"error message spans lines: {text!r}"
    if isinstance(exc, InputFileError):
        assert exc.path in paths, f"names another file: {text!r}"
        # A file without a line to point at (no rows at all) is named as a whole.
        assert exc.line is not None or _WHOLE_FILE.search(exc.reason), f"no file position in {text!r}"
        return
    if isinstance(exc, ScenarioError) and exc.field in paths:
        # The file itself: unreadable as UTF-8 TOML; the reason gives where.
        assert re.search(r"line \d+|byte \d+", exc.reason), f"no position in {text!r}"
        return
    assert names_field_or_position(text, paths, roots), f"names no field or file position: {text!r}"


def _count(suite: str, outcome: str) -> str:
    OUTCOMES.setdefault(suite, Counter())[outcome] += 1
    return outcome


def run_case(
    suite: str,
    call: Callable[[], Any],
    case: Case,
    *,
    paths: Sequence[str],
    roots: Sequence[str],
) -> str:
    """Run ``call()`` on one fuzzed input and count the outcome.

    Parameters
    ----------
    suite : str
        Key of :data:`OUTCOMES`.
    call : callable
        Reads the input and runs what uses it; it checks its own outputs.
        It may return a string: the outcome to count instead of ``"ran"``.
    case : Case
        The input (its note goes into a failure message).
    paths : sequence of str
        Input file paths, for the position check of an error.
    roots : sequence of str
        Names a refused input's field may start with.

    Returns
    -------
    str
        ``"ran"`` (or what ``call`` returned) or ``"rejected <ErrorClass>"``.

    Raises
    ------
    AssertionError
        On any exception that is not a SpinaxisError, a hang, or an error
        message that names neither a field nor a position.
    """
    shown = f"\ninput ({case.note}): {case.data[:400]!r}"
    start = time.perf_counter()
    try:
        with time_limit():
            done = call()
        outcome = done if isinstance(done, str) else "ran"
    except SpinaxisError as exc:
        try:
            _check_error(exc, paths, roots)
        except AssertionError as bad:
            raise AssertionError(f"{bad}{shown}") from exc
        outcome = f"rejected {type(exc).__name__}"
    except Hang as exc:
        raise AssertionError(f"hang: {exc}{shown}") from None
    except OSError as exc:
        # A file the input names (montecarlo.profile) that cannot be read: the command line reports it
        # in one line that names the file.
        assert exc.filename is not None, f"{type(exc).__name__} without a file name: {exc}{shown}"
        outcome = f"rejected {type(exc).__name__}"
    except Exception as exc:
        raise AssertionError(f"{type(exc).__name__} is not a SpinaxisError: {exc}{shown}") from exc
    elapsed = time.perf_counter() - start
    assert elapsed <= TIME_LIMIT, f"took {elapsed:.1f} s{shown}"
    return _count(suite, outcome)


def run_cli(
    suite: str,
    args: Sequence[str],
    case: Case,
    *,
    cwd: Path,
    paths: Sequence[str],
    roots: Sequence[str],
    env: dict[str, str] | None = None,
) -> subprocess.CompletedProcess:
    """Run ``spinaxis ARGS`` in a subprocess: exit 0, or exit 2 with one error line naming a field or position.

    Parameters
    ----------
    suite : str
        Key of :data:`OUTCOMES`.
    args : sequence of str
        Command-line arguments after ``spinaxis``.
    case : Case
        The input, for a failure message.
    cwd : pathlib.Path
        Working folder of the run.
    paths, roots : sequence
        As for :func:`run_case`.
    env : dict, optional
        Environment of the run.

    Returns
    -------
    subprocess.CompletedProcess
        The finished run (the caller checks the files of a run that exits 0).
    """
    try:
        result = clirun.run_cli(*args, cwd=cwd, timeout=TIME_LIMIT, env=env)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"hang: spinaxis {' '.join(args)}\ninput ({case.note}): {case.data[:400]!r}") from None
    where = f"spinaxis {' '.join(args)} -> {result.returncode}\nstderr: {result.stderr}\ninput ({case.note}): "
    where += repr(case.data[:400])
    lines = result.stderr.splitlines()
    one_line = len(lines) == 1 and lines[0].startswith("spinaxis: error: ")
    message = lines[0].removeprefix("spinaxis: error: ") if one_line else ""
    if result.returncode == 0 and "Traceback" not in result.stderr:
        outcome = "exit 0"
    elif result.returncode == 2 and one_line and names_field_or_position(message, paths, roots):
        outcome = "exit 2"
    else:
        raise AssertionError(where)
    _count(suite, outcome)
    return result


def summary() -> str:
    """:data:`OUTCOMES` as text, one suite a line."""
    lines = []
    for suite, counts in sorted(OUTCOMES.items()):
        total = sum(counts.values())
        parts = ", ".join(f"{kind} {n}" for kind, n in sorted(counts.items()))
        lines.append(f"{suite}: {total} cases ({parts})")
    return "\n".join(lines)


def design_and_write(scenario, out: Path, warm_start=None) -> str | None:
    """Design on ``scenario`` (no truth verification), write the profile and summary and check both.

    Returns
    -------
    str or None
        ``"ran: no feasible design (exit 3)"`` when the tolerances cannot be
        met (an outcome, not a failure), else None.
    """
    from spinaxis.controllers.design import io
    from spinaxis.controllers.design.optimise import optimise

    try:
        result = optimise(scenario, warm_start=warm_start, verify=False)
    except SpinaxisError as exc:
        if getattr(exc, "exit_code", 2) == 3:
            return "ran: no feasible design (exit 3)"
        raise
    profile, summary_path = io.write_result(result, out / "profile.csv", out / "summary.json")
    assert_finite_csv(Path(profile))
    assert_finite_json(
        Path(summary_path), nullable=("verified", "uncontrolled", "pulses", "impulse_budget", "worst_verified")
    )
    return None


# ---------------------------------------------------------------------------
# Output checks
# ---------------------------------------------------------------------------


def assert_finite_csv(path: Path, optional: Sequence[str] = ()) -> int:
    """Every field of a written CSV is a finite number; only ``optional`` columns may be empty.

    Returns
    -------
    int
        Number of data rows.
    """
    with open(path, encoding="utf-8", newline="") as handle:
        rows = list(csv.reader(handle))
    header, body = rows[0], rows[1:]
    assert body, f"{path}: no data rows"
    for line, row in enumerate(body, start=2):
        assert len(row) == len(header), f"{path}:{line}: {len(row)} fields for {len(header)} columns"
        for name, cell in zip(header, row):
            if not cell:
                assert name in optional, f"{path}:{line}: empty {name}"
                continue
            value = float(cell)
            assert math.isfinite(value), f"{path}:{line}: {name} = {cell}"
    return len(body)


def _leaves(value: Any, where: str) -> Iterator[tuple[str, Any]]:
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _leaves(item, f"{where}.{key}")
    elif isinstance(value, list):
        for k, item in enumerate(value):
            yield from _leaves(item, f"{where}[{k}]")
    else:
        yield where, value


def assert_finite_json(path: Path, nullable: Sequence[str] = ()) -> None:
    """No NaN or infinity in a written JSON file, and no null except at the ``nullable`` keys.

    ``json_safe`` writes a non-finite number as null, so a null where a
    number belongs is a NaN in disguise.
    """

    def refuse(token: str) -> Any:
        raise AssertionError(f"{path}: {token} in the JSON")

    data = json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)
    for where, value in _leaves(data, ""):
        if value is None:
            assert any(where.endswith("." + key) or f".{key}." in where for key in nullable), f"{path}: null at {where}"
        elif isinstance(value, float):
            assert math.isfinite(value), f"{path}: {value} at {where}"


# ---------------------------------------------------------------------------
# Values: odd numbers, wrong types
# ---------------------------------------------------------------------------

#: Numbers at and beyond the edges of what a physical input can be.
ODD_NUMBERS = (
    1e-12,
    1e9,
    1e-300,
    1e30,
    5e-324,
    1e300,
    1.7976931348623157e308,
    0.0,
    -0.0,
    -1.0,
    -1e-12,
    -1e9,
    -5e-324,
    -1.7976931348623157e308,
    1,
    0,
    -1,
    2**63 - 1,
    -(2**63),
    10**30,
    math.nan,
    math.inf,
    -math.inf,
)

#: Values of the wrong type for a number, a vector or a table.
WRONG_TYPES = (
    True,
    False,
    "",
    "x",
    "1.0",
    "nan",
    [],
    [1.0],
    [1.0, 2.0],
    [1.0, 2.0, 3.0, 4.0],
    [[1.0, 2.0, 3.0]],
    [1.0, "x", 3.0],
    ["a", "b", "c"],
    [math.nan, math.nan, math.nan],
    [math.inf, 1.0, 1.0],
    [True, False, True],
    {},
    {"a": 1.0},
    {"uniform": [-1.0, 1.0]},
    {"uniform": [1.0, -1.0]},
    {"uniform": "x"},
    datetime.date(1979, 5, 27),
    datetime.time(7, 32),
    datetime.datetime(1979, 5, 27, 7, 32, tzinfo=datetime.UTC),
    [0.0] * 1000,
    [1e308, 1e308, 1e308],
    [5e-324, 5e-324, 5e-324],
    [-1.0, -1.0, -1.0],
    [0.0, 0.0, 0.0],
    [[0.0, 1.0], [0.0, 2.0]],
    [[0.0, 1.0], [1.0]],
    [[1.0, 1.0], [0.0, 1.0]],
)

numbers = st.one_of(
    st.sampled_from(ODD_NUMBERS),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
)
#: Integers for an integer key: the edges of int64, around zero, and plausible counts.
integers = st.one_of(
    st.sampled_from((1, 2, 3, 7, 10**4, 0, -1, 2**31, 2**53 + 1, 2**63 - 1, -(2**63), 10**9)),
    st.integers(min_value=-1000, max_value=100_000),
)
#: Floats for a real key: the odd ones and any float at all.
floats = st.one_of(st.sampled_from([x for x in ODD_NUMBERS if isinstance(x, float)]), st.floats())
values = st.one_of(numbers, st.sampled_from(WRONG_TYPES), st.text(max_size=8))


def _same_kind(value: Any) -> st.SearchStrategy:
    """Numbers of the type of ``value`` (an int key gets integers, a real key floats), sometimes any number."""
    kind = integers if isinstance(value, int) else floats
    return st.one_of(kind, kind, kind, numbers)


#: Factors a number (or each number of an array) is multiplied by.
SCALES = (-1.0, 0.0, 1e300, 1e-300, 1e6, 1e-6, 1e3, -1e3, 1.0 + 1e-15, 2.0, 0.5)


def _scaled(value: Any, factor: float) -> Any:
    """``value`` times ``factor``, elementwise for arrays of numbers."""
    if isinstance(value, bool):
        return value
    if isinstance(value, int) and math.isfinite(value * factor):
        return int(value * factor)  # an integer key stays an integer
    if isinstance(value, (int, float)):
        return value * factor
    if isinstance(value, list):
        return [_scaled(v, factor) for v in value]
    return value


# ---------------------------------------------------------------------------
# TOML documents
# ---------------------------------------------------------------------------

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(key: str) -> str:
    return key if _BARE.match(key) else json.dumps(key, ensure_ascii=False)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, (datetime.date, datetime.time)):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_key(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"no TOML for {value!r}")


def _is_tables(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _emit(lines: list[str], prefix: str, table: dict[str, Any]) -> None:
    for key, value in table.items():
        if not isinstance(value, dict) and not _is_tables(value):
            lines.append(f"{_key(key)} = {_toml_value(value)}")
    for key, value in table.items():
        name = f"{prefix}.{_key(key)}" if prefix else _key(key)
        if isinstance(value, dict):
            lines.append(f"[{name}]")
            _emit(lines, name, value)
        elif _is_tables(value):
            for item in value:
                lines.append(f"[[{name}]]")
                _emit(lines, name, item)


def toml_dumps(document: dict[str, Any]) -> str:
    """TOML text of a table tree, NaN and inf included (``nan``, ``inf``).

    Parameters
    ----------
    document : dict
        Nested dicts and lists as :func:`tomllib.loads` returns them.

    Returns
    -------
    str
    """
    lines: list[str] = []
    _emit(lines, "", document)
    return "\n".join(lines) + "\n"


def _paths(tree: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path of a table tree (tables, array items and leaves)."""
    out = []
    if isinstance(tree, dict):
        for key, value in tree.items():
            out.append((*prefix, key))
            out.extend(_paths(value, (*prefix, key)))
    elif isinstance(tree, list) and len(tree) <= 16:
        for k, value in enumerate(tree):
            out.append((*prefix, k))
            out.extend(_paths(value, (*prefix, k)))
    return out


def _parent(tree: Any, path: tuple) -> Any:
    for part in path[:-1]:
        tree = tree[part]
    return tree


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


#: Kinds of edit of a table tree, the kinds that keep a valid type drawn more often.
TREE_EDITS = ("number", "number", "number", "scale", "scale", "replace", "replace", "delete", "unknown key", "section")


def _mutate_tree(draw, tree: dict[str, Any], sections: Sequence[str]) -> str:
    """Change ``tree`` in place with one drawn edit inside ``sections``; returns what was done."""
    paths = [p for p in _paths(tree) if p[0] in sections]
    numeric = [p for p in paths if _is_number(_parent(tree, p)[p[-1]])]
    kind = draw(st.sampled_from(TREE_EDITS))
    if kind == "section" or not paths:
        choice = draw(st.sampled_from(("unknown section", "drop section", "section not a table")))
        name = draw(st.sampled_from(list(sections)))
        if choice == "unknown section":
            tree[draw(st.sampled_from(("colour", name + "s", name.upper(), "")))] = {"x": 1.0}
        elif choice == "drop section":
            tree.pop(name, None)
        else:
            tree[name] = copy.deepcopy(draw(values))
        return f"{choice} {name}"
    path = draw(st.sampled_from(numeric if kind in ("number", "scale") and numeric else paths))
    parent, key = _parent(tree, path), path[-1]
    where = ".".join(map(str, path))
    if kind == "delete":
        del parent[key]
        return f"delete {where}"
    if kind == "unknown key":
        target = parent[key] if isinstance(parent[key], dict) else parent
        if isinstance(target, dict):
            target[draw(st.sampled_from(("colour", "inertia_", "Mass", "x.y", "t end")))] = copy.deepcopy(draw(values))
        else:
            target.append(copy.deepcopy(draw(values)))
        return f"add a key or item at {where}"
    if kind == "number":
        parent[key] = draw(_same_kind(parent[key]))
    elif kind == "scale":
        parent[key] = _scaled(parent[key], draw(st.sampled_from(SCALES)))
    else:
        parent[key] = copy.deepcopy(draw(values))
    return f"{kind} {where} = {str(parent[key])[:60]}"


@st.composite
def toml_mutations(draw, bases: dict[str, dict[str, Any]], sections: Sequence[str]) -> Case:
    """A scenario file: one of ``bases`` with one to three edits inside ``sections``, then maybe byte edits.

    Parameters
    ----------
    bases : dict of str to dict
        Valid scenario documents (parsed), by name.
    sections : sequence of str
        The tables whose keys are edited.

    Returns
    -------
    Case
    """
    name = draw(st.sampled_from(sorted(bases)))
    tree = json.loads(json.dumps(bases[name]))  # a deep copy; the bases hold only JSON types
    notes = [name]
    for _ in range(draw(st.sampled_from((1, 1, 1, 2, 3)))):
        notes.append(_mutate_tree(draw, tree, sections))
    data = toml_dumps(tree).encode("utf-8")
    if draw(st.integers(0, 3)) == 3:  # one file in four (hypothesis draws 0 most often)
        data, what = draw(byte_mutations(data))
        notes.append(what)
    return Case(data, "; ".join(notes))


# ---------------------------------------------------------------------------
# Bytes and CSV tables
# ---------------------------------------------------------------------------

#: Stray bytes: invalid UTF-8, NUL, quotes, separators, a second header, a BOM.
STRAY = (
    b"\xff",
    b"\xc3\x28",
    b"\xed\xa0\x80",
    b"\x00",
    b'"',
    b"'",
    b",",
    b"=",
    b"[",
    b"]",
    b"#",
    b"\r",
    b"\t",
    b"\n",
    b"\n\n",
    b"\xef\xbb\xbf",
    b"\n[body]\n",
    b"\n[[loads.segments]]\n",
    b"e",
    b"-",
    b".",
    b"nan",
)


def _lines(data: bytes) -> list[bytes]:
    return data.split(b"\n")


@st.composite
def byte_mutations(draw, data: bytes) -> tuple[bytes, str]:
    """One edit of the raw bytes of a valid file.

    Returns
    -------
    (bytes, str)
        The edited bytes and what was done.
    """
    kind = draw(
        st.sampled_from(
            (
                "crlf",
                "bom",
                "empty",
                "utf-16",
                "latin-1",
                "truncate",
                "insert",
                "duplicate line",
                "delete line",
                "swap lines",
                "long line",
                "deep nesting",
            )
        )
    )
    lines = _lines(data)
    if kind == "empty":
        return draw(st.sampled_from((b"", b"\n", b" ", b"\xef\xbb\xbf", b"\x00"))), kind
    if kind == "crlf":
        return data.replace(b"\n", b"\r\n"), kind
    if kind == "bom":
        return b"\xef\xbb\xbf" + data, kind
    if kind == "utf-16":
        return data.decode("utf-8").encode("utf-16"), kind
    if kind == "latin-1":
        return data + "# caf\u00e9\n".encode("latin-1"), kind
    if kind == "truncate":
        cut = draw(st.integers(0, max(len(data) - 1, 0)))
        return data[:cut], f"truncate at {cut}"
    if kind == "insert":
        at = draw(st.integers(0, len(data)))
        stray = draw(st.sampled_from(STRAY))
        return data[:at] + stray + data[at:], f"insert {stray!r} at {at}"
    if kind == "deep nesting":
        at = draw(st.integers(0, len(lines) - 1))
        depth = draw(st.sampled_from((100, 5000)))
        lines.insert(at, b"x = " + b"[" * depth + b"]" * depth)
        return b"\n".join(lines), f"nesting {depth} at {at}"
    if kind == "long line":
        at = draw(st.integers(0, len(lines) - 1))
        lines.insert(at, draw(st.sampled_from((b"1" * 200_000, b"#" * 200_000, b'"' + b"x" * 200_000))))
        return b"\n".join(lines), f"long line at {at}"
    k = draw(st.integers(0, len(lines) - 1))
    if kind == "duplicate line":
        lines.insert(k, lines[k])
    elif kind == "delete line":
        del lines[k]
    else:
        j = draw(st.integers(0, len(lines) - 1))
        lines[k], lines[j] = lines[j], lines[k]
        kind += f" {j}"
    return b"\n".join(lines), f"{kind} {k}"


#: Text in a number field: empty, blank, non-finite, out of range, not a number.
ODD_CELLS = (
    "  2.5  ",
    "1e5",
    "-0",
    "0",
    "5e-324",
    "1e-300",
    "1e308",
    "-1e308",
    "-1",
    "",
    " ",
    "nan",
    "NaN",
    "-nan",
    "inf",
    "-inf",
    "Infinity",
    "1e309",
    "-1e309",
    "abc",
    "1.0.0",
    "0x10",
    "1_000",
    "1,5",
    '"1.0"',
    '"',
    "True",
    "\u0661\u0662",
    "9" * 400,
)


def _csv_text(rows: list[list[str]]) -> bytes:
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerows(rows)
    return out.getvalue().encode("utf-8")


def _mutate_table(draw, rows: list[list[str]], time_columns: Sequence[str]) -> str:
    """Change a CSV table (header first) in place with one drawn edit; returns what was done."""
    header = rows[0]
    kind = draw(
        st.sampled_from(
            (
                "cell",
                "cell",
                "cell",
                "time",
                "rename column",
                "drop column",
                "duplicate column",
                "reorder columns",
                "unknown column",
                "no header",
                "duplicate row",
                "swap rows",
                "drop rows",
                "ragged row",
                "blank row",
                "repeat rows",
            )
        )
    )
    width = len(header)
    k = draw(st.integers(1, max(len(rows) - 1, 1))) if len(rows) > 1 else 0
    col = draw(st.integers(0, width - 1))
    if kind == "cell" and k:
        rows[k][col] = draw(st.sampled_from(ODD_CELLS))
        return f"cell {k},{header[col]} = {rows[k][col]!r}"
    if kind == "time" and k:
        name = draw(st.sampled_from(list(time_columns)))
        c = header.index(name) if name in header else 0
        rows[k][c] = draw(st.sampled_from(("-1", "-1e-9", "1e300", "0", rows[k - 1][c] if k > 1 else "0", "1e-300")))
        return f"time {k},{name} = {rows[k][c]!r}"
    if kind == "rename column":
        old = header[col]
        header[col] = draw(st.sampled_from((old.upper(), old + "_", " " + old + " ", "", old[:-1] or "x", "t")))
        return f"rename {old!r} -> {header[col]!r}"
    if kind == "drop column":
        for row in rows:
            if col < len(row):
                del row[col]
        return f"drop column {col}"
    if kind == "duplicate column":
        for row in rows:
            if col < len(row):
                row.append(row[col])
        return f"duplicate column {col}"
    if kind == "reorder columns":
        order = draw(st.permutations(list(range(width))))
        rows[:] = [[row[j] for j in order] if len(row) == width else row for row in rows]
        return f"reorder {order}"
    if kind == "unknown column":
        header.append(draw(st.sampled_from(("colour", "M3", "gyro_x", "sd_p", ""))))
        for row in rows[1:]:
            row.append("1.0")
        return f"unknown column {header[-1]!r}"
    if kind == "no header":
        del rows[0]
        return kind
    if not k:
        return "no rows to edit"
    if kind == "duplicate row":
        rows.insert(k, list(rows[k]))
    elif kind == "swap rows":
        j = draw(st.integers(1, len(rows) - 1))
        rows[k], rows[j] = rows[j], rows[k]
        kind += f" {j}"
    elif kind == "drop rows":
        del rows[draw(st.sampled_from((1, k))) :]
    elif kind == "ragged row":
        rows[k] = draw(st.sampled_from((rows[k][:-1], rows[k] + ["1.0"], rows[k][:1], [])))
    elif kind == "blank row":
        rows.insert(k, draw(st.sampled_from(([], [""], ["", ""], [" "] * width))))
    else:
        rows.extend([list(r) for r in rows[1:]] * draw(st.sampled_from((1, 5))))
    return f"{kind} {k}"


@st.composite
def csv_mutations(draw, bases: dict[str, bytes], time_columns: Sequence[str]) -> Case:
    """A CSV file: one of ``bases`` with one to three table edits, then maybe byte edits.

    Parameters
    ----------
    bases : dict of str to bytes
        Valid CSV files, by name.
    time_columns : sequence of str
        The columns holding times (edited to be unsorted, repeated, negative, huge).

    Returns
    -------
    Case
    """
    name = draw(st.sampled_from(sorted(bases)))
    rows = list(csv.reader(io.StringIO(bases[name].decode("utf-8"))))
    notes = [name]
    for _ in range(draw(st.sampled_from((1, 1, 2, 3, 0)))):
        if rows:
            notes.append(_mutate_table(draw, rows, time_columns))
    data = _csv_text(rows)
    if draw(st.integers(0, 2)) == 2 or len(notes) == 1:  # one file in three, and every one left unedited
        data, what = draw(byte_mutations(data))
        notes.append(what)
    return Case(data, "; ".join(notes))


# ---------------------------------------------------------------------------
# The closed-form kernels called directly from Python
# ---------------------------------------------------------------------------

#: Magnitudes at the edges of a double and far from the physical ones: subnormal, tiny, huge.
EXTREME = (5e-324, 1e-310, 1e-300, 1e-12, 1e9, 1e300)
#: Durations of a direct call, s: subnormal to 1e9, the edges first.
durations = st.one_of(st.sampled_from((5e-324, 1e-300, 1e-12, 1e-6, 60.0, 1e9)), st.floats(1e-300, 1e9))
#: Spins of a direct call, rad/s: none, subnormal, 1e-12 to 1e3, both signs.
spins = st.one_of(
    st.sampled_from((0.0, 5e-324, 1e-12, 1e-3, 6.2832, 1e3)),
    st.floats(1e-12, 1e3),
    st.floats(-1e3, -1e-12),
)
#: How the thrust table of a direct call is bent: the default, knots that repeat or coincide,
#: a single row, subnormal or huge thrust, a burn of 1e-300 s or of 1e9 s.
TABLES = ("default", "duplicate knot", "zero-length segment", "single row", "subnormal", "huge", "instant", "long")


def thrust_table(kind: str) -> tuple[tuple[float, float], ...]:
    """The rows ``(t, F)`` (s, N) of a thrust table of the kind of :data:`TABLES`."""
    return {
        "default": ((0.0, 12000.0), (57.0, 12000.0), (60.0, 0.0)),
        "duplicate knot": ((0.0, 12000.0), (57.0, 12000.0), (57.0, 12000.0), (60.0, 0.0)),
        "zero-length segment": ((0.0, 12000.0), (30.0, 12000.0), (30.0, 0.0), (60.0, 0.0)),
        "single row": ((0.0, 12000.0),),
        "subnormal": ((0.0, 5e-324), (57.0, 5e-324), (60.0, 0.0)),
        "huge": ((0.0, 1e300), (57.0, 1e300), (60.0, 0.0)),
        "instant": ((0.0, 12000.0), (1e-300, 0.0)),
        "long": ((0.0, 1e-3), (1e9, 1e-3)),
    }[kind]


def run_direct(suite: str, call: Callable[[], Any], note: str) -> str:
    """Run a direct kernel call: it returns finite numbers, or raises a one-line ModelError or ScenarioError.

    Parameters
    ----------
    suite : str
        Key of :data:`OUTCOMES`.
    call : callable
        The call; it returns the arrays to check (any nesting of arrays and floats; None skipped).
    note : str
        The inputs, for a failure message.

    Returns
    -------
    str
        ``"ran"`` or ``"rejected <Error>"``.
    """
    import numpy as np

    start = time.perf_counter()
    try:
        with time_limit():
            out = call()
    except (ModelError, ScenarioError) as exc:
        assert "\n" not in str(exc), f"error message spans lines: {exc!r}\ninputs: {note}"
        outcome = f"rejected {type(exc).__name__}"
    except Hang as exc:
        raise AssertionError(f"hang: {exc}\ninputs: {note}") from None
    except Exception as exc:
        raise AssertionError(
            f"{type(exc).__name__} is not a ModelError or ScenarioError: {exc}\ninputs: {note}"
        ) from exc
    else:
        values = [v for v in (out if isinstance(out, (tuple, list)) else [out]) if v is not None]
        for value in values:
            assert np.all(np.isfinite(np.asarray(value, dtype=float))), f"a non-finite result returned\ninputs: {note}"
        outcome = "ran"
    elapsed = time.perf_counter() - start
    assert elapsed <= TIME_LIMIT, f"took {elapsed:.1f} s\ninputs: {note}"
    return _count(suite, outcome)
