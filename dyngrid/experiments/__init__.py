"""The experiments of Tipaldi, Meyer-Delius & Burgard (IJRR 2013), Sec. 6, as a resumable harness.

* :mod:`dyngrid.experiments.protocol` — the protocol as frozen data (:class:`ExperimentSpec`), seeds per run.
* :mod:`dyngrid.experiments.prepare` — maps and dynamic grids of a day, built once and cached.
* :mod:`dyngrid.experiments.runs` — :func:`run_one`: one run of one method, a flat result row.
* :mod:`dyngrid.experiments.execute` — process pool or Dask, rows appended as they finish, resume.
* :mod:`dyngrid.experiments.report` — Tables 1 and 2, Figs. 7, 9, 12, 13 and the memory table.
* :mod:`dyngrid.experiments.paper` — the paper's published numbers, for side-by-side tables.

The command line is ``dyngrid experiment`` (:mod:`dyngrid.cli.cmd_experiment`).
"""
