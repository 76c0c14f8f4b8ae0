"""Output paths: checked before a command does any work, written atomically.

Every command front calls :func:`check_outputs` with its output options and its input files before it reads
or computes anything.  The rules (each broken rule is one :class:`~dyngrid.errors.OptionError` naming the
option and the path):

* an output is never an input: not the same path, not the same file (hard or symbolic links, ``..``);
* the outputs of one command are distinct from each other (including the files written beside an output,
  such as the PGM of a map YAML);
* a file output's directory exists and is a directory, and the output itself is not a directory;
* a directory output is not an existing regular file, and no part of its path is one;
* a file output ends in one of the suffixes its option allows (``.png`` for pictures, ``.yaml`` for maps ...).

Writers go through :func:`atomic_path` / :func:`atomic_open`: the data goes to a hidden temporary file in the
output's own directory, which is renamed over the output (:func:`os.replace`) only once it is complete, so an
interrupted run leaves the old file or none — never half a file.

This module imports nothing heavy (``--help`` stays instant).
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
from dataclasses import dataclass
from pathlib import Path

from dyngrid.errors import OptionError

#: Suffixes of the kinds of output files (lower case; compared case-insensitively).
PNG = (".png",)
JSON = (".json",)
TUM = (".tum", ".txt")
MAP_YAML = (".yaml", ".yml")
NPZ = (".npz",)
CARMEN = (".log", ".clf", ".gz", ".bz2")
WORLD_YAML = (".yaml", ".yml")


@dataclass(frozen=True)
class Output:
    """One output of a command.

    Parameters
    ----------
    option : str
        The option that names it (``"--out"``), used in error messages.
    path : str or Path
    suffixes : tuple of str, optional
        Allowed endings (``PNG``, ``TUM`` ...); ``None``: any.
    kind : {"file", "dir"}
        A file, or a directory the command creates (or fills).
    """

    option: str
    path: str | Path
    suffixes: tuple | None = None
    kind: str = "file"


def _key(p: Path) -> str:
    return os.path.normcase(os.path.realpath(p))


def _same(a: Path, b: Path) -> bool:
    if _key(a) == _key(b):
        return True
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def _inside(child: Path, parent: Path) -> bool:
    """Whether ``child`` lies inside the directory ``parent`` (resolved paths)."""
    c, p = _key(child), _key(parent)
    return c != p and c.startswith(p.rstrip(os.sep) + os.sep)


def _file_ancestor(p: Path) -> Path | None:
    """The first existing ancestor of ``p`` that is not a directory, or None."""
    for a in Path(os.path.abspath(p)).parents:
        if a.exists():
            return None if a.is_dir() else a
    return None


def check_outputs(outputs, inputs=()) -> None:
    """Check output paths against each other, the inputs and the file system (rules in the module docstring).

    Parameters
    ----------
    outputs : iterable of Output
        ``None`` paths are ignored (an option not given).
    inputs : iterable of (str, path)
        ``(option or argument name, path)`` of every file or directory the command reads; ``None`` paths are
        ignored.  A ROS 2 bag directory among them also protects the files inside it.

    Raises
    ------
    OptionError
        Naming the option and the path.
    """
    outs = [o for o in outputs if o.path is not None]
    ins = [(name, Path(p)) for name, p in inputs if p is not None]
    for o in outs:
        p = Path(o.path)
        if str(o.path) == "":
            raise OptionError(f"{o.option}: empty path")
        for name, q in ins:
            if _same(p, q):
                also = "" if str(q) == str(o.path) else f" ({q})"
                raise OptionError(f"{o.option} {o.path}: would overwrite the input {name}{also}")
            if q.is_dir() and _inside(p, q) and o.kind == "file" and _is_data_dir(q):
                raise OptionError(f"{o.option} {o.path}: lies inside the input {name} ({q})")
        if o.suffixes is not None and o.kind == "file":
            name = p.name.lower()
            if not any(name.endswith(s) and len(name) > len(s) for s in o.suffixes):
                raise OptionError(f"{o.option} {o.path}: must end in {' or '.join(o.suffixes)}")
        bad = _file_ancestor(p)
        if bad is not None:
            raise OptionError(f"{o.option} {o.path}: {bad} is a file, not a directory")
        if o.kind == "file":
            parent = Path(os.path.abspath(p)).parent
            if not parent.is_dir():
                raise OptionError(f"{o.option} {o.path}: directory {parent} does not exist")
            if p.is_dir():
                raise OptionError(f"{o.option} {o.path}: is a directory, expected a file name")
        elif p.exists() and not p.is_dir():
            raise OptionError(f"{o.option} {o.path}: is a file, expected a directory")
    for i, a in enumerate(outs):
        for b in outs[i + 1:]:
            pa, pb = Path(a.path), Path(b.path)
            if _same(pa, pb):
                raise OptionError(f"{a.option} and {b.option} name the same file {a.path}")


def _is_data_dir(q: Path) -> bool:
    """A directory read as one input (a ROS 2 bag): nothing may be written into it."""
    return (q / "metadata.yaml").exists()


# ------------------------------------------------------------------------------------------------ writing
def _temp_name(path: Path) -> Path:
    """A hidden name in ``path``'s directory that keeps its suffixes (writers pick the format by them)."""
    name = path.name
    base, dot, ext = name.partition(".")
    token = f"{os.getpid()}-{secrets.token_hex(4)}"
    tail = f".{ext}" if dot else ""
    return path.with_name(f".{base}.part-{token}{tail}")


@contextlib.contextmanager
def atomic_path(path: str | Path):
    """A temporary path beside ``path`` to write to; renamed to ``path`` when the block ends without error.

    The temporary name keeps ``path``'s suffixes (``.png``, ``.log.gz``), so writers that choose their format
    by the name write the right one.  A directory written there (a ROS 2 bag) is renamed as a whole.  On an
    error the temporary file or directory is removed and ``path`` is left as it was.
    """
    path = Path(path)
    tmp = _temp_name(path)
    try:
        yield tmp
        if tmp.is_dir():
            if path.is_dir():
                shutil.rmtree(path)
            os.replace(tmp, path)
        elif tmp.exists():
            _fsync(tmp)
            os.replace(tmp, path)
    except BaseException:
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                tmp.unlink()
        raise


@contextlib.contextmanager
def atomic_slot(path: str | Path):
    """Like :func:`atomic_path`, but the temporary path has ``path``'s own name, inside a hidden temporary
    directory beside it (for writers that name what they write after their target, as a ROS 2 bag names its
    database after its directory)."""
    path = Path(path)
    holder = _temp_name(path.with_name(path.name.split(".")[0] or "out"))
    holder.mkdir()
    tmp = holder / path.name
    try:
        yield tmp
        if tmp.exists():
            if tmp.is_file():
                _fsync(tmp)
            if path.is_dir() and tmp.is_dir():
                shutil.rmtree(path)
            os.replace(tmp, path)
    finally:
        shutil.rmtree(holder, ignore_errors=True)


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kwargs):
    """``open(path, mode)`` for writing, atomically (see :func:`atomic_path`)."""
    if "w" not in mode:
        raise ValueError(f"atomic_open writes whole files; mode must contain 'w', got {mode!r}")
    with atomic_path(path) as tmp:
        with open(tmp, mode, **kwargs) as fh:
            yield fh


def _fsync(p: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(p, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_text(path: str | Path, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_open(path, "w", encoding=encoding) as fh:
        fh.write(text)


def write_json(path: str | Path, obj, **kwargs) -> None:
    """``json.dump(obj)`` to ``path`` atomically, refusing NaN and infinities (they are not JSON):
    non-finite floats are written as ``null``."""
    import json

    text = json.dumps(_finite(obj), allow_nan=False, **kwargs)
    write_text(path, text + "\n" if kwargs.get("indent") is not None else text)


def _finite(obj):
    import math

    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if hasattr(obj, "tolist") and hasattr(obj, "shape"):  # numpy scalar or array
        return _finite(obj.tolist())
    return obj


def save_figure(fig, path: str | Path, **kwargs) -> None:
    """``fig.savefig(path)`` atomically (the format from ``path``'s suffix)."""
    path = Path(path)
    kwargs.setdefault("format", path.suffix.lstrip(".").lower() or None)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, **kwargs)


# ------------------------------------------------------------------------------------------------ helpers
def map_outputs(option: str, yaml_path) -> list:
    """The files :func:`dyngrid.io.mapserver.save_map` writes for ``yaml_path``: the YAML and its PGM."""
    if yaml_path is None:
        return []
    p = Path(yaml_path)
    return [Output(option, p, MAP_YAML), Output(f"{option} (its image)", p.with_name(p.stem + ".pgm"))]
