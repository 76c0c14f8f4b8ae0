"""In-memory laser logs: every scan of a log as arrays, one row per scan.

This is what readers produce and what the localizers, the mapper, the HMM learner, the simulator and SLAM
consume.  Angles follow the robot convention: beam ``i`` points at ``angle_min + i·angle_increment`` [rad] in
the laser frame, the laser frame sits at ``laser_offset`` in the robot frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dyngrid.geometry import oplus


@dataclass(frozen=True)
class LaserConfig:
    """Geometry of a planar laser.

    Parameters
    ----------
    num_beams : int
    angle_min : float
        Bearing of beam 0 in the laser frame [rad] (−π/2 for CARMEN's 180° FLASER).
    angle_increment : float
        Angle between beams [rad].
    max_range : float
        Readings ``>= max_range`` mean "no return" [m].
    offset : tuple
        Laser pose ``(x, y, theta)`` in the robot frame (CARMEN ``robot_frontlaser_offset`` is ``x``).
    """

    num_beams: int
    angle_min: float
    angle_increment: float
    max_range: float
    offset: tuple = (0.0, 0.0, 0.0)

    @property
    def angles(self) -> np.ndarray:
        """Bearings of all beams in the laser frame [rad], float64 ``(num_beams,)``."""
        return self.angle_min + self.angle_increment * np.arange(self.num_beams, dtype=np.float64)


@dataclass
class ScanLog:
    """All scans of a log.

    Attributes
    ----------
    timestamps : (N,) float64
        ``ipc_timestamp`` of each scan [s] (absolute, as written in the log).
    stamp_strings : list of str
        The ``ipc_timestamp`` field exactly as written (relation files match on these strings).
    logger_timestamps : (N,) float64
        ``logger_timestamp`` [s].
    ranges : (N, B) float64
        Ranges [m]; ``>= laser.max_range`` means no return.
    odom : (N, 3) float64
        Robot odometry pose at each scan (``odom_x odom_y odom_theta`` of FLASER).
    pose : (N, 3) float64
        The ``x y theta`` fields of the laser message as the *robot* pose (for corrected logs the SLAM
        pose).  Where the log stores the laser pose there (fr079) the reader removes the laser offset.
    true_pose : (N, 3) float64 or None
        Ground truth from TRUEPOS lines, matched to each scan (NaN rows where none is near).
    laser : LaserConfig
    params : dict
        PARAM name → value strings.
    source : str or None
        Path of the file read.
    lines : (N,) int64
        1-based line number of each scan in ``source`` (for error messages).
    skipped : int
        Lines skipped by a lenient read (0 for a strict read, which raises instead).
    """

    timestamps: np.ndarray
    ranges: np.ndarray
    odom: np.ndarray
    pose: np.ndarray
    laser: LaserConfig
    stamp_strings: list = field(default_factory=list)
    logger_timestamps: np.ndarray | None = None
    true_pose: np.ndarray | None = None
    params: dict = field(default_factory=dict)
    source: str | None = None
    lines: np.ndarray | None = None
    skipped: int = 0

    def __len__(self) -> int:
        return int(self.ranges.shape[0])

    @property
    def num_beams(self) -> int:
        return int(self.ranges.shape[1])

    def laser_poses(self, which: str = "pose") -> np.ndarray:
        """World poses of the laser, ``(N, 3)``, from ``pose``, ``odom`` or ``true_pose`` ⊕ offset."""
        base = {"pose": self.pose, "odom": self.odom, "true_pose": self.true_pose}[which]
        if base is None:
            raise ValueError(f"this log has no {which}")
        return oplus(base, np.asarray(self.laser.offset, dtype=float)[None, :])

    def subset(self, index) -> "ScanLog":
        """A new ScanLog with the scans selected by ``index`` (slice, mask or integer array)."""
        idx = np.arange(len(self))[index]

        def pick(a):
            return None if a is None else np.asarray(a)[idx]

        return ScanLog(
            timestamps=self.timestamps[idx], ranges=self.ranges[idx], odom=self.odom[idx],
            pose=self.pose[idx], laser=self.laser,
            stamp_strings=[self.stamp_strings[i] for i in idx] if self.stamp_strings else [],
            logger_timestamps=pick(self.logger_timestamps), true_pose=pick(self.true_pose),
            params=dict(self.params), source=self.source, lines=pick(self.lines))
