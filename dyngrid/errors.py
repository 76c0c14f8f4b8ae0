"""Exceptions for user mistakes: they carry the file, line and field that are wrong.

The CLI catches :class:`DyngridError` and prints ``str(err)`` as one line with exit status 1; anything
else is a bug in dyngrid and keeps its traceback.
"""

from __future__ import annotations

from pathlib import Path


class DyngridError(Exception):
    """Base class for errors the user can fix (bad input, bad options)."""


class InputError(DyngridError, ValueError):
    """Bad content in an input file.

    Parameters
    ----------
    message : str
        What is wrong, in one sentence.
    path : str or Path, optional
        The file.
    line : int, optional
        1-based line number in ``path``.
    field : str, optional
        The record field or key (``"FLASER range[17]"``, ``"resolution"``).

    ``str(err)`` reads ``path:line: field: message``, the form compilers use, so editors jump to it.
    """

    def __init__(self, message: str, path: str | Path | None = None, line: int | None = None,
                 field: str | None = None):
        self.message = message
        self.path = None if path is None else str(path)
        self.line = line
        self.field = field
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = ""
        if self.path is not None:
            where = self.path
            if self.line is not None:
                where += f":{self.line}"
            where += ": "
        elif self.line is not None:
            where = f"line {self.line}: "
        fld = f"{self.field}: " if self.field else ""
        return f"{where}{fld}{self.message}"


class OptionError(DyngridError, ValueError):
    """A bad combination or value of options (unknown method, missing ``--dynamic`` ...)."""
