"""``.npz`` members checked from their headers before anything is inflated.

:func:`npz_headers` reads, for every ``name.npy`` member of a zip file, the size the zip directory says it
inflates to and the ``.npy`` header at the start of its stream (:func:`numpy.lib.format.read_magic` and
``read_array_header_*``: shape, dtype, order) — a few hundred bytes each, whatever the arrays hold.  Readers
compare those with what they expect, and only then load the arrays, so a small file whose members would inflate
to gigabytes is refused with an error instead of exhausting memory.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass

import numpy as np

from dyngrid.errors import InputError
from dyngrid.limits import MAX_ARRAY_BYTES


@dataclass(frozen=True)
class Member:
    """One array of a ``.npz`` as its headers describe it."""

    name: str
    shape: tuple
    dtype: np.dtype
    inflated_bytes: int  # from the zip directory

    @property
    def nbytes(self) -> int:
        n = 1
        for d in self.shape:
            n *= int(d)
        return n * self.dtype.itemsize


def npz_headers(path, max_bytes: int = MAX_ARRAY_BYTES) -> dict:
    """``{name: Member}`` of the ``.npy`` members of the ``.npz`` at ``path``, without loading any array.

    Raises
    ------
    InputError
        Naming the member, when the file is not a zip, a member is not a ``.npy`` array, holds Python objects,
        or would take more than ``max_bytes`` (by its header's shape and dtype, or by its inflated size).
    """
    from numpy.lib import format as npf

    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as err:
        if isinstance(err, FileNotFoundError):
            raise
        raise InputError(f"not a readable .npz file (truncated or corrupt?): {err}", path) from None
    out = {}
    with zf:
        for info in zf.infolist():
            if not info.filename.endswith(".npy"):
                continue
            name = info.filename[:-4]
            if info.file_size > max_bytes + 4096:
                raise InputError(f"member inflates to {info.file_size:,} bytes, more than dyngrid reads "
                                 f"({max_bytes:,}, dyngrid.limits.MAX_ARRAY_BYTES)", path, field=name)
            try:
                with zf.open(info) as fh:
                    version = npf.read_magic(fh)
                    if version == (1, 0):
                        shape, fortran, dtype = npf.read_array_header_1_0(fh)
                    elif version == (2, 0):
                        shape, fortran, dtype = npf.read_array_header_2_0(fh)
                    else:
                        raise ValueError(f".npy format version {version} is not supported")
            except MemoryError:
                raise
            except Exception as err:  # noqa: BLE001 - numpy's header parser raises SyntaxError, TokenError, ...
                raise InputError(f"not a readable .npy array (truncated or corrupt?): {err}", path,
                                 field=name) from None
            if dtype.hasobject:
                raise InputError("holds Python objects; dyngrid reads plain arrays only", path, field=name)
            m = Member(name, tuple(int(d) for d in shape), dtype, int(info.file_size))
            if any(d < 0 for d in m.shape) or m.nbytes > max_bytes:
                raise InputError(f"array of shape {m.shape} and dtype {dtype} would take {m.nbytes:,} bytes, "
                                 f"more than dyngrid reads ({max_bytes:,}, dyngrid.limits.MAX_ARRAY_BYTES)",
                                 path, field=name)
            out[name] = m
    return out


def check_member(members: dict, name: str, path, *, shape=None, kinds: str = "fiub") -> Member:
    """Member ``name`` must exist, have ``shape`` (when given) and a dtype of one of ``kinds`` (numpy dtype
    kind letters: ``f`` float, ``i``/``u`` integer, ``b`` bool, ``U`` string); else :class:`InputError`."""
    m = members.get(name)
    if m is None:
        raise InputError("missing key", path, field=name)
    if m.dtype.kind not in kinds:
        want = {"f": "float", "i": "integer", "u": "integer", "b": "bool", "U": "string"}
        names = sorted({want.get(k, k) for k in kinds})
        raise InputError(f"expected {' or '.join(names)} values, got dtype {m.dtype}", path, field=name)
    if shape is not None and m.shape != tuple(shape):
        what = "a single value" if shape == () else f"shape {tuple(shape)}"
        raise InputError(f"expected {what}, got shape {m.shape}", path, field=name)
    return m
