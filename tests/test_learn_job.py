"""``dyngrid.hmm.learn_job.learn_logs``: the library function behind ``dyngrid learn``, called directly.

On the simulated day of :mod:`test_hmm_grid` (six hourly sessions in a 7 m x 5 m room, a box whose left face
is present in sessions 2-4): the job writes the same .npz as the command, byte for byte in every array, and
its summary counts what was planted (6 sessions of 40 scans, 70 x 50 cells).
"""

from __future__ import annotations

import numpy as np
import pytest

from dyngrid.errors import OptionError
from dyngrid.hmm.dynamic_grid import load_dynamic
from dyngrid.hmm.learn import LearnOptions
from dyngrid.hmm.learn_job import LearnJob, expand_logs, learn_logs
from test_hmm_grid import room_map, write_day


def _same_npz(a, b):
    with np.load(a, allow_pickle=False) as za, np.load(b, allow_pickle=False) as zb:
        assert sorted(za.files) == sorted(zb.files)
        for k in za.files:
            x, y = za[k], zb[k]
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind in "fc"), k


@pytest.mark.parametrize("method,model", [("em", "hmm"), ("count", "periodic")])
def test_learn_logs_writes_what_the_command_writes(tmp_path, capsys, method, model):
    from dyngrid.cli.main import main

    paths = write_day(tmp_path)
    mp = room_map(tmp_path)
    cli_out, lib_out = tmp_path / "cli.npz", tmp_path / "lib.npz"
    assert main(["learn", *map(str, paths), "--map", str(mp), "--out", str(cli_out), "--method", method,
                 "--model", model]) == 0
    printed = capsys.readouterr().out
    periodic = None
    if model == "periodic":
        from dyngrid.hmm.periodic import PeriodicOptions

        periodic = PeriodicOptions(components=3, min_cycles=1.0, h_o=0.9, h_f=0.1)
    job = LearnJob(logs=tuple(str(p) for p in paths), map=str(mp), out=str(lib_out),
                   options=LearnOptions(method=method), periodic=periodic)
    s = learn_logs(job)
    _same_npz(cli_out, lib_out)
    assert (s["sessions"], s["scans"], s["cells"], s["model"]) == (6, 240, 70 * 50, model)
    assert 0 < s["dynamic"] <= s["observed"] <= s["cells"]
    # the command prints the summary of the same run
    assert f"{s['sessions']} sessions, {s['scans']} scans, {s['records']} records, " \
           f"{s['observed']} of {s['cells']} cells observed, {s['dynamic']} dynamic" in printed
    if method == "em":
        assert 1 <= s["iterations_median"] <= s["iterations_max"] <= LearnOptions().max_iter
    else:
        assert "iterations_median" not in s
    assert s["fit_s"] > 0 if model == "periodic" else s["fit_s"] == 0.0
    if model == "periodic":
        assert len(s["components_used"]) == 4 and sum(s["components_used"]) == s["observed"]
    # the box face (x = 3.52 -> ix 40, iy 21..28) is dynamic, the floor is not
    dg = load_dynamic(lib_out)
    assert dg.dynamic_mask()[21:29, 40].all() and not dg.dynamic_mask()[20, 20]


def test_learn_logs_exclusion_and_topics(tmp_path):
    paths = write_day(tmp_path)
    mp = room_map(tmp_path)
    out = tmp_path / "dyn.npz"
    seen = []

    def topics_for(keep):
        seen.append(list(keep))
        return None

    job = LearnJob(logs=tuple(str(p) for p in paths), map=str(mp), out=str(out),
                   options=LearnOptions(method="count"), exclude=("s02.log", str(paths[3]), "s04"))
    s = learn_logs(job, topics_for=topics_for)
    # the three sessions with the box are left out: the face is free, and only the kept logs are read
    assert seen == [[paths[0], paths[1], paths[5]]] and s["sessions"] == 3 and s["scans"] == 120
    assert np.all(load_dynamic(out).stationary[21:29, 40] < 0.1)
    with pytest.raises(OptionError, match="--exclude nope matches none of the logs"):
        learn_logs(LearnJob(logs=tuple(map(str, paths)), map=str(mp), out=str(out),
                            options=LearnOptions(method="count"), exclude=("nope",)))
    with pytest.raises(OptionError, match="every log was excluded"):
        learn_logs(LearnJob(logs=(str(paths[0]),), map=str(mp), out=str(out),
                            options=LearnOptions(method="count"), exclude=("s00",)))


def test_expand_logs_reads_the_manifest(tmp_path):
    import json

    paths = write_day(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({"resolution": 0.1,
                                                        "sessions": [{"log": p.name} for p in paths[::-1]]}))
    assert expand_logs([tmp_path]) == paths[::-1]
    assert expand_logs(expand_logs([tmp_path])) == paths[::-1]  # expanding twice changes nothing
