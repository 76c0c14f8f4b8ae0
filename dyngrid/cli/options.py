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


def integer(value, name: str, lo: int | None = None, hi: int | None = None, what: str = ""):
    """Check an integer option: ``lo <= value <= hi`` (``None``: unbounded, and ``value`` ``None`` passes);
    otherwise an :class:`~dyngrid.errors.OptionError` naming the option and the bound (``what`` names a limit)."""
    from dyngrid.errors import OptionError

    if value is None:
        return None
    if lo is not None and value < lo:
        raise OptionError(f"{name} must be >= {lo}, got {value}")
    if hi is not None and value > hi:
        raise OptionError(f"{name} must be <= {hi:,}{what}, got {value:,}")
    return value


def real(value, name: str, lo: float | None = None, hi: float | None = None, *, open_lo: bool = False):
    """Check a float option: finite, ``value >= lo`` (``> lo`` with ``open_lo``), ``value <= hi``."""
    import math

    from dyngrid.errors import OptionError

    if value is None:
        return None
    if not math.isfinite(value):
        raise OptionError(f"{name} must be a finite number, got {value}")
    if lo is not None and (value <= lo if open_lo else value < lo):
        raise OptionError(f"{name} must be {'>' if open_lo else '>='} {lo:g}, got {value:g}")
    if hi is not None and value > hi:
        raise OptionError(f"{name} must be <= {hi:g}, got {value:g}")
    return value


def seed(value, name: str = "--seed"):
    """A random seed option: an integer >= 0 (numpy's seeds)."""
    return integer(value, name, lo=0)
