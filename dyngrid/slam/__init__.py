"""SLAM: correlative scan matching, graph SLAM with SCGP loop-closure verification, RBPF grid SLAM."""
