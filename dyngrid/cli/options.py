"""Small option parsers shared by the commands (import nothing heavy: ``--help`` stays instant)."""

from __future__ import annotations


def numbers(text: str, name: str, n: int = 3) -> list:
    """``"X,Y,THETA"``-style option ``name`` as ``n`` finite floats; anything else is an
    :class:`~dyngrid.errors.OptionError` naming the option."""
    from dyngrid.errors import OptionError

    parts = [p for p in text.replace(" ", "").split(",") if p != ""]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise OptionError(f"{name} must be {n} comma-separated numbers, got {text!r}") from None
    if len(vals) != n or not all(v == v and abs(v) != float("inf") for v in vals):
        raise OptionError(f"{name} must be {n} comma-separated finite numbers, got {text!r}")
    return vals
