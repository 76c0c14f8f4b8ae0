"""dyngrid: lifelong 2D-laser localization in changing environments.

Dynamic occupancy grids (one two-state hidden Markov model per cell) and the RBPF-HMM localizer of
Tipaldi, Meyer-Delius & Burgard, "Lifelong localization in changing environments", IJRR 32(14), 2013,
with the MCL baselines, occupancy mapping, SLAM and the relative-pose benchmark metric.

Importing the package is cheap: numba kernels compile (or load from cache) only when first called.
"""

__version__ = "0.1.0"

from dyngrid.errors import DyngridError, InputError  # noqa: F401
