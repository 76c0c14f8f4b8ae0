"""Trajectory metrics: the relative-pose metric of Kümmerle et al. (2009) and ATE."""
