"""The defaults of ``dyngrid localize`` for real robots' logs, in one place (the CLI and benchmarks read them).

The library's config classes keep the textbook and the paper's values (Table 8.2 MCL, the paper's initial
covariance), which the paper's experiments use.  A robot's own log needs more than the textbook:

``beams = 60``
    Evenly spread beams per scan (Nav2's ``max_beams``): a 1440-beam scanner costs as much as a 180-beam one.
``ess_target = 0.6`` (0 on a log that moves more than 0.3 m between scans: :func:`ess_target_for`)
    Adaptive tempering of the scan likelihood (:class:`~dyngrid.pf.mcl.MCLConfig`): one scan removes at most
    40 % of the effective particle set, so a few scans that fit a wrong place best (a person beside the
    robot in a doorway, a door that moved) cannot take the set off the robot.
``outlier_fraction = 0.2``, ``outlier_scale = 10``
    Contaminated-Gaussian odometry noise (:class:`~dyngrid.motion.odometry.OdometryMotionConfig`): a fifth
    of the particles try a step with ten times the noise each update, so a wheel slip, or odometry that reads
    reversing as driving forward, is among the proposals.
``direction_check = True``
    Each step's direction of travel checked against the two scans (:mod:`dyngrid.pf.odomcheck`): odometry
    that reads reversing as driving forward moves the particles backwards where the scans say so.
``estimate = "cluster"``
    The pose of the heaviest particle cluster, as AMCL reports it.
``unknown_occupied = True``
    Rays of the beam model stop at unknown cells, as AMCL's ``map_calc_range`` does: a map written as a
    trinary PGM has unknown cells in the gaps of thin walls, and a ray through them expects a range the robot
    never sees.
``init_cov = (0.25, 0.25, (π/12)²)``
    Nav2's initial covariance [m², m², rad²].
``alphas = (0.2, 0.2, 0.2, 0.2)``, ``update_min_d = update_min_a = 0.1``, 500 particles (10,000 for global
localization), the Blake–Zisserman beam model with σ = 0.2 m, d_c = 1 m, max-range readings skipped.

``docs/real-logs.md`` gives the measured effect of each choice and the benchmark command.
"""

from __future__ import annotations

import math

import numpy as np

PARTICLES = 500
PARTICLES_GLOBAL = 10000
BEAMS = 60
ALPHAS = (0.2, 0.2, 0.2, 0.2)
OUTLIER_FRACTION = 0.2
OUTLIER_SCALE = 10.0
ESS_TARGET = 0.6
ESTIMATE = "cluster"
DIRECTION_CHECK = True
INIT_COV = (0.25, 0.25, (math.pi / 12.0) ** 2)
UPDATE_MIN_D = 0.1
UPDATE_MIN_A = 0.1
RESAMPLE_RATIO = 0.5
#: median odometry step between scans [m] above which the default turns tempering off
SPARSE_STEP_M = 0.3
MAX_RANGE_POLICY = "skip"
UNKNOWN_OCCUPIED = True


def median_step(odom) -> float:
    """Median odometry translation between consecutive scans [m] (0 for fewer than 3 scans)."""
    odom = np.asarray(odom, dtype=np.float64)
    if odom.shape[0] < 3:
        return 0.0
    return float(np.median(np.hypot(*np.diff(odom[:, :2], axis=0).T)))


def ess_target_for(odom) -> float:
    """The default tempering target for a log: ``ESS_TARGET`` when the robot moves at most ``SPARSE_STEP_M``
    between scans (the median), else 0.  Dense scans of one place repeat much of the same evidence, and
    tempering keeps a few wrong-fitting ones from taking the particle set away; on a sparse log each update adds
    more motion noise than a tempered scan can take out, and every scan's full weight is needed."""
    return ESS_TARGET if median_step(odom) <= SPARSE_STEP_M else 0.0


def default_motion():
    """:class:`~dyngrid.motion.odometry.OdometryMotionConfig` with the defaults above."""
    from dyngrid.motion.odometry import OdometryMotionConfig

    return OdometryMotionConfig(*ALPHAS, outlier_fraction=OUTLIER_FRACTION, outlier_scale=OUTLIER_SCALE)


def default_config(particles: int | None = None, mode: str = "tracking", kld=None, odom=None):
    """:class:`~dyngrid.pf.mcl.MCLConfig` with the defaults above (``particles`` None: by ``mode``; ``odom``, the
    log's odometry, sets the tempering target by :func:`ess_target_for`, else ``ESS_TARGET``)."""
    from dyngrid.pf.mcl import MCLConfig
    from dyngrid.pf.odomcheck import DirectionCheckConfig

    if particles is None:
        particles = PARTICLES_GLOBAL if mode == "global" else PARTICLES
    return MCLConfig(particles=int(particles), resample_ratio=RESAMPLE_RATIO, update_min_d=UPDATE_MIN_D,
                     update_min_a=UPDATE_MIN_A, init_cov=INIT_COV,
                     ess_target=ESS_TARGET if odom is None else ess_target_for(odom), estimate=ESTIMATE,
                     kld=kld, direction_check=DirectionCheckConfig() if DIRECTION_CHECK else None)


SENSORS = ("bz", "likelihood-field")


def default_mcl(gridmap, laser, rng: np.random.Generator, *, particles: int | None = None,
                mode: str = "tracking", beams: int | None = BEAMS, sensor: str = "bz", odom=None):
    """``(MCL, beam_index)``: the filter ``dyngrid localize`` builds with no option but ``--map``.

    ``sensor``: the Blake–Zisserman beam model (``"bz"``, the default) or the likelihood field of
    *Probabilistic Robotics* Table 6.3 with Nav2's defaults (``"likelihood-field"``, Nav2's default model).
    ``odom``: the log's odometry, for the tempering target (:func:`ess_target_for`), as ``dyngrid localize``.
    """
    from dyngrid.errors import OptionError
    from dyngrid.methods import make_localizer
    from dyngrid.options import method_options
    from dyngrid.sensors.beam import subsample_beams

    if sensor not in SENSORS:
        raise OptionError(f"unknown sensor {sensor!r}; valid: {', '.join(SENSORS)}")
    idx = subsample_beams(laser.num_beams, beams)
    opts = method_options("mcl", {"sensor": sensor, "max_range_policy": MAX_RANGE_POLICY,
                                  "unknown_occupied": UNKNOWN_OCCUPIED})
    loc = make_localizer("mcl", gridmap, laser, angles=laser.angles[idx],
                         config=default_config(particles, mode, odom=odom), motion=default_motion(), rng=rng,
                         options=opts)
    return loc, idx
