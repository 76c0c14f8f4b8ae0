"""One writer per results directory.

``dyngrid experiment`` (and ``dyngrid demo``) hold ``RESULTS/.lock`` while they run: an exclusive
:func:`fcntl.flock` on the file, which holds the process id.  A second process on the same directory gets one
line naming that process instead of appending to the same ``runs.csv``.  The kernel drops the lock when its
process ends, however it ends (SIGKILL included), so a lock file left by a killed process is taken over by the
next run; a run that ends normally removes it.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from dyngrid.errors import OptionError

LOCK_NAME = ".lock"


@contextlib.contextmanager
def results_lock(results):
    """Hold the lock of the results directory ``results`` (created if missing) for the ``with`` block.

    Raises
    ------
    OptionError
        When another process holds it (naming its process id and the lock file).
    """
    import fcntl

    results = Path(results)
    results.mkdir(parents=True, exist_ok=True)
    path = results / LOCK_NAME
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            other = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "another process"
            os.close(fd)
            raise OptionError(f"{results} is in use by dyngrid process {other} (lock {path}); wait for it to "
                              "finish or give another --out") from None
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # the holder removed the file as we opened it: lock the one there is now
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        yield path
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)  # before unlocking: a process waiting on this file sees it gone and retries
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)
