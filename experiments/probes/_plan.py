"""What the probes share: the tracking experiment's own runs, planned in a scratch directory linked to the
results' prepared cache (nothing is written into the results directory), and the RBPF-HMM options."""

from __future__ import annotations

import tempfile
from contextlib import contextmanager
from pathlib import Path


def add_day_options(ap, session_help: str | None = None) -> None:
    """``--data`` (the day directory), ``--results`` (whose ``cache`` the runs use) and ``--session``."""
    ap.add_argument("--data", required=True)
    ap.add_argument("--results", required=True, help="results directory with the prepared cache")
    ap.add_argument("--session", required=True, help=session_help)


def add_rbpf_options(ap, prior="smoothed", dynamic="changed", weight="objects", static="place") -> None:
    """``--rbpf-prior/-dynamic/-weight/-static/-prior-clip`` and ``--max-range`` as ``dyngrid experiment`` has
    them; the defaults are the place variant's (docs/experiments.md) unless given."""
    ap.add_argument("--rbpf-prior", default=prior)
    ap.add_argument("--rbpf-dynamic", default=dynamic)
    ap.add_argument("--rbpf-weight", default=weight)
    ap.add_argument("--rbpf-static", default=static)
    ap.add_argument("--rbpf-prior-clip", type=float, default=0.02)
    ap.add_argument("--max-range", default="compare", choices=("compare", "skip"))


def rbpf_overrides(a, **kw) -> dict:
    """The experiment spec's fields of the parsed RBPF-HMM options, and ``kw``."""
    return dict(rbpf_prior=a.rbpf_prior, rbpf_dynamic_rule=a.rbpf_dynamic, rbpf_weight=a.rbpf_weight,
                rbpf_static=a.rbpf_static, rbpf_prior_clip=a.rbpf_prior_clip, max_range_policy=a.max_range, **kw)


def add_run_options(ap) -> None:
    """``--runs`` (per session), ``--only`` (run indices) and ``--workers``."""
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--only", default=None, help="comma-separated run indices (default: all)")
    ap.add_argument("--workers", type=int, default=2)


def share_cores(workers: int) -> None:
    """Give this pool worker its share of the cores, as the pool of ``dyngrid experiment`` does (else every
    worker's kernels run on every core)."""
    import os

    from dyngrid.config import set_threads
    from dyngrid.experiments.execute import worker_threads

    threads = worker_threads(workers)
    os.environ["DYNGRID_THREADS"] = str(threads)
    set_threads(threads)


@contextmanager
def tracking_tasks(data: str, results: str, overrides: dict):
    """The tasks of ``dyngrid experiment tracking`` with ``overrides``, planned in a scratch directory whose
    ``cache`` is RESULTS/cache; valid inside the ``with``."""
    from dyngrid.experiments.plan import plan_experiment

    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "cache").symlink_to(Path(results).resolve() / "cache")
        yield plan_experiment("tracking", data, tmp, overrides, progress=False).tasks


def _worker_start(patch, what, workers: int) -> None:
    """Pool worker start: its share of the cores, then ``patch(what)``."""
    share_cores(workers)
    patch(what)


def _run(task):
    from dyngrid.experiments.runs import run_one

    r = run_one(task)
    return task.session, task.run, bool(r["success"]), float(r["error_m"]), float(r["error_rad"])


def run_patched(a, patch, what, row) -> tuple[dict, int]:
    """The RBPF-HMM tracking runs of the parsed options ``a`` (:func:`add_day_options`, :func:`add_run_options`,
    :func:`add_rbpf_options`; ``--session`` may list several), in a pool whose workers take their share of
    the cores and run ``patch(what)`` first. ``row(session, run, success, error_m, error_rad)`` is called as
    each run ends. Returns ``({session: sorted failed runs}, number of runs)``."""
    from multiprocessing import Pool

    ov = rbpf_overrides(a, runs=a.runs, methods=("rbpf-hmm",), sessions=tuple(a.session.split(",")))
    fails: dict = {}
    with tracking_tasks(a.data, a.results, ov) as tasks:
        if a.only:
            keep = {int(x) for x in a.only.split(",")}
            tasks = [t for t in tasks if t.run in keep]
        with Pool(a.workers, initializer=_worker_start, initargs=(patch, what, a.workers)) as pool:
            for session, run, ok, em, er in pool.imap_unordered(_run, tasks):
                fails.setdefault(session, [])
                if not ok:
                    fails[session].append(run)
                row(session, run, ok, em, er)
        return {k: sorted(v) for k, v in sorted(fails.items())}, len(tasks)
