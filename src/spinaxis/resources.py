"""Memory and disk a run will need, checked before anything is allocated.

A grid of ``time.steps`` samples, a Monte Carlo of ``--cases`` cases or a
long telemetry file needs memory in proportion; asking for more than the
machine has must end in one line that names the field, the estimate and the
limit, not in an allocation error deep inside numpy.  The limit is a share
(:data:`MEMORY_SHARE`) of the memory available when the run starts
(``psutil.virtual_memory().available``), or the ``SPINAXIS_MEMORY_LIMIT``
environment variable when that is set: bytes, or a size such as ``2G``
(a bare ``K``, ``M``, ``G`` or ``T`` is binary, ``2G`` = 2 GiB; other units
as :func:`dask.utils.parse_bytes` reads them, ``500MB`` = 5e8 bytes).
Sizes in messages are written by :func:`dask.utils.format_bytes`.

When the machine will not say how much memory is available or free on a
disk, the check is not made and a :class:`~spinaxis.errors.ResourceCheckWarning`
says what could not be read: no size is assumed.

:func:`reuse_freed_memory` is about time rather than room: it lets the C
allocator reuse the memory numpy frees instead of handing it back to the
system, which a study's many large temporaries would otherwise fault in
again, page by page, in every chunk.
"""

from __future__ import annotations

import ctypes
import os
import re
import shutil
import sys
import warnings
from pathlib import Path

from .errors import ResourceCheckWarning, ScenarioError

__all__ = [
    "BYTES_PER_SAMPLE",
    "CSV_BYTES_PER_SAMPLE",
    "HEAP_REQUESTS",
    "KEEP_FREE",
    "MEMORY_SHARE",
    "available_memory",
    "check_disk",
    "check_memory",
    "memory_limit",
    "parse_size",
    "reuse_freed_memory",
]

#: Share of the available memory one run may plan to use.
MEMORY_SHARE = 0.8

#: Memory a trajectory sample costs on the way through a model (the 12
#: states, their time, the kernels' temporaries and the result), bytes;
#: measured for the analytic and numeric models on 1e5 samples and rounded up.
BYTES_PER_SAMPLE = 1024

#: Disk a trajectory CSV row takes (13 numbers at ``repr`` precision), bytes.
CSV_BYTES_PER_SAMPLE = 13 * 24

#: A number with a bare binary suffix letter (``2G``, ``1.5 m``).
_BARE_SUFFIX = re.compile(r"^\s*([0-9.]+(?:[eE][+-]?[0-9]+)?)\s*([KMGT])\s*$", re.IGNORECASE)

#: Requests below this many bytes come from the C allocator's heap instead of
#: a mapping of their own (glibc's ``M_MMAP_THRESHOLD``), after
#: :func:`reuse_freed_memory`.
HEAP_REQUESTS = 4 * 2**20

#: Free memory the C heap keeps at its top before it returns any to the
#: system, bytes (glibc's ``M_TRIM_THRESHOLD``), after
#: :func:`reuse_freed_memory`: above the temporaries of one Monte Carlo chunk
#: of 32768 constant-mass cases (48 MiB, :data:`spinaxis.montecarlo.runner.CHUNK_BYTES_PER_CASE`).
KEEP_FREE = 64 * 2**20

#: glibc's ``mallopt`` parameters.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3

_reusing: bool | None = None


def reuse_freed_memory() -> bool:
    """Let the C allocator reuse the memory numpy frees (glibc), once per process.

    numpy takes every large temporary from the C allocator.  With glibc's
    defaults a block of a few hundred kB is mapped on its own and unmapped
    when freed, or trimmed off the top of the heap, so the next temporary of
    the same size faults in fresh zeroed pages: in the Monte Carlo's closed
    form, most of its time (docs/benchmarks.md, "The Monte Carlo").  After
    this call, requests below :data:`HEAP_REQUESTS` come from the heap, and the heap gives memory back
    to the system only beyond :data:`KEEP_FREE` free at its top: the process
    keeps up to that much freed memory per allocator arena (one per thread
    that allocates) for its next temporaries.  The setting lasts as long as
    the process.

    Returns
    -------
    bool
        True where it applies (Linux with glibc, the first call and every
        later one); False elsewhere, where nothing changes.
    """
    global _reusing
    if _reusing is None:
        _reusing = False
        if sys.platform.startswith("linux"):
            try:
                libc = ctypes.CDLL(None)
            except OSError:
                return False
            if not (hasattr(libc, "gnu_get_libc_version") and hasattr(libc, "mallopt")):
                return False  # not glibc (musl's mallopt does nothing)
            mallopt = libc.mallopt
            mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
            _reusing = bool(mallopt(_M_MMAP_THRESHOLD, HEAP_REQUESTS)) and bool(mallopt(_M_TRIM_THRESHOLD, KEEP_FREE))
    return _reusing


def _format(n: float) -> str:
    """``n`` bytes as :func:`dask.utils.format_bytes` writes them (``"4.88 MiB"``)."""
    from dask.utils import format_bytes  # dask is imported only when a message is written

    return format_bytes(int(n))


def parse_size(text: str) -> int:
    """A size in bytes, from text such as ``2G``, ``500MiB`` or ``1e9``.

    Parameters
    ----------
    text : str
        A number of bytes, with an optional unit: a bare ``K``, ``M``,
        ``G`` or ``T`` is binary (``1M`` = 2**20 bytes); ``KiB``,
        ``MiB``... binary and ``kB``, ``MB``... decimal, as
        :func:`dask.utils.parse_bytes` reads them.

    Returns
    -------
    int
        Bytes (> 0).

    Raises
    ------
    ValueError
        If the text is not a positive size.

    Examples
    --------
    >>> parse_size("1M"), parse_size("1MB"), parse_size("2 GiB")
    (1048576, 1000000, 2147483648)
    """
    from dask.utils import parse_bytes

    bare = _BARE_SUFFIX.match(text)
    try:
        value = parse_bytes(f"{bare[1]}{bare[2].upper()}iB" if bare else text)
    except ValueError:
        value = -1
    if not value > 0:
        raise ValueError(f"not a size: {text!r}")
    return int(value)


def available_memory() -> int:
    """Memory available to a new allocation, bytes (``psutil.virtual_memory().available``).

    Returns
    -------
    int

    Raises
    ------
    OSError, RuntimeError, psutil.Error
        If psutil cannot read it on this machine.
    """
    import psutil

    return int(psutil.virtual_memory().available)


def memory_limit() -> int | None:
    """The memory one run may plan to use, bytes.

    Returns
    -------
    int or None
        ``SPINAXIS_MEMORY_LIMIT`` when set, else :data:`MEMORY_SHARE` of
        :func:`available_memory`; None when that cannot be read (with a
        :class:`~spinaxis.errors.ResourceCheckWarning` saying why).

    Raises
    ------
    ScenarioError
        If ``SPINAXIS_MEMORY_LIMIT`` is not a size.
    """
    limit, reason = _memory_limit()
    if limit is None:
        warnings.warn(f"{reason}; no memory limit is applied", ResourceCheckWarning, stacklevel=2)
    return limit


def _memory_limit() -> tuple[int | None, str]:
    """The limit in bytes and "", or None and what could not be read."""
    text = os.environ.get("SPINAXIS_MEMORY_LIMIT", "").strip()
    if text:
        try:
            return parse_size(text), ""
        except ValueError:
            raise ScenarioError("SPINAXIS_MEMORY_LIMIT", f"must be a size such as 2G or 500M, got {text!r}") from None
    import psutil

    try:
        return int(MEMORY_SHARE * available_memory()), ""
    except (OSError, RuntimeError, psutil.Error) as exc:
        return None, f"the available memory is unknown (psutil.virtual_memory() failed: {type(exc).__name__}: {exc})"


def check_memory(field: str, needed: float, *, hint: str = "") -> None:
    """Refuse a run whose estimated memory passes the limit.

    Parameters
    ----------
    field : str
        The input that sets the size (``"time.steps"``, ``"--cases"``).
    needed : float
        Estimated bytes.
    hint : str, optional
        What to do instead, appended to the message.

    Raises
    ------
    ScenarioError
        Naming ``field``, the estimate and the limit.

    Warns
    -----
    ResourceCheckWarning
        When the available memory cannot be read and no
        ``SPINAXIS_MEMORY_LIMIT`` is set: naming ``field``, the estimate and
        what could not be read; the run is not checked against a limit.
    """
    limit, reason = _memory_limit()
    if limit is None:
        warnings.warn(
            f"{field}: needs about {_format(needed)} of memory, not checked against a limit: {reason}; "
            "set SPINAXIS_MEMORY_LIMIT to set one",
            ResourceCheckWarning,
            stacklevel=2,
        )
        return
    if needed > limit:
        raise ScenarioError(
            field,
            f"needs about {_format(needed)} of memory, more than the limit of {_format(limit)} "
            f"({MEMORY_SHARE:.0%} of the available memory, or SPINAXIS_MEMORY_LIMIT)" + (f"; {hint}" if hint else ""),
        )


def check_disk(field: str, needed: float, path: str | os.PathLike[str]) -> None:
    """Refuse to start writing a file that cannot fit on its disk.

    Parameters
    ----------
    field : str
        The input that sets the size.
    needed : float
        Estimated bytes of the file.
    path : str or path-like
        The file to write (its folder is measured).

    Raises
    ------
    ScenarioError
        Naming ``field``, the estimate and the free space.

    Warns
    -----
    ResourceCheckWarning
        When the free space of an existing folder cannot be read: naming
        ``field``, the estimate and the folder; the size is not checked.
        (A folder that does not exist is left to the writer, which names the
        file.)
    """
    folder = Path(path).resolve().parent
    try:
        free = shutil.disk_usage(folder).free
    except FileNotFoundError:
        return
    except OSError as exc:
        warnings.warn(
            f"{field}: the output {Path(path).name} would take about {_format(needed)}, not checked against "
            f"the free space: the free space in {folder} is unknown ({exc})",
            ResourceCheckWarning,
            stacklevel=2,
        )
        return
    if needed > free:
        raise ScenarioError(
            field,
            f"the output {Path(path).name} would take about {_format(needed)}, more than the "
            f"{_format(free)} free in {folder}",
        )
