"""Domain exceptions and warnings raised by spinaxis.

Every error a user can cause by giving bad input derives from
:class:`SpinaxisError`, so a front end (the CLI) can catch exactly those and
report them in one line without a traceback. The input-related errors also
derive from :class:`ValueError`, so generic callers that already catch
``ValueError`` keep working.
"""

from __future__ import annotations

__all__ = [
    "SpinaxisError",
    "ScenarioError",
    "ModelError",
    "InputFileError",
    "UnstableSpinWarning",
    "ValidityWarning",
    "ResourceCheckWarning",
]


class SpinaxisError(Exception):
    """Base class of every error raised deliberately by spinaxis."""


class ScenarioError(SpinaxisError, ValueError):
    """A scenario or parameter value is invalid.

    Parameters
    ----------
    field : str
        Dotted path of the offending field as it appears in the TOML scenario
        file (for example ``"body.inertia"``), or the attribute name of a
        dataclass when the error comes from building parameters in Python.
        For a file that cannot be parsed at all it is the file name.
    reason : str
        Human-readable explanation, phrased so that ``"<field>: <reason>"``
        reads as a sentence (for example ``"must be > 0"``).

    Attributes
    ----------
    field : str
        As given.
    reason : str
        As given.

    Examples
    --------
    >>> str(ScenarioError("body.mass", "must be > 0"))
    'body.mass: must be > 0'
    """

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(field, reason)
        self.field = field
        self.reason = reason

    def __str__(self) -> str:
        return f"{self.field}: {self.reason}"


class ModelError(SpinaxisError, ValueError):
    """A model was asked for something it cannot do.

    Examples are an unknown model name or option; a burn, or a spin changed
    by an axial torque ``M3``, with too little spin for the burning closed
    form, whose adiabatic series then diverges
    (:data:`spinaxis.guard.SERIES_LIMIT`); an ``M3`` given as a CasADi
    symbol (it sets the spin history, so it must be a number); and a
    closed-form result that overflowed.
    """


class InputFileError(SpinaxisError, ValueError):
    """An input data file (for example a CSV table) is malformed.

    Parameters
    ----------
    path : str
        Path of the file as given by the user.
    line : int or None
        1-based line number of the problem, if known.
    column : int or None
        1-based column number of the problem, if known.
    reason : str
        Human-readable explanation.

    Examples
    --------
    >>> str(InputFileError("loads.csv", 3, 2, "not a number"))
    'loads.csv:3:2: not a number'
    """

    def __init__(
        self,
        path: str,
        line: int | None,
        column: int | None,
        reason: str,
    ) -> None:
        super().__init__(path, line, column, reason)
        self.path = str(path)
        self.line = line
        self.column = column
        self.reason = reason

    def __str__(self) -> str:
        location = self.path
        if self.line is not None:
            location += f":{self.line}"
            if self.column is not None:
                location += f":{self.column}"
        return f"{location}: {self.reason}"


class UnstableSpinWarning(UserWarning):
    """The linearised spin is unstable (``a1 * a2 < 0``).

    The small-angle solution then grows like ``exp(|Omega| t)`` and is valid
    only while the angles stay small.
    """


class ValidityWarning(UserWarning):
    """The small-angle closed form is estimated to leave its domain.

    Emitted by :func:`spinaxis.validity.warn` when the estimate of the
    closed form's own error (:func:`spinaxis.validity.estimate`) passes its
    threshold.

    Parameters
    ----------
    message : str
        Names each flagged quantity and its estimate.
    quantities : tuple of str
        The flagged quantities (``"rates"``, ``"attitude"``, ``"velocity"``).

    Attributes
    ----------
    quantities : tuple of str
        As given.
    """

    def __init__(self, message: str, quantities: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.quantities = tuple(quantities)


class ResourceCheckWarning(UserWarning):
    """A memory or disk check of :mod:`spinaxis.resources` could not be made.

    The machine would not say how much memory is available or how much
    space is free; the message names the input, its estimate and what could
    not be read, and the run goes on unchecked (no size is assumed).
    """
