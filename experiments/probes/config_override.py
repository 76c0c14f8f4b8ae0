"""Probe: the tracking experiment's RBPF-HMM runs of some sessions with :class:`dyngrid.rbpf.filter.RBPFConfig`
fields the experiment's options do not reach (``max_misses``, ``miss_margin``, ...), to see which runs change
(``prior_clip``, probed here first, is now the experiment's ``--rbpf-prior-clip``).

The runs are the experiment's own (seeds, start scans, 500 particles, 100 updates, the same ``--rbpf-*``
options as ``dyngrid experiment tracking``); the probe plans in a scratch directory linked to RESULTS/cache,
patches ``RBPFConfig`` in its worker processes, writes nothing into the results directory and prints one line
per run (``ROW session run error_m error_rad``), then the failing runs as JSON.  With no ``--cfg`` it gives the
committed rows of the same options to the last digit.

Usage::

    python experiments/probes/config_override.py --data DAY --results experiments/results --session s01_0700
        [--runs 50] [--only 17,20] [--cfg '{"prior_clip": 0.25}'] [--workers 2]
        [--rbpf-prior smoothed --rbpf-dynamic changed --rbpf-weight objects --rbpf-static place]
        [--max-range compare|skip]

On the simulated day (seed 0) with the place variant's options (``experiments/README.md``), 50 runs at 7 am,
whose committed rows fail in runs 17, 20, 26, 32, 43, 44, 48 and 49 (3.6 min each here, two workers):

===================================  ===========================================
``--cfg``                             failing runs
===================================  ===========================================
``{"prior_clip": 0.1}``              0, 17, 20, 32, 43, 44, 48, 49 (8)
``{"prior_clip": 0.25}``             17, 20, 32, 43, 44, 48, 49 (7)
``{"prior_clip": 0.4}``              0, 17, 20, 32, 43, 44, 48, 49 (8)
===================================  ===========================================

``prior_clip`` bounds the start belief of every dynamic cell to ``[c, 1 − c]`` (0.02 by default): however
unsure the start is made of the cars it holds, the same runs are lost at the first update.
"""

from __future__ import annotations

import argparse
import json

from _plan import add_day_options, add_rbpf_options, add_run_options, run_patched


def _patch(overrides: dict) -> None:
    """Make every ``RBPFConfig`` built in this process take ``overrides``."""
    import dataclasses

    import dyngrid.rbpf.filter as F

    if getattr(F.RBPFConfig.__init__, "_probe_overrides", None) is not None:  # a forked worker: done
        return
    names = {f.name for f in dataclasses.fields(F.RBPFConfig)}
    bad = sorted(set(overrides) - names)
    if bad:
        raise SystemExit(f"config_override: --cfg: not an RBPFConfig field: {', '.join(bad)}")
    init = F.RBPFConfig.__init__

    def patched(self, *args, **kw):
        kw.update(overrides)
        init(self, *args, **kw)

    patched._probe_overrides = overrides
    F.RBPFConfig.__init__ = patched


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_day_options(ap, "one session, or several separated by commas")
    add_run_options(ap)
    ap.add_argument("--cfg", default="{}", help="RBPFConfig fields as JSON")
    add_rbpf_options(ap)
    a = ap.parse_args(argv)
    try:
        overrides = json.loads(a.cfg)
    except json.JSONDecodeError as e:
        raise SystemExit(f"config_override: --cfg: not JSON: {e}")
    if not isinstance(overrides, dict):
        raise SystemExit("config_override: --cfg: must be a JSON object")
    _patch(overrides)  # fails here on an unknown field, before any run

    def row(session, run, ok, em, er):
        print("ROW", session, run, repr(em), repr(er), flush=True)

    fails, n = run_patched(a, _patch, overrides, row)
    print(json.dumps({"cfg": overrides, "fails": fails, "n_fail": sum(len(v) for v in fails.values()), "n": n}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
