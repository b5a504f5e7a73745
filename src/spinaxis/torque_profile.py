"""Control torque profiles and their CSV file, ``profile.csv``.

A profile is what the optimiser designs and what the Monte Carlo, the
closed loop (open-loop replay) and the optimiser's warm start read back:
body-fixed control torques ``M1, M2`` (N m) held on time intervals (s).
The file has the header ``t_start,t_end,M1,M2`` and one row per interval;
between intervals the control torque is zero.  Loads plus a profile are
combined by :func:`spinaxis.model.overlay`.  The file is read and written
through :mod:`spinaxis.csvio`, like every CSV file of the package.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .csvio import csv_rows, numeric_rows, read_header, write_table
from .errors import InputFileError
from .model import time_tolerance

__all__ = ["PROFILE_COLUMNS", "Profile", "read_profile", "write_profile"]

#: Header of a profile CSV: interval start and end (s), control torques (N m).
PROFILE_COLUMNS = ("t_start", "t_end", "M1", "M2")


@dataclass(frozen=True)
class Profile:
    """Control torques on time intervals.

    Parameters
    ----------
    rows : tuple of (t_start, t_end, M1, M2)
        Increasing, non-overlapping intervals (s) with body-fixed control
        torques (N m).
    path : str, optional
        File it was read from, for error messages ("" when built in code).
    lines : tuple of int, optional
        1-based line number of each row in that file.

    Examples
    --------
    >>> Profile(((0.0, 1.0, 2.0, 0.0),)).end
    1.0
    """

    rows: tuple[tuple[float, float, float, float], ...]
    path: str = ""
    lines: tuple[int, ...] = ()

    @property
    def end(self) -> float:
        """End of the last interval, s."""
        return self.rows[-1][1]

    def array(self) -> np.ndarray:
        """The rows as an array.

        Returns
        -------
        ndarray, shape (n, 4)
            ``t_start, t_end, M1, M2`` (s, s, N m, N m).
        """
        return np.array(self.rows, dtype=float).reshape(-1, 4)

    def check_within(self, duration: float) -> None:
        """Refuse a profile that runs past ``duration``.

        Parameters
        ----------
        duration : float
            End of the analysis, s.

        Raises
        ------
        InputFileError
            Naming the first row whose ``t_end`` is after ``duration``
            (beyond :data:`spinaxis.model.TIME_RTOL`).
        """
        tol = time_tolerance(duration)
        for k, row in enumerate(self.rows):
            if row[1] > duration + tol:
                line = self.lines[k] if k < len(self.lines) else None
                raise InputFileError(
                    self.path or "<profile>",
                    line,
                    2,
                    f"t_end = {row[1]!r} is after the scenario's time.duration = {duration!r}",
                )


def read_profile(path: str | os.PathLike[str], *, contiguous: bool = False) -> Profile:
    """Read a profile CSV with header ``t_start,t_end,M1,M2``.

    Parameters
    ----------
    path : str or path-like
        The file, as written by :func:`write_profile` (``spinaxis
        optimise``): one row per interval, times in s, torques in N m;
        UTF-8 with or without a byte-order mark, any line ending.
    contiguous : bool, optional
        Also require each row to start where the previous one ends (within
        :data:`spinaxis.model.TIME_RTOL`), as a warm start does.

    Returns
    -------
    Profile

    Raises
    ------
    InputFileError
        For a wrong header, a row with the wrong number of columns, a value
        that is not a finite number, ``t_end <= t_start``, a negative start,
        overlapping or unsorted rows (or, with ``contiguous``, a gap), bytes
        that are not UTF-8, a malformed CSV row, or no rows; the message
        gives the line and column (the file alone when it has no rows).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "profile.csv"
    >>> _ = path.write_text("t_start,t_end,M1,M2\\n0,2,1.5,0\\n2,4,0,-1\\n")
    >>> read_profile(path, contiguous=True).rows[1]
    (2.0, 4.0, 0.0, -1.0)
    """
    source = os.fspath(path)
    rows: list[tuple[float, float, float, float]] = []
    lines: list[int] = []
    with contextlib.closing(csv_rows(path)) as table:
        read_header(table, source, PROFILE_COLUMNS)
        for line, values in numeric_rows(table, source, PROFILE_COLUMNS):
            t0, t1, m1, m2 = values
            if t0 < 0.0:
                raise InputFileError(source, line, 1, f"t_start must be >= 0, got {t0!r}")
            if not t1 > t0:
                raise InputFileError(source, line, 2, f"t_end must be > t_start = {t0!r}, got {t1!r}")
            if rows and t0 < rows[-1][1] - time_tolerance(t0):
                raise InputFileError(
                    source,
                    line,
                    1,
                    f"t_start = {t0!r} is before the previous row's t_end = {rows[-1][1]!r} "
                    "(rows must be sorted and must not overlap)",
                )
            if contiguous and rows and abs(t0 - rows[-1][1]) > time_tolerance(t0):
                raise InputFileError(source, line, 1, f"t_start must equal the previous t_end = {rows[-1][1]!r}")
            rows.append((t0, t1, m1, m2))
            lines.append(line)
    if not rows:
        raise InputFileError(source, None, None, "no data rows")
    return Profile(tuple(rows), source, tuple(lines))


def write_profile(profile: Profile | np.ndarray, path: str | os.PathLike[str]) -> Path:
    """Write a profile as CSV, every value at full precision.

    Parameters
    ----------
    profile : Profile or array_like, shape (n, 4)
        Rows ``t_start, t_end, M1, M2`` (s, s, N m, N m): the control torque
        only, without the disturbance.
    path : str or path-like
        Output file; replaced whole once written (:func:`spinaxis.csvio.write_table`).

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    ModelError
        A value that is not finite; nothing is written.
    """
    rows = profile.array() if isinstance(profile, Profile) else np.asarray(profile, dtype=float).reshape(-1, 4)
    return write_table(path, PROFILE_COLUMNS, rows)
