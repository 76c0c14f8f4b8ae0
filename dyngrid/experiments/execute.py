"""Execution of the runs of an experiment: in-process, a local process pool, or a Dask cluster; resumable.

Rows go to ``RESULTS/<experiment>/runs.csv`` the moment each run finishes (append-only: one line written
with a single ``write``, then ``flush`` and ``fsync``).  On restart the file is read back: its header must be
today's :data:`~dyngrid.experiments.runs.COLUMNS`, a last line without its newline (a kill in the middle of a
write) is cut off, and every finished ``(session, method, mode, run)`` is skipped.  So killing an experiment
and starting it again loses no finished run and repeats none.

Backends (the same :func:`~dyngrid.experiments.runs.run_one` everywhere; a row depends only on its task,
so the backend and the order of completion do not change it — only the timing columns):

* ``workers=1``: in this process;
* ``workers=K``: :class:`concurrent.futures.ProcessPoolExecutor` with K spawned workers, each with
  ``max(1, cores // K)`` numba threads;
* ``scheduler="tcp://host:8786"`` (or ``client=`` a :class:`dask.distributed.Client`): Dask distributed.
  Every worker needs dyngrid installed and the day directory and ``RESULTS/cache`` at the same paths (a
  shared file system); results come back to this process, which alone writes the CSV.
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path

from dyngrid.errors import DyngridError, InputError, OptionError
from dyngrid.experiments.runs import COLUMNS, TIMING_COLUMNS, Task, run_one


# ------------------------------------------------------------------------------------------------ CSV
def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return "" if not math.isfinite(v) else repr(v)
    if hasattr(v, "item"):  # numpy scalar
        return _fmt(v.item())
    return str(v)


def _parse(col: str, text: str):
    if text == "":  # None (an empty text field reads back as None too)
        return None
    t = COLUMNS[col]
    if t is bool:
        if text not in ("0", "1"):
            raise ValueError(text)
        return text == "1"
    if t is int:
        return int(text)
    if t is float:
        return float(text)
    return text


def format_row(row: dict) -> str:
    """One CSV line (with its newline) of ``row`` in :data:`COLUMNS` order."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_fmt(row.get(c)) for c in COLUMNS])
    return buf.getvalue()


def _header_difference(header: list) -> str:
    """What differs between a runs.csv header and :data:`COLUMNS`, in words."""
    want = list(COLUMNS)
    for i, (a, b) in enumerate(zip(header, want)):
        if a != b:
            return f"column {i + 1} is {a!r}, this dyngrid's is {b!r}"
    if len(header) < len(want):
        return f"it has {len(header)} columns, this dyngrid's {len(want)} (missing {want[len(header)]!r} ...)"
    return f"it has {len(header)} columns, this dyngrid's {len(want)} (extra {header[len(want)]!r} ...)"


def read_rows(path, *, warn=None) -> list[dict]:
    """Rows of a ``runs.csv`` (typed as :data:`COLUMNS`).

    A header other than :data:`COLUMNS`, or a row whose field does not parse (``run=x``), is an
    :class:`InputError` naming the line and the column.  A row whose ``(session, method, mode, run)`` an
    earlier line already has (two processes that wrote to one results directory) is left out, so no run counts
    twice; ``warn`` (default: a line on standard error) is told its line and the line it repeats.
    """
    path = Path(path)
    if not path.exists():
        return []
    text = path.read_text(encoding="utf-8", errors="replace")
    cut = text.rfind("\n") + 1  # what follows the last newline is an unfinished line
    if cut == 0:
        return []
    rd = csv.reader(io.StringIO(text[:cut]))
    header = next(rd)
    if header != list(COLUMNS):
        raise InputError(f"the columns of this runs.csv differ from this dyngrid's: {_header_difference(header)}; "
                         "move it away or use another --out", path, line=1)
    rows, first = [], {}
    for i, rec in enumerate(rd, start=2):
        if len(rec) != len(COLUMNS):
            raise InputError(f"row has {len(rec)} fields, expected {len(COLUMNS)}", path, line=i)
        row = {}
        for c, v in zip(COLUMNS, rec):
            try:
                row[c] = _parse(c, v)
            except ValueError:
                raise InputError(f"expected {COLUMNS[c].__name__}, got {v!r}", path, line=i, field=c) from None
        try:
            k = row_key(row)
        except (TypeError, ValueError):
            raise InputError("a row needs session, method, mode and run", path, line=i, field="run") from None
        if k in first:
            msg = (f"{path}:{i}: run {k} repeats line {first[k]} (two writers?); line {first[k]} is kept, "
                   "this one left out")
            if warn is None:
                import sys

                print(f"dyngrid: warning: {msg}", file=sys.stderr)
            else:
                warn(msg)
            continue
        first[k] = i
        rows.append(row)
    return rows


class RowLog:
    """Append-only ``runs.csv`` with crash recovery (see the module docstring)."""

    def __init__(self, path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.path.exists() and self.path.stat().st_size > 0:
            data = self.path.read_bytes()
            cut = data.rfind(b"\n") + 1
            if cut < len(data):  # an interrupted write: drop the partial line
                with open(self.path, "r+b") as fh:
                    fh.truncate(cut)
                    fh.flush()
                    os.fsync(fh.fileno())
            self.rows = read_rows(self.path)
            if cut == 0:  # not even a complete header
                self.path.write_text("")
        else:
            self.rows = []
        if not self.path.exists() or self.path.stat().st_size == 0:
            self._write(format_header())
        self.done = {row_key(r) for r in self.rows}

    def _write(self, text: str) -> None:
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())

    def append(self, row: dict) -> None:
        k = row_key(row)
        if k in self.done:
            raise OptionError(f"row {k} is already in {self.path}")
        self._write(format_row(row))
        self.rows.append(row)
        self.done.add(k)


def format_header() -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(list(COLUMNS))
    return buf.getvalue()


def row_key(row: dict) -> tuple:
    """``(session, method, mode, run)`` of a row (the key of :attr:`Task.key`)."""
    return (row["session"], row["method"], row["mode"], int(row["run"]))


def comparable(row: dict) -> dict:
    """A row without its timing columns (what two executions of the same task must agree on)."""
    return {k: v for k, v in row.items() if k not in TIMING_COLUMNS}


# ------------------------------------------------------------------------------------------------ backends
def _watch_parent(parent: int, every: float = 0.5) -> None:
    """Exit this worker as soon as the process that started it is gone (killed: its pool cannot stop us)."""
    import time

    while True:
        time.sleep(every)
        if os.getppid() != parent:
            os._exit(3)


def worker_threads(workers: int) -> int:
    """Numba threads of each of ``workers`` pool workers: their share of the cores, at least one."""
    return max(1, (os.cpu_count() or 1) // max(1, workers))


def _init_worker(threads: int, parent: int | None = None) -> None:
    if parent is not None:
        import threading

        threading.Thread(target=_watch_parent, args=(parent,), daemon=True, name="dyngrid-parent-watch").start()
    os.environ["DYNGRID_THREADS"] = str(threads)
    try:
        from dyngrid.config import set_threads

        set_threads(threads)
    except Exception:  # numba missing threads layer: keep its default
        pass


class RunFailed(DyngridError):
    """Some runs raised; the finished ones are saved."""


def execute(tasks: list[Task], csv_path, *, workers: int | None = None, scheduler: str | None = None,
            client=None, progress: bool = True, desc: str | None = None, on_row=None) -> dict:
    """Run the tasks not yet in ``csv_path``; append each row as it finishes.

    Parameters
    ----------
    tasks : list of Task
    csv_path : path
        ``RESULTS/<experiment>/runs.csv``.
    workers : int, optional
        Local processes (default: the number of cores); 1 runs in this process.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``); excludes ``workers``.
    client : dask.distributed.Client, optional
        An existing client (e.g. on a ``LocalCluster``), instead of ``scheduler``.
    progress : bool
        Show a tqdm bar (runs done, time left).
    on_row : callable, optional
        Called with each new row (after it is on disk).

    Returns
    -------
    dict
        ``{"done": rows written now, "skipped": already finished, "failed": [(key, message)], "total": n}``.

    Raises
    ------
    RunFailed
        When some runs raised (after all others finished and were written).
    """
    if scheduler is not None and client is not None:
        raise OptionError("give either a scheduler address or a client")
    if scheduler is not None and workers is not None:
        raise OptionError("--workers and --scheduler exclude each other")
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        raise OptionError("two tasks share a (session, method, mode, run) key")
    log = RowLog(csv_path)
    todo = [t for t in tasks if t.key not in log.done]
    summary = {"done": 0, "skipped": len(tasks) - len(todo), "failed": [], "total": len(tasks)}
    if not todo:
        return summary
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc=desc or Path(csv_path).parent.name, unit="run", dynamic_ncols=True,
                   smoothing=0.1)

    def finished(task, row=None, err=None):
        if err is not None:
            summary["failed"].append((task.key, f"{type(err).__name__}: {err}"))
        else:
            log.append(row)
            summary["done"] += 1
            if on_row is not None:
                on_row(row)
        if bar is not None:
            bar.update(1)
            if summary["failed"]:
                bar.set_postfix(failed=len(summary["failed"]))

    try:
        if client is not None or scheduler is not None:
            _run_dask(todo, finished, client, scheduler)
        else:
            k = workers if workers is not None else (os.cpu_count() or 1)
            if k < 1:
                raise OptionError(f"--workers must be >= 1, got {k}")
            if k == 1 or len(todo) == 1:
                for t in todo:
                    try:
                        row = run_one(t)
                    except (KeyboardInterrupt, SystemExit):
                        raise
                    except Exception as err:  # noqa: BLE001 - recorded and reported below
                        finished(t, err=err)
                    else:
                        finished(t, row)
            else:
                _run_pool(todo, finished, k)
    finally:
        if bar is not None:
            bar.close()
    if summary["failed"]:
        key, msg = summary["failed"][0]
        raise RunFailed(f"{len(summary['failed'])} of {len(todo)} runs failed (finished ones are saved in "
                        f"{csv_path}); first: {key}: {msg}")
    return summary


def _run_pool(todo, finished, k: int) -> None:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    threads = worker_threads(k)
    # a killed experiment must not leave its workers running: each watches this process
    ex = ProcessPoolExecutor(max_workers=k, mp_context=mp.get_context("spawn"), initializer=_init_worker,
                             initargs=(threads, os.getpid()))
    try:
        # keep at most 2K tasks in flight so an interrupt leaves little queued work behind
        pending = {}
        it = iter(todo)
        for t in it:
            pending[ex.submit(run_one, t)] = t
            if len(pending) >= 2 * k:
                break
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                t = pending.pop(f)
                err = f.exception()
                if err is not None:
                    finished(t, err=err)
                else:
                    finished(t, f.result())
                nxt = next(it, None)
                if nxt is not None:
                    pending[ex.submit(run_one, nxt)] = nxt
    except BaseException:
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    ex.shutdown(wait=True)


def _run_dask(todo, finished, client, scheduler) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise OptionError("--scheduler needs dask.distributed (pip install 'dask[distributed]')") from None
    own = client is None
    if own:
        client = Client(scheduler)
    try:
        futures = client.map(run_one, todo, pure=False, key=[f"dyngrid-run-{'-'.join(map(str, t.key))}"
                                                               f"-{t.experiment}" for t in todo])
        index = {f.key: t for f, t in zip(futures, todo)}
        for f in as_completed(futures):
            t = index[f.key]
            if f.status == "error":
                finished(t, err=f.exception())
            else:
                finished(t, f.result())
            f.release()
    finally:
        if own:
            client.close()
