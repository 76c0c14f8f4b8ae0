"""From an experiment name and a day to a checked plan, and from a plan to rows on disk.

:func:`plan_experiment` resolves the spec (paper defaults + overrides), checks that every method can run,
prepares the day (cached) and lists the tasks; :func:`run_experiment` writes ``config.json`` (the resolved
configuration, next to the rows) and executes the tasks (:func:`dyngrid.experiments.execute.execute`).

Results of different settings never mix in one ``runs.csv``: when ``config.json`` exists, every field of
the spec but ``runs``, ``methods`` and ``sessions`` (which only add or select rows) must be the same.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

from dyngrid.errors import OptionError
from dyngrid.experiments.prepare import PreparedDay, prepare_day
from dyngrid.experiments.protocol import ExperimentSpec, default_spec
from dyngrid.experiments.runs import Task, check_method, make_tasks

#: Fields that may change between parts of one experiment.
EXTENSIBLE = ("runs", "methods", "sessions")
#: Fields that do not enter a row (beyond its key): rows of two experiments that agree on every other field
#: are the same computation (tracking, rejection, experience and memory share their tracking rows).
NOT_IN_ROW = ("name", "modes", "methods", "runs", "sessions")


@dataclass
class Plan:
    spec: ExperimentSpec
    day: PreparedDay
    tasks: list
    dir: Path

    @property
    def csv(self) -> Path:
        return self.dir / "runs.csv"


def needs(spec: ExperimentSpec) -> set:
    """Artifacts of :func:`~dyngrid.experiments.prepare.prepare_day` the methods of ``spec`` read."""
    m = set(spec.methods)
    out = set()
    if m & {"mcl-s", "mcl-tm", "rbpf-hmm"}:
        out.add("mcl_s")
    if m & {"mcl-gt", "experience-gt"}:
        out.add("gt")
    if "experience" in m:
        out.add("mapped")
    if "rbpf-hmm" in m:
        out.add("dynamic")
        if spec.rbpf_prior == "smoothed":
            out.add("smoothed")
    return out


def resolve_spec(name: str, overrides: dict | None = None) -> ExperimentSpec:
    """The paper's spec of ``name`` with the non-None ``overrides`` applied (validated)."""
    spec = default_spec(name)
    ov = dict(overrides or {})
    for k in ("methods", "sessions"):
        if ov.get(k) is not None:
            ov[k] = tuple(ov[k])
    return spec.with_options(**ov)


def plan_experiment(name: str, data_dir, results_dir, overrides: dict | None = None, progress=None) -> Plan:
    """Resolve, check and prepare experiment ``name`` on the day ``data_dir``."""
    spec = resolve_spec(name, overrides)
    for m in spec.methods:
        check_method(m)
    results_dir = Path(results_dir)
    d = results_dir / spec.name
    _check_config(d / "config.json", spec)
    need = needs(spec)
    sessions = spec.sessions if not {"experience", "experience-gt"} & set(spec.methods) else None
    day = prepare_day(data_dir, results_dir, need=need, learn_method=spec.learn_method, sessions=sessions,
                      progress=progress)
    return Plan(spec, day, make_tasks(spec, day), d)


def _check_config(path: Path, spec: ExperimentSpec) -> None:
    if not path.exists():
        return
    try:
        old = json.loads(path.read_text())["experiment"]
    except (ValueError, KeyError, TypeError):
        raise OptionError(f"{path} is unreadable; move the directory away or use another --out") from None
    new = spec.to_dict()
    # a field added to the spec after the results were written reads as its default there
    defaults = type(spec)(name=spec.name, methods=spec.methods).to_dict()
    diff = [k for k in new if k not in EXTENSIBLE and old.get(k, defaults[k]) != new[k]]
    if diff:
        k = diff[0]
        raise OptionError(f"{path.parent} holds results made with {k}={old.get(k)!r}, not {new[k]!r}; "
                          "use another --out (rows of different settings must not mix)")


def write_config(plan: Plan, command=None) -> Path:
    """``<experiment>/config.json``: resolved spec, day (paths, manifest hash), dyngrid version, command."""
    from dyngrid import __version__

    plan.dir.mkdir(parents=True, exist_ok=True)
    path = plan.dir / "config.json"
    doc = {"experiment": plan.spec.to_dict(), "day": plan.day.to_dict(), "dyngrid_version": __version__,
           "command": list(command) if command else None,
           "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "tasks": len(plan.tasks),
           "seed_rule": "sha256(f'{base_seed}/{session}/{run}')[:8] little-endian & (2**63-1); "
                        "start stream default_rng([seed, 0]), filter stream default_rng([seed, 1])"}
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    os.replace(tmp, path)
    return path


def reuse_rows(plan: Plan) -> int:
    """Copy into ``plan``'s ``runs.csv`` the rows its tasks would recompute and another experiment of the same
    results directory already has: same day (manifest hash), same cache, and every spec field that enters a
    row equal (:data:`NOT_IN_ROW` aside).  A row depends only on its task (the tests check this across
    backends), so the copy is what the run would give; its ``experiment`` is set to this one and its ``host``
    (a timing column) to ``reused:<experiment>``.  Returns the number of rows copied."""
    from dyngrid.experiments.execute import RowLog, read_rows, row_key

    mine = {k: v for k, v in plan.spec.to_dict().items() if k not in NOT_IN_ROW}
    log = RowLog(plan.csv)
    wanted = {t.key for t in plan.tasks} - log.done
    n = 0
    for other in sorted(plan.dir.parent.iterdir()):
        if not wanted or other == plan.dir or not (other / "runs.csv").exists():
            continue
        try:
            cfg = json.loads((other / "config.json").read_text())
        except (OSError, ValueError):
            continue
        theirs = {k: v for k, v in cfg.get("experiment", {}).items() if k not in NOT_IN_ROW}
        if theirs != mine or cfg.get("day", {}).get("manifest_sha256") != plan.day.manifest_sha256:
            continue
        for row in read_rows(other / "runs.csv"):
            k = row_key(row)
            if k in wanted and not str(row.get("host") or "").startswith("reused:"):
                row = dict(row, experiment=plan.spec.name, host=f"reused:{other.name}")
                log.append(row)
                wanted.discard(k)
                n += 1
    return n


def run_experiment(plan: Plan, *, workers=None, scheduler=None, client=None, progress=True, command=None,
                   reuse: bool = True) -> dict:
    """Write the configuration, copy rows other experiments already computed (``reuse``), then run the
    unfinished tasks of ``plan`` (see :func:`execute`); the summary gains ``reused``."""
    from dyngrid.experiments.execute import execute

    write_config(plan, command)
    reused = reuse_rows(plan) if reuse else 0
    summary = execute(plan.tasks, plan.csv, workers=workers, scheduler=scheduler, client=client,
                      progress=progress, desc=plan.spec.name)
    summary["reused"] = reused
    summary["skipped"] -= reused
    return summary


__all__ = ["Plan", "Task", "needs", "resolve_spec", "plan_experiment", "reuse_rows", "run_experiment", "write_config"]
