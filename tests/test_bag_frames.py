"""Bags as they come: without --base-frame the robot frame is found among the usual names (base_link,
base_footprint) that the odom frame's /tf transforms reach, said in one info line; --odom-frame names another
odometry frame; two LaserScan topics without --scan-topic is an error naming both."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from dyngrid.cli.bagopts import add_bag_arguments, bag_topics
from dyngrid.errors import InputError
from dyngrid.io.rosbag import BagTopics, read_rosbag

from test_rosbag import Bag, motion


def _bag(path, odom_links, laser_parent="base_footprint", scans=("/scan",)):
    """Odometry only on /tf (``odom_links``: (parent, child) pairs moved along the planted path), a static
    ``laser_parent → laser`` mount at (0.2, -0.1, 0.5), 30 scans."""
    b = Bag(path, 1)
    b.tf("/tf_static", 100.0, [(laser_parent, "laser", 0.2, -0.1, 0.5)])
    for i in range(60):
        t = 100.0 + 0.05 * i
        x, y, th = motion(t)
        b.tf("/tf", t, [(parent, child, x, y, th) for parent, child in odom_links])
        if i % 2 == 1:
            for topic in scans:
                b.scan(topic, t, np.full(50, 3.0))
    b.close()
    return path


@pytest.mark.parametrize("base", ["base_footprint", "base_link"])
def test_the_usual_base_frame_is_found_and_said(tmp_path, capsys, base):
    p = _bag(tmp_path / "r.bag", [("odom", base)], laser_parent=base)
    log = read_rosbag(p)
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"dyngrid: info: {p}: base frame {base} (the odom → {base} transforms of /tf; --base-frame "
                   "chooses another)"]
    assert log.params["rosbag_base_frame"] == base and log.params["rosbag_odometry"] == f"/tf odom → {base}"
    np.testing.assert_allclose(log.laser.offset, (0.2, -0.1, 0.5), atol=1e-6)
    np.testing.assert_allclose(log.odom, motion(log.timestamps), atol=1e-6)
    # a given --base-frame is taken as it is, without a word
    read_rosbag(p, BagTopics(base_frame=base))
    assert capsys.readouterr().err == ""


def test_both_usual_frames_or_an_unusual_one_need_base_frame(tmp_path):
    p = _bag(tmp_path / "two.bag", [("odom", "base_footprint"), ("odom", "base_link")])
    with pytest.raises(InputError, match="/tf has odom → base_link and base_footprint; choose the robot frame "
                                         "with --base-frame"):
        read_rosbag(p)
    assert read_rosbag(p, BagTopics(base_frame="base_footprint")).params["rosbag_base_frame"] == "base_footprint"
    q = _bag(tmp_path / "odd.bag", [("odom", "chassis")], laser_parent="chassis")
    with pytest.raises(InputError, match=r"no odom → base_link transform in /tf \(it has odom → chassis; "
                                         r"choose with --base-frame\)"):
        read_rosbag(q)
    assert read_rosbag(q, BagTopics(base_frame="chassis")).params["rosbag_base_frame"] == "chassis"


def test_odom_frame_option_names_the_odometry_frame(tmp_path, capsys):
    p = _bag(tmp_path / "r.bag", [("odom_combined", "base_footprint")])
    with pytest.raises(InputError, match="no odom → base_link transform"):
        read_rosbag(p)
    parser = argparse.ArgumentParser()
    parser.add_argument("log")
    add_bag_arguments(parser)
    topics = bag_topics(parser.parse_args([str(p), "--odom-frame", "odom_combined"]))
    assert topics.odom_frame == "odom_combined" and topics.base_frame is None
    log = read_rosbag(p, topics)
    assert log.params["rosbag_odometry"] == "/tf odom_combined → base_footprint"
    assert "base frame base_footprint" in capsys.readouterr().err
    assert bag_topics(parser.parse_args([str(p), "--odom-frame", "/odom_combined"])).odom_frame == "odom_combined"
    assert bag_topics(parser.parse_args([str(p), "--scan-topic", "/scan"])).odom_frame == "odom"


def test_two_scan_topics_need_scan_topic(tmp_path):
    p = _bag(tmp_path / "r.bag", [("odom", "base_footprint")], scans=("/front/scan", "/rear/scan"))
    with pytest.raises(InputError, match=r"several sensor_msgs/LaserScan topics \(/front/scan, /rear/scan\); "
                                         "choose one with --scan-topic"):
        read_rosbag(p)
    assert read_rosbag(p, BagTopics(scan="/rear/scan")).params["rosbag_scan_topic"] == "/rear/scan"
    assert math.isclose(read_rosbag(p, BagTopics(scan="/front/scan")).laser.max_range, 20.0)
