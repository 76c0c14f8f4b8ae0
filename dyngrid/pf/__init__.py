"""Particle filters: resampling, pose statistics, MCL and its baselines."""
