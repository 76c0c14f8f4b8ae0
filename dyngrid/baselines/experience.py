"""Experience maps (Churchill & Newman 2012, "Practice makes perfect? Managing and leveraging visual
experiences for lifelong navigation", ICRA), as compared in Tipaldi et al. (2013, Sec. 6.4).

The place is represented by a set of *experiences* — here one occupancy map per earlier session.  One
localizer (MCL, as in the paper) tracks the robot in every experience; the robot is *lost* when fewer than
``N`` localizers succeed, and the live run then becomes a new experience.  In the paper's protocol each
localizer starts from a Gaussian around the true pose, tracks 100 steps, and succeeds when its mean error
is within the thresholds (1 m / 0.5 rad, and 0.2 m / 0.1 rad); the failure rate over runs for a given N is
the "normalized odometry added to the map" of their Fig. 13.

:class:`ExperienceLocalizer` runs the localizers side by side and exposes the :class:`~dyngrid.pf.mcl.MCL`
interface the runner needs; its estimate is that of the localizer whose map explains the scans best (the
highest summed log marginal likelihood).  :meth:`ExperienceLocalizer.successes` judges every localizer
against a reference.
"""

from __future__ import annotations

import numpy as np

from dyngrid.errors import OptionError
from dyngrid.geometry import ominus, oplus
from dyngrid.pf.mcl import UpdateInfo


class ExperienceLocalizer:
    """One localizer per experience.

    Parameters
    ----------
    localizers : list
        Objects with the MCL interface (``init_gaussian``, ``init_uniform``, ``update``, ``mean``, ``cov``,
        ``particles``, ``odom_last``), one per experience, each with its own random generator.
    names : list of str, optional
        Experience names (e.g. session ids) for the reports.
    """

    def __init__(self, localizers: list, names: list[str] | None = None):
        if not localizers:
            raise OptionError("experience maps need at least one experience (earlier session)")
        self.localizers = list(localizers)
        self.names = list(names) if names is not None else [str(i) for i in range(len(localizers))]
        if len(self.names) != len(self.localizers):
            raise OptionError("one name per experience")
        self.score = np.zeros(len(self.localizers))
        self.history: list[list[np.ndarray]] = [[] for _ in self.localizers]
        self.updates = 0
        self.resamples = 0

    # -------------------------------------------------------------- the MCL interface
    def init_gaussian(self, mean, cov=None) -> None:
        for loc in self.localizers:
            loc.init_gaussian(mean, cov)
        self.score[:] = 0.0

    def init_uniform(self, free=None) -> None:
        for loc in self.localizers:
            loc.init_uniform()
        self.score[:] = 0.0

    def _best(self):
        return self.localizers[int(np.argmax(self.score))]

    @property
    def mean(self) -> np.ndarray:
        return self._best().mean

    @property
    def cov(self) -> np.ndarray:
        return self._best().cov

    @property
    def particles(self) -> np.ndarray:
        return self._best().particles

    @property
    def odom_last(self):
        return self._best().odom_last

    def update(self, odom, ranges, t: float | None = None) -> UpdateInfo:
        odom = np.asarray(odom, dtype=np.float64).reshape(3)
        infos = []
        for j, loc in enumerate(self.localizers):
            info = loc.update(odom, ranges)
            infos.append(info)
            if info.updated and np.isfinite(info.log_marginal):
                self.score[j] += info.log_marginal
            last = loc.odom_last
            self.history[j].append(oplus(loc.mean, ominus(last, odom)) if last is not None
                                   else np.full(3, np.nan))
        updated = any(i.updated for i in infos)
        if updated:
            self.updates += 1
            self.resamples += sum(i.resampled for i in infos)
        return UpdateInfo(updated, any(i.resampled for i in infos), float("nan"), float(np.max(self.score)))

    # -------------------------------------------------------------------- evaluation
    def trajectories(self) -> np.ndarray:
        """``(E, S, 3)`` estimate of every localizer at every scan fed so far."""
        return np.array([np.array(h) for h in self.history])

    def successes(self, reference, max_error_m: float = 1.0, max_error_rad: float = 0.5) -> np.ndarray:
        """Per experience: success when the mean error over the scans with a reference is within the
        thresholds (the paper's tracking test).  ``reference`` (S, 3) aligned with the scans fed."""
        from dyngrid.pf.stats import pose_error

        ref = np.asarray(reference, dtype=np.float64)
        traj = self.trajectories()
        if traj.shape[1] != ref.shape[0]:
            raise OptionError(f"reference has {ref.shape[0]} poses, {traj.shape[1]} scans were localized")
        have = np.all(np.isfinite(ref), axis=1)
        out = np.zeros(len(self.localizers), dtype=bool)
        for j in range(len(self.localizers)):
            ok = have & np.all(np.isfinite(traj[j]), axis=1)
            if not ok.any():
                continue
            d, a = pose_error(traj[j][ok], ref[ok])
            out[j] = bool(np.mean(d) < max_error_m and np.mean(np.abs(a)) < max_error_rad)
        return out

    @staticmethod
    def lost(successes: np.ndarray, n_required: int) -> bool:
        """The robot is lost when fewer than ``n_required`` localizers succeed."""
        if n_required < 1:
            raise OptionError(f"N must be >= 1, got {n_required}")
        return int(np.sum(successes)) < int(n_required)
