"""The MCL methods' factories for the method registry (:mod:`dyngrid.methods`).

Methods of Tipaldi et al. 2013, Sec. 6 (docs/algorithms.md §6), all MCL with the same odometry motion
model, resampling and Blake–Zisserman beam model:

``mcl``
    MCL with the BZ beam model on the given map.  MCL-S is this on the static map built from all sessions,
    MCL-GT this on the ground-truth map of the session.
``static-robust``
    The same filter on the map of the empty place, all beams through the BZ function (a separate name so
    that the experiments can tell the two apart).
``static-rejection``
    MCL on the empty-place map using only beams that hit static structure: Fox et al. (1999)'s distance
    filter made per scan (:class:`RejectionWeigher`).  With expected ranges ẑ of every particle, a beam is
    rejected — for all particles — when, under the current weighted particle set, the probability that it is
    *shorter than expected*, ``P(z < ẑ − δ) = Σ_i w_i [z < ẑ_i − δ]``, exceeds ``reject_prob`` (0.5): it ends
    in what the static map says is free space, i.e. on something not in the map.  The remaining beams are
    weighted with the BZ model.

A factory has the signature ``factory(gridmap, laser, *, angles, config, motion, rng, sensor, options)``
and returns an object with the :class:`~dyngrid.pf.mcl.MCL` interface.
"""

from __future__ import annotations

import numpy as np

from dyngrid.errors import OptionError

def default_sensor(gridmap, laser, options: dict | None = None):
    """The Blake–Zisserman beam model of :mod:`dyngrid.sensors.beam` on ``gridmap`` for ``laser``.

    ``options``: ``max_range`` [m] (default the laser's), ``threshold`` (occupied for ray casting when
    P(occ) > threshold, default 0.6 as in the paper), ``unknown_occupied`` (rays stop at unknown cells, as
    AMCL's ``map_calc_range``; default False) and any :class:`~dyngrid.sensors.beam.BeamModelConfig`
    field (``sigma_hit``, ``d_c``, ``max_range_policy``, ...).
    """
    from dyngrid.grid.raycast import RayCaster
    from dyngrid.sensors.beam import BeamModel, BeamModelConfig

    opts = dict(options or {})
    max_range = float(opts.pop("max_range", laser.max_range))
    threshold = float(opts.pop("threshold", 0.6))
    unknown_occupied = bool(opts.pop("unknown_occupied", False))
    caster = RayCaster(gridmap, threshold=threshold, max_range=max_range, unknown_occupied=unknown_occupied)
    return BeamModel(BeamModelConfig(**opts), caster)


class RejectionWeigher:
    """Per-scan beam rejection (Fox, Burgard & Thrun 1999's distance filter, applied per scan).

    Parameters
    ----------
    sensor : beam model
        Needs ``log_likelihood(laser_poses, ranges, angles, beam_mask)``; when it also has
        ``log_likelihood_from_expected(expected, ranges, beam_mask)`` (as
        :class:`~dyngrid.sensors.beam.BeamModel`) the expected ranges are cast only once.
    caster : RayCaster
        Expected ranges on the empty-place map (``sensor.raycaster`` when it has one).
    delta : float
        Margin δ [m]: a beam is "short" for a particle when ``z < ẑ − δ`` (default 3σ of the sensor, or
        0.5 m when it has no ``sigma``).
    reject_prob : float
        Reject a beam when ``P_short > reject_prob`` under the weighted particle set (0.5).
    """

    def __init__(self, sensor, caster, delta: float | None = None, reject_prob: float = 0.5):
        if not (0.0 <= reject_prob <= 1.0):
            raise OptionError(f"reject_prob must lie in [0, 1], got {reject_prob!r}")
        if delta is None:
            sigma = getattr(getattr(sensor, "config", None), "sigma_hit", getattr(sensor, "sigma", None))
            delta = 3.0 * float(sigma) if sigma is not None else 0.5
        if not (delta >= 0.0):
            raise OptionError(f"rejection margin delta must be >= 0 m, got {delta!r}")
        self.sensor = sensor
        self.caster = caster
        self.delta = float(delta)
        self.reject_prob = float(reject_prob)
        self.rejected_fraction: list[float] = []
        self.last_mask: np.ndarray | None = None

    def beam_mask(self, expected, ranges, weights) -> np.ndarray:
        """Boolean (B,): beams kept (``P_short ≤ reject_prob``); max-range readings are never "short"."""
        ranges = np.asarray(ranges, dtype=np.float64)
        short = ranges[None, :] < expected - self.delta
        p_short = np.asarray(weights, dtype=np.float64) @ short
        return p_short <= self.reject_prob

    def __call__(self, laser_poses, ranges, angles, weights):
        expected = self.caster.cast(laser_poses, angles)
        mask = self.beam_mask(expected, ranges, weights)
        self.last_mask = mask
        self.rejected_fraction.append(1.0 - float(mask.mean()))
        if hasattr(self.sensor, "log_likelihood_from_expected"):
            return self.sensor.log_likelihood_from_expected(expected, ranges, beam_mask=mask)
        return self.sensor.log_likelihood(laser_poses, ranges, angles, beam_mask=mask)


def mcl_factory(gridmap, laser, *, angles, config, motion, rng, sensor=None, options=None):
    from dyngrid.pf.mcl import MCL

    options = dict(options or {})
    sensor = sensor if sensor is not None else default_sensor(gridmap, laser, options.get("sensor"))
    return MCL(gridmap, sensor, angles, laser.offset, motion=motion, config=config, rng=rng)


def rejection_factory(gridmap, laser, *, angles, config, motion, rng, sensor=None, options=None):
    from dyngrid.pf.mcl import MCL

    options = dict(options or {})
    sensor = sensor if sensor is not None else default_sensor(gridmap, laser, options.get("sensor"))
    caster = getattr(sensor, "raycaster", None)
    if caster is None:
        from dyngrid.grid.raycast import RayCaster

        caster = RayCaster(gridmap, max_range=laser.max_range)
    weigher = RejectionWeigher(sensor, caster, delta=options.get("reject_delta"),
                               reject_prob=options.get("reject_prob", 0.5))
    return MCL(gridmap, weigher, angles, laser.offset, motion=motion, config=config, rng=rng)
