"""Measurement and estimate CSV files.

Measurement file (``spinaxis synth`` writes it, ``spinaxis estimate`` reads
it)::

    t,gyro_p,gyro_q,gyro_r,att_psi,att_phi[,vel_x,vel_y]

in s, rad/s, rad and m/s.  An empty field means that sensor has no sample at
that time; it is skipped by the filters, never read as zero.  ``t`` must be
present on every row and increase strictly.  The columns may come in any
order; the velocity columns are optional (both or neither).  Blank rows
(no text, or separators only) are ignored.

Estimate file (``spinaxis estimate`` writes it)::

    t,<name>...,sd_<name>...,nis

one row per measurement time: each estimated state or parameter (for
example ``p,q,psi,phi,M1,M2`` and ``lam`` for the ukf), its 1-sigma, and
the normalised innovation squared of that step's update (empty when no
sample was fused).  Neither file is ever written with a NaN or an infinity
in it: an empty field is the only "no value", and a non-finite value
anywhere else refuses the file.

Errors in a measurement file raise :class:`~spinaxis.errors.InputFileError`
with the 1-based line and column (CSV field) number.  Both files are read
and written through :mod:`spinaxis.csvio`, like every CSV file of the
package.
"""

from __future__ import annotations

import contextlib
import math
import os
from pathlib import Path

import numpy as np

from spinaxis.csvio import csv_rows, data_rows, number, read_header, shown, write_table
from spinaxis.errors import InputFileError

from .result import Estimate
from .sensors import MEASUREMENT_COLUMNS, REQUIRED_COLUMNS, VELOCITY_COLUMNS, Measurements

__all__ = [
    "read_measurements",
    "write_measurements",
    "write_estimates",
    "read_estimates",
    "estimate_header",
]


def read_measurements(path: str | os.PathLike[str]) -> Measurements:
    """Read a measurement CSV file.

    Parameters
    ----------
    path : str or path-like
        CSV file with the header ``t,gyro_p,gyro_q,gyro_r,att_psi,att_phi``
        (any order, optionally ``vel_x,vel_y``); UTF-8 with or without a
        byte-order mark, any line ending.

    Returns
    -------
    Measurements
        Missing samples (empty fields) are NaN.

    Raises
    ------
    spinaxis.errors.InputFileError
        Naming line and column for: an empty file, a missing, unknown or
        duplicated column, a row with the wrong number of fields, text or a
        non-finite value in a number field, an empty time, times that do
        not increase strictly, bytes that are not UTF-8 and a malformed CSV
        row.
    FileNotFoundError, PermissionError, IsADirectoryError
        If the file cannot be read.
    """
    source = os.fspath(path)
    with contextlib.closing(csv_rows(path)) as table:
        names = _measurement_header(table, source)
        rows = _measurement_rows(table, names, source)
    if not rows:
        raise InputFileError(source, 2, None, "no samples after the header")
    data = np.array(rows, dtype=float)
    columns = {name: data[:, j] for j, name in enumerate(names) if name != "t"}
    return Measurements(data[:, names.index("t")], columns, source=source)


def _measurement_header(table, source: str) -> list[str]:
    """The column names of line 1, checked: known, unique, and all required present."""
    line, names = read_header(table, source, describe=",".join(REQUIRED_COLUMNS))
    seen: dict[str, int] = {}
    for col, name in enumerate(names, start=1):
        if name not in MEASUREMENT_COLUMNS:
            raise InputFileError(
                source, line, col, f"unknown column {shown(name)} (known: {', '.join(MEASUREMENT_COLUMNS)})"
            )
        if name in seen:
            raise InputFileError(source, line, col, f"duplicate column {name!r} (also column {seen[name]})")
        seen[name] = col
    required = list(REQUIRED_COLUMNS)
    if any(v in seen for v in VELOCITY_COLUMNS):
        required += list(VELOCITY_COLUMNS)
    missing = [name for name in required if name not in seen]
    if missing:
        raise InputFileError(
            source,
            line,
            MEASUREMENT_COLUMNS.index(missing[0]) + 1,
            f"missing column{'s' if len(missing) > 1 else ''} {', '.join(map(repr, missing))}: "
            f"the header must hold {','.join(required)}",
        )
    return names


def _measurement_rows(table, names: list[str], source: str) -> list[list[float]]:
    """The sample rows after the header, each checked, with strictly increasing times."""
    t_col = names.index("t")
    rows: list[list[float]] = []
    previous = None
    for line, fields in data_rows(table):
        values = _measurement_row(fields, names, source, line)
        t = values[t_col]
        if previous is not None and not t > previous:
            raise InputFileError(
                source,
                line,
                t_col + 1,
                f"t = {t!r} s is not after the previous sample's t = {previous!r} s (times must increase strictly)",
            )
        previous = t
        rows.append(values)
    return rows


def _measurement_row(fields: list[str], names: list[str], source: str, line: int) -> list[float]:
    """The values of one row: NaN for an empty sample field, finite numbers otherwise."""
    width = len(names)
    if len(fields) != width:
        raise InputFileError(
            source, line, min(len(fields), width) + 1, f"expected {width} fields ({','.join(names)}), got {len(fields)}"
        )
    values = []
    for col, (name, text) in enumerate(zip(names, fields), start=1):
        text = text.strip()
        if not text:
            if name == "t":
                raise InputFileError(source, line, col, "t: empty time (every row needs one)")
            values.append(math.nan)
            continue
        values.append(number(text, source, line, col, name, note="leave the field empty when there is no sample"))
    return values


def _write_columns(
    path: str | os.PathLike[str], header: list[str], arrays: list[np.ndarray], empty: tuple[str, ...] = ()
) -> Path:
    """Equal-length columns as one table (:func:`spinaxis.csvio.write_table`); a NaN in an
    ``empty`` column is an empty field (no sample, no update), any other non-finite value
    refuses the table."""
    return write_table(path, header, np.column_stack([np.asarray(a, dtype=float) for a in arrays]), empty)


def write_measurements(measurements: Measurements, path: str | os.PathLike[str]) -> Path:
    """Write measurements as CSV (missing samples as empty fields).

    Parameters
    ----------
    measurements : Measurements
        The record to write (its columns in file order).
    path : str or path-like
        Output file.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    spinaxis.errors.ModelError
        If a value is infinite (nothing is written).
    """
    columns = ["t", *measurements.columns]
    arrays = [measurements.t] + [measurements.column(c) for c in columns[1:]]
    return _write_columns(path, columns, arrays, empty=measurements.columns)


def estimate_header(estimate: Estimate) -> list[str]:
    """Column names of an estimate file: ``t``, names, ``sd_`` names, ``nis``.

    Parameters
    ----------
    estimate : Estimate
        A filter or smoother output.

    Returns
    -------
    list of str
    """
    cols = list(estimate.columns)
    return ["t", *cols, *(f"sd_{c}" for c in cols), "nis"]


def write_estimates(estimate: Estimate, path: str | os.PathLike[str]) -> Path:
    """Write a filter or smoother output as CSV.

    Parameters
    ----------
    estimate : Estimate
        The run to write (:func:`estimate_header` gives its columns).
    path : str or path-like
        Output file.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    spinaxis.errors.ModelError
        If an estimate or a sigma is not finite, or a NIS is infinite (a
        filter that broke down); nothing is written.
    """
    cols = estimate.columns
    arrays = [estimate.t]
    arrays += [estimate.value(c) for c in cols]
    arrays += [estimate.sigma(c) for c in cols]
    arrays.append(estimate.nis)
    return _write_columns(path, estimate_header(estimate), arrays, empty=("nis",))


def read_estimates(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read an estimate CSV file back as arrays.

    Parameters
    ----------
    path : str or path-like
        A file written by :func:`write_estimates`.

    Returns
    -------
    dict of str to ndarray, shape (N,)
        One array per column; empty fields are NaN.

    Raises
    ------
    spinaxis.errors.InputFileError
        If the file is empty, the header lacks ``t`` or ``nis``, a row has
        the wrong number of fields or a field is not a finite number.
    """
    source = os.fspath(path)
    with contextlib.closing(csv_rows(path)) as table:
        _, header = read_header(table, source, describe="t,<name>...,sd_<name>...,nis")
        for needed in ("t", "nis"):
            if needed not in header:
                raise InputFileError(source, 1, None, f"missing column {needed!r}")
        rows = []
        for line, fields in data_rows(table):
            if len(fields) != len(header):
                raise InputFileError(source, line, None, f"expected {len(header)} fields, got {len(fields)}")
            rows.append(
                [
                    number(text, source, line, col, name) if text.strip() else math.nan
                    for col, (name, text) in enumerate(zip(header, fields), start=1)
                ]
            )
    data = np.array(rows, dtype=float).reshape(-1, len(header))
    return {name: data[:, j] for j, name in enumerate(header)}
