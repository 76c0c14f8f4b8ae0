"""Readers and writers: CARMEN logs, TUM trajectories, ROS map_server maps, relation files."""
