"""The scans benchmarks/bench_rbpf.py times (``--schedule``) and the day summary of bench_rbpf_day.py."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import bench_rbpf  # noqa: E402
import bench_rbpf_day  # noqa: E402

from dyngrid.experiments.runs import update_schedule  # noqa: E402


class _Log:
    """The fields of a scan log the schedule reads: odometry, true poses, the source, the length."""

    def __init__(self, odom, true_pose):
        self.odom, self.true_pose, self.source = odom, true_pose, "planted.log"

    def __len__(self):
        return self.odom.shape[0]


def _straight_log(n=400, step_m=0.04, have_from=50):
    """A robot driving straight at ``step_m`` per scan, with true poses from scan ``have_from`` on."""
    odom = np.zeros((n, 3))
    odom[:, 0] = np.arange(n) * step_m
    true = odom.copy()
    true[:have_from] = np.nan
    return _Log(odom, true)


def test_protocol_schedule_updates_as_the_protocol_from_a_drawn_start():
    log = _straight_log()
    for mode, timed_from in (("tracking", 10), ("global", 2)):
        scans, t0, start = bench_rbpf._schedule(log, "protocol", mode, 15, seed=3)
        assert t0 == timed_from and scans.size == timed_from + 15
        assert start >= 50 and np.all(np.isfinite(log.true_pose[start]))
        # every update after 0.1 m of travel (the protocol's update_min_d) from the start
        np.testing.assert_array_equal(scans, update_schedule(log.odom, start, len(log), 0.1, 0.1, limit=scans.size))
        assert np.all(np.diff(scans) == 3)  # 0.04 m a scan: the third scan has moved 0.12 m
        again, _, start2 = bench_rbpf._schedule(log, "protocol", mode, 15, seed=3)
        np.testing.assert_array_equal(scans, again)
        assert start2 == start


def test_protocol_schedule_refuses_a_session_without_room():
    log = _straight_log(n=60)  # 10 scans with a true pose: fewer than 25 updates fit anywhere
    with pytest.raises(SystemExit, match="planted.log: no start with 25 updates"):
        bench_rbpf._schedule(log, "protocol", "tracking", 15, seed=0)


def test_spaced_schedule_spreads_the_scans_over_the_session():
    scans, t0, start = bench_rbpf._schedule(_straight_log(n=360), "spaced", "global", 15, seed=0)
    assert t0 == 2 and start == 0
    np.testing.assert_array_equal(scans, np.arange(17) * 20)  # 360 // 18


def test_day_summary_is_the_median_and_range_over_sessions():
    rows = [{"mcl_update_ms_median": m, "rbpf_update_ms_median": r, "ratio_rbpf_over_mcl": r / m}
            for m, r in ((2.0, 4.0), (3.0, 9.0), (4.0, 6.0))]
    s = bench_rbpf_day._summary(rows)
    assert s["sessions"] == 3
    assert s["rbpf_update_ms"] == {"median": 6.0, "min": 4.0, "max": 9.0}
    assert s["ratio_rbpf_over_mcl"] == {"median": 2.0, "min": 1.5, "max": 3.0}
    assert s["mcl_update_ms"]["median"] == 3.0
