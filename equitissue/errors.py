"""Exceptions raised by equitissue."""

from __future__ import annotations

import functools

__all__ = [
    "ConvergenceError",
    "EquitissueError",
    "InvalidLoadsError",
    "InvalidTissueError",
    "NoEquilibriumError",
    "require_tissue",
]


class EquitissueError(Exception):
    """Base class of every error equitissue raises on purpose."""


class InvalidTissueError(EquitissueError, ValueError):
    """A tissue field is malformed.

    Parameters
    ----------
    field : str
        Name of the offending field.
    message : str
        What is wrong; the error text is ``"<field>[<index>]: <message>"``.
    index : int, optional
        First offending particle or link index.

    Attributes
    ----------
    field : str
        Name of the offending field (``"positions"``, ``"links"``, ...).
    index : int or None
        First offending particle or link index, where there is one.
    """

    def __init__(self, field: str, message: str, index: int | None = None) -> None:
        where = f"{field}[{index}]" if index is not None else field
        super().__init__(f"{where}: {message}")
        self.field = field
        self.index = index
        self._message = message

    def __reduce__(self):
        """Rebuild from the constructor's arguments (so the error crosses process pools)."""
        return type(self), (self.field, self._message, self.index)


class InvalidLoadsError(EquitissueError, ValueError):
    """External loads or constraints are malformed (same attributes as :class:`InvalidTissueError`).

    Parameters
    ----------
    field : str
        Name of the offending field or argument (``"forces"``, ``"axes"``, ...).
    message : str
        What is wrong; the error text is ``"<field>[<index>]: <message>"``.
    index : int, optional
        First offending particle index, where there is one.
    """

    def __init__(self, field: str, message: str, index: int | None = None) -> None:
        where = f"{field}[{index}]" if index is not None else field
        super().__init__(f"{where}: {message}")
        self.field = field
        self.index = index
        self._message = message

    def __reduce__(self):
        """Rebuild from the constructor's arguments (so the error crosses process pools)."""
        return type(self), (self.field, self._message, self.index)


class NoEquilibriumError(EquitissueError):
    """The loads admit no mechanical equilibrium.

    E.g. a net external force or torque on a body that is free to translate
    or rotate (no anchor, eq ``fix1``, and no fixed degree of freedom, eqs
    ``relaxF``, ``relaxM``).
    """


class ConvergenceError(EquitissueError):
    """Raised by ``equilibrate(..., raise_on_failure=True)`` when the solver stops without converging.

    ``result`` holds the unconverged result.

    Parameters
    ----------
    message : str
        Why the solver stopped.
    result : Equilibrium, optional
        The unconverged result (kept as the attribute ``result``).
    """

    def __init__(self, message: str, result: object = None) -> None:
        super().__init__(message)
        self.result = result


def require_tissue(value, where: str) -> None:
    """Refuse anything but a :class:`~equitissue.Tissue` where one is expected.

    Parameters
    ----------
    value : object
        What the caller was given as its tissue.
    where : str
        The public function or class that was called (named in the error).

    Raises
    ------
    TypeError
        ``value`` is not a Tissue.
    """
    if not isinstance(value, _tissue_class()):
        raise TypeError(f"{where}: tissue must be a Tissue, not {type(value).__name__}")


@functools.cache
def _tissue_class() -> type:
    """:class:`~equitissue.Tissue`, imported on first use (the tissue module imports this one)."""
    from .tissue import Tissue

    return Tissue
