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

from dyngrid.config import RBPF_MAX_RANGE_DEFAULTS, RBPF_WEIGHT_BEAM_PICK_DEFAULTS, RBPF_WEIGHT_BEAMS_DEFAULTS
from dyngrid.errors import OptionError
from dyngrid.experiments.prepare import PreparedDay, prepare_day
from dyngrid.experiments.protocol import METHODS, ExperimentSpec, default_spec, recorded_spec
from dyngrid.experiments.runs import Task, check_method, make_tasks
from dyngrid.options import canonical_names

#: Fields that may change between parts of one experiment.
EXTENSIBLE = ("runs", "methods", "sessions")
#: Fields that do not enter a row (beyond its key): rows of two experiments that agree on every other field
#: are the same computation (tracking, rejection, experience and memory share their tracking rows).
NOT_IN_ROW = ("name", "modes", "methods", "runs", "sessions")
#: Fields only some methods read (RBPF-HMM's options and the estimator of its dynamic grids; the sessions the
#: history-using methods draw on): a row of any other method does not depend on them.
_RBPF = ("rbpf-hmm", "rbpf-periodic")
FIELD_METHODS = {"learn_method": _RBPF, "prior": ("rbpf-hmm",), "weight": _RBPF, "dynamic_rule": _RBPF,
                 "static_source": _RBPF, "prior_clip": _RBPF, "rbpf_weight_beams": _RBPF,
                 "rbpf_weight_beam_pick": _RBPF,
                 "rbpf_max_range_policy": _RBPF,
                 "max_range_policy": tuple(m for m in METHODS if m not in _RBPF),
                 "history": ("mcl-s", "mcl-tm", "rbpf-hmm", "rbpf-periodic", "experience", "experience-gt"),
                 "experience_sessions": ("experience", "experience-gt")}


#: RBPF-HMM's options whose value None is the default of the run's mode, with those defaults.
BY_MODE = {"rbpf_max_range_policy": RBPF_MAX_RANGE_DEFAULTS, "rbpf_weight_beams": RBPF_WEIGHT_BEAMS_DEFAULTS,
           "rbpf_weight_beam_pick": RBPF_WEIGHT_BEAM_PICK_DEFAULTS}


def row_settings(spec: dict, method: str, mode: str | None = None) -> dict:
    """The fields of a resolved spec (:meth:`ExperimentSpec.to_dict`; fields it lacks read as their defaults,
    earlier names and meanings as the current ones: :func:`~dyngrid.experiments.protocol.recorded_spec`) that
    decide a row of ``method`` (in ``mode``: RBPF-HMM's default no-return policy is that of the mode,
    :data:`~dyngrid.config.RBPF_MAX_RANGE_DEFAULTS`): all but :data:`NOT_IN_ROW` and the fields
    :data:`FIELD_METHODS` gives to other methods only."""
    spec = recorded_spec(spec)
    for k, by_mode in BY_MODE.items():
        if mode is not None and spec.get(k) is None:
            spec[k] = by_mode[mode]
    defaults = ExperimentSpec(name="tracking", methods=("mcl-s",)).to_dict()
    return {k: spec.get(k, v) for k, v in defaults.items()
            if k not in NOT_IN_ROW and method in FIELD_METHODS.get(k, (method,))}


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
    earlier = spec.history == "earlier"
    out = set()
    if m & {"mcl-s", "mcl-tm", "rbpf-hmm", "rbpf-periodic"}:
        out.add("mcl_s")  # the day's grid (and, with every session, the MCL-S map)
        if earlier:
            out.add("mcl_s_earlier")
    if m & {"mcl-gt", "experience-gt"}:
        out.add("gt")
    if "experience" in m:
        out.add("mapped")
    if "rbpf-hmm" in m:
        out.add("dynamic_earlier" if earlier else "dynamic")
        if spec.prior == "smoothed":
            out.add("smoothed")
    if "rbpf-periodic" in m:
        out.add("periodic_earlier")
    return out


def parse_days(text: str) -> tuple[int, int]:
    """``"3-7"`` or ``"4"`` -> the first and last day (1-based, inclusive)."""
    parts = str(text).replace(" ", "").split("-")
    try:
        lo, hi = (int(parts[0]), int(parts[-1])) if len(parts) in (1, 2) else (None, None)
    except ValueError:
        lo = hi = None
    if lo is None or not 1 <= lo <= hi:
        raise OptionError(f"--days must be a day D or a range D1-D2 with 1 <= D1 <= D2, got {text!r}")
    return lo, hi


def select_sessions(data_dir, days: str | None, sessions) -> tuple | None:
    """The sessions of the manifest of ``data_dir`` on the days ``days`` (``"3-7"``; None: every day) among
    ``sessions`` (names; on several days a name may leave out the day prefix: ``s03_0900`` selects
    ``dDD_s03_0900`` on each day), in the manifest's order; None when neither is given."""
    from dyngrid.experiments.prepare import read_day

    if days is None:
        return None if sessions is None else tuple(sessions)
    lo, hi = parse_days(days)
    _doc, day, _sha = read_day(data_dir)
    last = max(s.day for s in day)
    if hi > last:
        raise OptionError(f"--days {days}: {data_dir} holds days 1 to {last}")
    keep = [s for s in day if lo <= s.day <= hi]
    if sessions is not None:
        want = set(sessions)
        known = {s.name for s in day} | {s.name.split("_", 1)[-1] for s in day}
        bad = sorted(want - known)
        if bad:
            raise OptionError(f"no session {bad[0]!r} in {data_dir}")
        keep = [s for s in keep if s.name in want or s.name.split("_", 1)[-1] in want]
    if not keep:
        raise OptionError(f"no session of {data_dir} on days {days} matches --sessions")
    return tuple(s.name for s in keep)


def resolve_spec(name: str, overrides: dict | None = None) -> ExperimentSpec:
    """The paper's spec of ``name`` with the non-None ``overrides`` applied (validated; earlier names of
    fields read as the current ones)."""
    spec = default_spec(name)
    ov = canonical_names(overrides or {})
    for k in ("methods", "sessions"):
        if ov.get(k) is not None:
            ov[k] = tuple(ov[k])
    return spec.with_options(**ov)


def plan_experiment(name: str, data_dir, results_dir, overrides: dict | None = None, progress=None) -> Plan:
    """Resolve, check and prepare experiment ``name`` on the day ``data_dir``."""
    ov = dict(overrides or {})
    days = ov.pop("days", None)
    if days is not None:
        ov["sessions"] = select_sessions(data_dir, days, ov.get("sessions"))
    spec = resolve_spec(name, ov)
    for m in spec.methods:
        check_method(m)
    results_dir = Path(results_dir)
    d = results_dir / spec.name
    _check_config(d / "config.json", spec)
    need = needs(spec)
    sessions = spec.sessions if "experience-gt" not in spec.methods else None
    day = prepare_day(data_dir, results_dir, need=need, learn_method=spec.learn_method, sessions=sessions,
                      miss_range=float(spec.miss_range), progress=progress)
    tasks = make_tasks(spec, day)
    if not tasks:  # only with history "earlier": every selected session is the day's first
        raise OptionError(f"no runs: with history earlier a session needs an earlier one, and "
                          f"{', '.join(spec.sessions or day.session_names)} has none")
    return Plan(spec, day, tasks, d)


def _check_config(path: Path, spec: ExperimentSpec) -> None:
    if not path.exists():
        return
    try:
        old = recorded_spec(json.loads(path.read_text())["experiment"])
    except (ValueError, KeyError, TypeError, AttributeError):
        raise OptionError(f"{path} is unreadable; move the directory away or use another --out") from None
    new = spec.to_dict()
    # a field added to the spec after the results were written reads as its default there
    defaults = type(spec)(name=spec.name, methods=("mcl-s",)).to_dict()
    old = {k: old.get(k, v) for k, v in defaults.items()}
    modes = tuple(new["modes"]) if tuple(old["modes"]) == tuple(new["modes"]) else ()
    # RBPF-HMM's options by mode compare as the values they take in the experiment's modes
    for k, by_mode in BY_MODE.items():
        for d in (old, new):
            d[k] = tuple(by_mode[m] if d[k] is None else d[k] for m in modes) or d[k]
    diff = [k for k in new if k not in EXTENSIBLE and old[k] != new[k]]
    if diff:
        k = diff[0]
        raise OptionError(f"{path.parent} holds results made with {k}={old.get(k)!r}, not {new[k]!r}; "
                          "use another --out (rows of different settings must not mix)")


def write_config(plan: Plan, command=None) -> Path:
    """``<experiment>/config.json``: resolved spec, day (paths, manifest hash), dyngrid version, the command of
    this part and ``commands``, every command that wrote rows here (an experiment may run in parts)."""
    from dyngrid import __version__

    plan.dir.mkdir(parents=True, exist_ok=True)
    path = plan.dir / "config.json"
    now = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    try:
        old = json.loads(path.read_text())
        history = list(old.get("commands") or [])
        old_day = old.get("day") or {}
    except (OSError, ValueError, AttributeError):
        history, old_day = [], {}
    if command and (not history or history[-1].get("command") != list(command)):
        history.append({"command": list(command), "written": now})
    day = plan.day.to_dict()
    if isinstance(old_day, dict) and old_day.get("manifest_sha256") == day["manifest_sha256"]:
        # the same day: keep the record of maps an earlier part prepared that this part did not need
        for k, v in old_day.items():
            if isinstance(v, dict) and isinstance(day.get(k, {}), dict):
                day[k] = {**v, **day.get(k, {})}
    doc = {"experiment": plan.spec.to_dict(), "day": day, "dyngrid_version": __version__,
           "command": list(command) if command else None, "commands": history,
           "written": now, "tasks": len(plan.tasks),
           "seed_rule": "sha256(f'{base_seed}/{session}/{run}')[:8] little-endian & (2**63-1); "
                        "start stream default_rng([seed, 0]), filter stream default_rng([seed, 1])"}
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    os.replace(tmp, path)
    return path


def check_sources(results_dir, sources) -> list[Path]:
    """The results directories ``sources`` to copy rows from, checked: each exists and its ``cache`` is the
    prepared cache of ``results_dir`` (the same directory once resolved, e.g. a symbolic link to it)."""
    root = Path(results_dir)
    out = []
    for src in map(Path, sources):
        if not src.is_dir():
            raise OptionError(f"{src}: no such results directory to reuse rows from")
        if (src / "cache").resolve() != (root / "cache").resolve():
            raise OptionError(f"{src}: its cache is not the one of {root} (rows depend on the prepared maps and "
                              f"grids); link it: ln -s {os.path.abspath(root / 'cache')} {src / 'cache'}")
        out.append(src)
    return out


def reuse_rows(plan: Plan, sources=()) -> int:
    """Copy into ``plan``'s ``runs.csv`` the rows its tasks would recompute and another experiment already has:
    one of the same results directory, or of a results directory in ``sources`` that shares this one's
    prepared cache (``<dir>/cache`` resolving to the same directory; the rows depend on its maps and grids).
    A row is copied when its day (manifest hash) is this one's and every spec field that decides a row *of its
    method* is equal (:func:`row_settings`: RBPF-HMM's options do not enter an MCL row).  A row depends only on
    its task (the tests check this across backends and directories), so the copy is what the run would give;
    its ``experiment`` is set to this one and its ``host`` (a timing column) to ``reused:<path>``, the
    experiment directory it came from relative to this results directory.  Rows that are copies themselves
    are not copied again.  Returns the number of rows copied."""
    from dyngrid.experiments.execute import RowLog, read_rows, row_key

    root = plan.dir.parent
    mine = plan.spec.to_dict()
    log = RowLog(plan.csv)
    wanted = {t.key for t in plan.tasks} - log.done
    dirs = [d for d in sorted(root.iterdir()) if d != plan.dir] if root.is_dir() else []
    for src in check_sources(root, sources):
        dirs += [d for d in sorted(src.iterdir()) if d.resolve() != plan.dir.resolve()]
    n = 0
    for other in dirs:
        if not wanted or not (other / "runs.csv").exists():
            continue
        try:
            cfg = json.loads((other / "config.json").read_text())
        except (OSError, ValueError):
            continue
        if cfg.get("day", {}).get("manifest_sha256") != plan.day.manifest_sha256:
            continue
        theirs = cfg.get("experiment", {})
        same = {(m, mode): row_settings(theirs, m, mode) == row_settings(mine, m, mode)
                for m in plan.spec.methods for mode in plan.spec.modes}
        label = os.path.relpath(other, root)
        for row in read_rows(other / "runs.csv"):
            k = row_key(row)
            copy = not str(row.get("host") or "").startswith("reused:")
            if k in wanted and same.get((row["method"], row["mode"])) and copy:
                row = dict(row, experiment=plan.spec.name, host=f"reused:{label}")
                log.append(row)
                wanted.discard(k)
                n += 1
    return n


def run_experiment(plan: Plan, *, workers=None, scheduler=None, client=None, progress=True, command=None,
                   reuse: bool = True, reuse_from=()) -> dict:
    """Write the configuration (unless every task is done already), copy rows other experiments already
    computed (``reuse``; also from the results directories ``reuse_from``, see :func:`reuse_rows`), then run
    the unfinished tasks of ``plan`` (see :func:`execute`); the summary gains ``reused``."""
    from dyngrid.experiments.execute import RowLog, execute

    # a part with nothing left to do writes no rows: its command line does not enter the record
    if {t.key for t in plan.tasks} - RowLog(plan.csv).done or not (plan.dir / "config.json").exists():
        write_config(plan, command)
    reused = reuse_rows(plan, reuse_from) if reuse else 0
    summary = execute(plan.tasks, plan.csv, workers=workers, scheduler=scheduler, client=client,
                      progress=progress, desc=plan.spec.name)
    summary["reused"] = reused
    summary["skipped"] -= reused
    return summary


def run_experiments(which: str, data_dir, results_dir, overrides: dict | None = None, *, workers=None,
                    scheduler=None, progress=True, command=None, reuse: bool = True, reuse_from=(),
                    report: bool = True, say=print) -> None:
    """What ``dyngrid experiment WHICH`` does: plan every experiment of ``which`` (one of
    :data:`~dyngrid.experiments.protocol.EXPERIMENTS`, ``"all"``, ``"slam"`` or ``"report"``; all of them
    checked before any run starts), run them (:func:`run_experiment`; ``"all"`` and ``"slam"`` also the SLAM
    comparison, :func:`dyngrid.experiments.slam.run_slam_comparison`, with ``overrides``' ``slam_methods``,
    ``slam_particles`` and ``base_seed``), and rewrite the report (:func:`dyngrid.experiments.report.write_report`)
    unless ``report`` is False (``"report"``: only that).  ``say`` gets one line per experiment done."""
    from dyngrid.experiments.protocol import EXPERIMENTS

    ov = dict(overrides or {})
    slam = {k: ov.pop(k, None) for k in ("slam_methods", "slam_particles")}
    out = Path(results_dir)
    if which == "report":
        if not out.is_dir():
            raise OptionError(f"{out}: no such results directory")
        say(f"{_write_reports(out)}")
        return
    if which == "slam":
        _slam(data_dir, out, slam["slam_methods"], slam["slam_particles"], ov.get("base_seed"), say)
        return
    names = EXPERIMENTS if which == "all" else (which,)
    plans = [plan_experiment(n, data_dir, out, ov, progress=say) for n in names]
    sources = check_sources(out, reuse_from) if reuse else []
    for plan in plans:
        summary = run_experiment(plan, workers=workers, scheduler=scheduler, progress=progress, command=command,
                                 reuse=reuse, reuse_from=sources)
        reused = f", {summary['reused']} copied from other experiments" if summary["reused"] else ""
        say(f"{plan.spec.name}: {summary['done']} runs done now, {summary['skipped']} were finished before"
            f"{reused}, {summary['total']} in all -> {plan.csv}")
    if which == "all":  # the methods and particles of the localization experiments are not SLAM's
        _slam(data_dir, out, None, None, ov.get("base_seed"), say)
    if report:
        say(f"{_write_reports(out)}")


def _write_reports(out: Path) -> Path:
    """The lifelong report (:func:`dyngrid.experiments.lifelong.write_lifelong_report`, when there is one to
    write), then the paper's (:func:`dyngrid.experiments.report.write_report`, which links it); report.md."""
    from dyngrid.experiments.lifelong import write_lifelong_report
    from dyngrid.experiments.report import write_report

    write_lifelong_report(out)
    return write_report(out)


def _slam(data_dir, out, methods, particles, seed, say) -> None:
    from dyngrid.experiments.slam import METHODS, run_slam_comparison

    summary = run_slam_comparison(data_dir, out, methods=methods or METHODS, particles=particles or 30,
                                  seed=seed if seed is not None else 0, progress=say)
    for m, info in summary["methods"].items():
        say(f"slam {m}: ATE rmse {info['ate']['rmse']:.3f} m, relations {info['relations']['trans_mean']:.3f} m")


__all__ = ["Plan", "run_experiments", "Task", "needs", "parse_days", "select_sessions", "resolve_spec",
           "plan_experiment", "FIELD_METHODS", "check_sources", "reuse_rows", "row_settings", "run_experiment",
           "write_config"]
