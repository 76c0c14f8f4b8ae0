"""One entry point for laser logs: CARMEN files and ROS bags, by their name."""

from __future__ import annotations

from pathlib import Path

from dyngrid.io.rosbag import BagTopics, is_rosbag
from dyngrid.io.scanlog import ScanLog


def read_log(path: str | Path, *, lenient: bool = False, max_range: float | None = None,
             topics: BagTopics | None = None) -> ScanLog:
    """A :class:`ScanLog` from a CARMEN log (``.log``/``.clf``, ``.gz``, ``.bz2``:
    :func:`dyngrid.io.carmen.read_scanlog`) or a ROS bag (``.bag``, a ROS 2 bag directory, ``.db3``,
    ``.mcap``: :func:`dyngrid.io.rosbag.read_rosbag`, with ``topics``).  ``lenient`` applies to CARMEN logs
    (a bag's messages are typed; there are no lines to skip)."""
    if is_rosbag(path):
        from dyngrid.io.rosbag import read_rosbag

        return read_rosbag(path, topics, max_range=max_range)
    from dyngrid.io.carmen import read_scanlog

    return read_scanlog(path, lenient=lenient, max_range=max_range)
