"""CSV tables: the one reader and writer of every CSV file of the package.

Torque profiles (:mod:`spinaxis.torque_profile`), trajectories
(:meth:`spinaxis.trajectory.Trajectory.to_csv`), measurements and estimates
(:mod:`spinaxis.estimators.io`) and closed-loop runs
(:mod:`spinaxis.controllers.feedback.io`) are all read and written here;
each file kind adds only its own columns and checks.

Reading: :func:`csv_rows` decodes a file (UTF-8, with or without a
byte-order mark, any line ending), :func:`read_header` takes line 1,
:func:`data_rows` skips blank rows, :func:`number` reads one field and
:func:`numeric_rows` a table of finite numbers.  Every refusal is one
:class:`~spinaxis.errors.InputFileError` naming the file, the 1-based line
and, where there is one, the 1-based column (CSV field).

Writing: :func:`write_table` (or :func:`table_writer`, for a table written
piece by piece) writes every float in its shortest exact form, so a file
reads back to the identical floats, and replaces the file whole once it is
complete (:func:`spinaxis.atomic.replacing`).  No file holds a NaN or an
infinity: a NaN in a column where it means "no value" is an empty field,
and any other non-finite value refuses the table with
:class:`~spinaxis.errors.ModelError` before anything is written.
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
import re
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np

from .atomic import replacing
from .errors import InputFileError, ModelError

__all__ = [
    "SHOWN",
    "shown",
    "csv_rows",
    "read_header",
    "data_rows",
    "number",
    "numeric_rows",
    "check_finite",
    "table_writer",
    "write_table",
]

#: Longest cell text quoted in an error message, characters.
SHOWN = 40


def shown(text: str) -> str:
    """A cell's text as quoted in an error message.

    Parameters
    ----------
    text : str
        The field as read.

    Returns
    -------
    str
        Its ``repr``, stripped and cut to :data:`SHOWN` characters, so that
        a long field keeps the message short.

    Examples
    --------
    >>> shown(" 1.5x ")
    "'1.5x'"
    """
    text = text.strip()
    return repr(text if len(text) <= SHOWN else text[:SHOWN] + "...")


# ---------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------

#: A carriage return not followed by a line feed: it ends a line too (universal newlines).
_BARE_CR = re.compile(r"(?<=\r)(?!\n)")


def _decoded(handle, source: str) -> Iterator[str]:
    """The lines of a binary file as text: UTF-8, a leading byte-order mark dropped, any line ending."""
    number = 0
    for raw in handle:
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            reason = f"not UTF-8 text (byte {exc.start + 1} of the line)"
            raise InputFileError(source, number + 1, None, reason) from None
        for piece in _BARE_CR.split(text.removeprefix("\ufeff") if number == 0 else text):
            if piece:
                number += 1
                yield piece


def csv_rows(path: str | os.PathLike[str]) -> Iterator[tuple[int, list[str]]]:
    """The rows of a CSV file with the line each one ends on.

    The one way the package reads a CSV file: UTF-8, with or without a
    byte-order mark, any line ending.

    Parameters
    ----------
    path : str or path-like
        The file.

    Yields
    ------
    (int, list of str)
        The 1-based line of the row's end and its fields (a quoted field may
        span lines).

    Raises
    ------
    InputFileError
        For a line that is not UTF-8 text, or a malformed row (a field
        longer than the csv module's limit, a bare carriage return inside a
        field), naming the line.
    FileNotFoundError, PermissionError, IsADirectoryError
        If the file cannot be read.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "t.csv"
    >>> _ = path.write_bytes(b"\\xef\\xbb\\xbfa,b\\r\\n1,2\\r\\n")
    >>> list(csv_rows(path))
    [(1, ['a', 'b']), (2, ['1', '2'])]
    """
    source = os.fspath(path)
    with open(path, "rb") as handle:
        reader = csv.reader(_decoded(handle, source))
        try:
            for row in reader:
                yield reader.line_num, row
        except csv.Error as exc:
            raise InputFileError(source, reader.line_num, None, f"malformed CSV ({exc})") from None


def read_header(
    table: Iterator[tuple[int, list[str]]],
    source: str,
    expected: Sequence[str] | None = None,
    *,
    describe: str = "",
) -> tuple[int, list[str]]:
    """The header: the first row of :func:`csv_rows`, names stripped.

    Parameters
    ----------
    table : iterator of (int, list of str)
        :func:`csv_rows` of the file, not yet read.
    source : str
        The file, for error messages.
    expected : sequence of str, optional
        The exact header, when the file kind has one.
    describe : str, optional
        What the header should hold, for the message about an empty file
        (when there is no ``expected`` header).

    Returns
    -------
    line : int
        The line the header ends on.
    names : list of str
        The column names.

    Raises
    ------
    InputFileError
        On line 1: a header other than ``expected``, or an empty file.
    """
    line, fields = next(table, (1, None))
    names = None if fields is None else [name.strip() for name in fields]
    if expected is not None and names != list(expected):
        raise InputFileError(source, 1, None, f"header must be {','.join(expected)}")
    if names is None:
        reason = f"empty file: expected the header {describe}" if describe else "empty file: no header"
        raise InputFileError(source, 1, None, reason)
    return line, names


def data_rows(table: Iterator[tuple[int, list[str]]]) -> Iterator[tuple[int, list[str]]]:
    """The rows of a table that hold any text: blank rows are skipped.

    Parameters
    ----------
    table : iterator of (int, list of str)
        :func:`csv_rows` of the file, after the header.

    Yields
    ------
    (int, list of str)
        The line and the fields of each row with at least one field that is
        not blank (an empty line, or one of separators and spaces only, is
        skipped).
    """
    for line, fields in table:
        if any(cell.strip() for cell in fields):
            yield line, fields


def number(text: str, source: str, line: int, column: int, name: str, *, note: str = "") -> float:
    """One field as a finite float.

    Parameters
    ----------
    text : str
        The field as read (spaces around the number are allowed).
    source : str
        The file, for error messages.
    line, column : int
        1-based position of the field.
    name : str
        Its column's name, which starts the message.
    note : str, optional
        Added to the message about a non-finite value, in parentheses.

    Returns
    -------
    float

    Raises
    ------
    InputFileError
        At ``(line, column)``: ``<name>: '<text>' is not a number``, or
        ``<name>: must be a finite number, got '<text>'``.

    Examples
    --------
    >>> number(" 2.5 ", "p.csv", 2, 3, "M1")
    2.5
    >>> number("inf", "p.csv", 2, 3, "M1")
    Traceback (most recent call last):
    ...
    spinaxis.errors.InputFileError: p.csv:2:3: M1: must be a finite number, got 'inf'
    """
    try:
        value = float(text)
    except ValueError:
        raise InputFileError(source, line, column, f"{name}: {shown(text)} is not a number") from None
    if not math.isfinite(value):
        more = f" ({note})" if note else ""
        raise InputFileError(source, line, column, f"{name}: must be a finite number, got {shown(text)}{more}")
    return value


def numeric_rows(
    table: Iterator[tuple[int, list[str]]], source: str, names: Sequence[str]
) -> Iterator[tuple[int, list[float]]]:
    """The data rows of a table whose every field is a finite number.

    Parameters
    ----------
    table : iterator of (int, list of str)
        :func:`csv_rows` of the file, after the header.
    source : str
        The file, for error messages.
    names : sequence of str
        The columns, in file order.

    Yields
    ------
    (int, list of float)
        The line and the values of each row that is not blank.

    Raises
    ------
    InputFileError
        A row with the wrong number of columns (its line), or a field that
        is not a finite number (:func:`number`: its line and column).
    """
    width = len(names)
    for line, fields in data_rows(table):
        if len(fields) != width:
            raise InputFileError(source, line, None, f"expected {width} columns, got {len(fields)}")
        yield line, [number(text, source, line, col, name) for col, (name, text) in enumerate(zip(names, fields), 1)]


# ---------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------


def check_finite(
    path: str | os.PathLike[str], header: Sequence[str], data: np.ndarray, empty: Sequence[str] = (), first: int = 0
) -> None:
    """Refuse a table with an infinity, or a NaN outside the columns where it means "no value".

    Parameters
    ----------
    path : str or path-like
        The file it is for, for the message.
    header : sequence of str
        Column names; the first is the row's time (or its start).
    data : ndarray, shape (N, len(header))
        The rows.
    empty : sequence of str, optional
        Columns where a NaN is written as an empty field.
    first : int, optional
        Rows of the same table written before these (for the row number).

    Raises
    ------
    ModelError
        Naming the column, its value, the row's first column and the row
        number (1-based, after the header): nothing is written.
    """
    data = np.asarray(data, dtype=float)
    blank = np.array([name in empty for name in header], dtype=bool)
    bad = np.where(blank, np.isinf(data), ~np.isfinite(data)) if data.size else np.zeros(data.shape, dtype=bool)
    if bad.any():
        k, j = (int(i[0]) for i in np.nonzero(bad))
        raise ModelError(
            f"{os.fspath(path)}: {header[j]} = {float(data[k, j])!r} at {header[0]} = {float(data[k, 0])!r} s "
            f"(row {first + k + 1}) is not a finite number, so the file was not written"
        )


def _write_rows(handle, data: np.ndarray) -> None:
    """Rows in their shortest exact form (``repr``); a NaN is an empty field."""
    if np.isnan(data).any():
        for row in data.tolist():
            handle.write(",".join("" if v != v else repr(v) for v in row) + "\n")
    else:
        for row in data.tolist():
            handle.write(",".join(map(repr, row)) + "\n")


@contextlib.contextmanager
def table_writer(
    path: str | os.PathLike[str], header: Sequence[str], empty: Sequence[str] = ()
) -> Iterator[Callable[[np.ndarray], None]]:
    """Write a CSV table piece by piece; the file replaces ``path`` when the block succeeds.

    Parameters
    ----------
    path : str or path-like
        Output file; its folder must exist.
    header : sequence of str
        Column names, written on line 1.
    empty : sequence of str, optional
        Columns where a NaN means "no value" and is written as an empty
        field.

    Yields
    ------
    callable
        ``write(rows)``: appends the rows (array_like, shape
        ``(N, len(header))``) after :func:`check_finite`.  If the block
        raises (a non-finite value included), ``path`` is left as it was
        (:func:`spinaxis.atomic.replacing`).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "t.csv"
    >>> with table_writer(target, ["t", "x"], empty=["x"]) as write:
    ...     write([[0.0, 0.1]])
    ...     write([[0.5, float("nan")]])
    >>> target.read_text()
    't,x\\n0.0,0.1\\n0.5,\\n'
    """
    header = list(header)
    written = 0
    with replacing(path, encoding="utf-8", newline="") as handle:
        handle.write(",".join(header) + "\n")

        def write(rows) -> None:
            nonlocal written
            data = np.asarray(rows, dtype=float).reshape(-1, len(header))
            check_finite(path, header, data, empty, first=written)
            _write_rows(handle, data)
            written += data.shape[0]

        yield write


def write_table(
    path: str | os.PathLike[str], header: Sequence[str], rows: np.ndarray, empty: Sequence[str] = ()
) -> Path:
    """Write a whole CSV table (:func:`table_writer` with one piece).

    Parameters
    ----------
    path : str or path-like
        Output file; overwritten.
    header : sequence of str
        Column names.
    rows : array_like, shape (N, len(header))
        The values.
    empty : sequence of str, optional
        Columns where a NaN is written as an empty field.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ModelError
        A non-finite value outside the ``empty`` columns (:func:`check_finite`);
        nothing is written.
    """
    with table_writer(path, header, empty) as write:
        write(rows)
    return Path(path)
