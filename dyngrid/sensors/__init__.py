"""Laser sensor models: beam model with the Blake–Zisserman robust function, beam mixture, likelihood field.

* :mod:`dyngrid.sensors.robust` — the Blake–Zisserman function ``log(exp(−d²/σ²) + exp(−d_c²/σ²))``.
* :mod:`dyngrid.sensors.beam` — :class:`~dyngrid.sensors.beam.BeamModel` (``robust="bz"`` or the
  Probabilistic Robotics §6.3 mixture), fused ray casting + log-likelihood, beam subsampling.
* :mod:`dyngrid.sensors.likelihood_field` — :class:`~dyngrid.sensors.likelihood_field.LikelihoodFieldModel`
  (Probabilistic Robotics Table 6.3).

All expose ``log_likelihood(laser_poses (N, 3), ranges (B,), angles (B,), beam_mask=None) -> (N,)``.
Importing this package loads no numba kernel; the submodules do.
"""
