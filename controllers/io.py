"""Files of the optimiser: the torque profile (CSV) and the summary (JSON)."""

from __future__ import annotations

import csv
import json
import math
import os
from typing import Any

import numpy as np

from spinaxis.errors import InputFileError

__all__ = ["PROFILE_COLUMNS", "write_profile_csv", "read_profile_csv", "write_summary_json", "json_safe"]

#: Header of ``profile.csv``: segment start and end (s), control torques (N m).
PROFILE_COLUMNS = ("t_start", "t_end", "M1", "M2")


def write_profile_csv(profile, path: str | os.PathLike[str]) -> str:
    """Write a control profile as CSV.

    Parameters
    ----------
    profile : OptimisationResult or array_like, shape (n, 4)
        Rows ``t_start, t_end, M1, M2`` (s, s, N m, N m): the control torque
        only, without the disturbance.
    path : str or path-like
        Output file; overwritten.

    Returns
    -------
    str
        The path written.
    """
    rows = np.asarray(getattr(profile, "profile", profile), dtype=float)
    with open(path, "w", encoding="utf-8", newline="") as handle:
        handle.write(",".join(PROFILE_COLUMNS) + "\n")
        for row in rows.tolist():
            handle.write(",".join(map(repr, row)) + "\n")
    return os.fspath(path)


def read_profile_csv(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a profile written by :func:`write_profile_csv`.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    ndarray, shape (n, 4)

    Raises
    ------
    InputFileError
        A wrong header, a row of the wrong length, a value that is not a
        finite number, rows that do not follow each other, or no rows.
    """
    source = os.fspath(path)
    rows: list[list[float]] = []
    with open(path, encoding="utf-8", newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None or [h.strip() for h in header] != list(PROFILE_COLUMNS):
            raise InputFileError(source, 1, None, f"header must be {','.join(PROFILE_COLUMNS)}")
        for row in reader:
            if not row or all(not cell.strip() for cell in row):
                continue
            line = reader.line_num
            if len(row) != len(PROFILE_COLUMNS):
                raise InputFileError(source, line, None, f"expected {len(PROFILE_COLUMNS)} columns, got {len(row)}")
            values = []
            for column, cell in enumerate(row, start=1):
                try:
                    value = float(cell)
                except ValueError:
                    raise InputFileError(source, line, column, f"not a number: {cell.strip()!r}") from None
                if not math.isfinite(value):
                    raise InputFileError(source, line, column, f"must be finite, got {cell.strip()!r}")
                values.append(value)
            if values[1] <= values[0]:
                raise InputFileError(source, line, 2, f"t_end must be > t_start = {values[0]!r}")
            if rows and abs(values[0] - rows[-1][1]) > 1e-9 * max(1.0, abs(values[0])):
                raise InputFileError(source, line, 1, f"t_start must equal the previous t_end = {rows[-1][1]!r}")
            rows.append(values)
    if not rows:
        raise InputFileError(source, None, None, "no data rows")
    return np.array(rows, dtype=float)


def json_safe(value: Any) -> Any:
    """Plain JSON values: numpy scalars and arrays converted, NaN and inf as None.

    Parameters
    ----------
    value : any
        Nested dicts, lists, numbers, strings.

    Returns
    -------
    any
    """
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        number = float(value)
        return number if math.isfinite(number) else None
    return value


def write_summary_json(summary: dict, path: str | os.PathLike[str]) -> str:
    """Write an optimisation summary as JSON.

    Parameters
    ----------
    summary : dict
        :attr:`OptimisationResult.summary` (solver, status, iterations, wall
        time, cost, predicted / verified / uncontrolled metrics...).
    path : str or path-like

    Returns
    -------
    str
        The path written.
    """
    with open(path, "w", encoding="utf-8") as handle:
        json.dump(json_safe(summary), handle, indent=2, allow_nan=False)
        handle.write("\n")
    return os.fspath(path)
