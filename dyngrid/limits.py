"""Size limits of what dyngrid reads and builds, in one place.

Every reader checks its input against these before it allocates, so a small file cannot ask for gigabytes
(a PGM header of 100000 x 100000, a ``.npz`` whose members inflate to 2 GiB each, a world at 10^6 Hz).  A value
over a limit is an :class:`~dyngrid.errors.InputError` (or :class:`~dyngrid.errors.OptionError` for an option)
that names the limit.  The limits are generous for the places dyngrid is made for (buildings and parking lots
at a few centimetres: the Intel lab at 0.05 m is 0.4 million cells) and keep any input under 10 MB below about
1 GB of memory.
"""

from __future__ import annotations

#: Cells of any grid (maps read or built, dynamic grids, simulated worlds): 2500 x 2500, a 125 m square at
#: 0.05 m.  On a map this size ``learn`` peaks near 0.9 GB, ``localize --method rbpf-hmm`` near 0.8 GB.
MAX_GRID_CELLS = 6_250_000
#: Pixels of a map image, checked from its header before it is decoded.
MAX_IMAGE_PIXELS = MAX_GRID_CELLS
#: Beams of one laser scan (CARMEN records, ROS LaserScan messages, simulated lasers).
MAX_BEAMS = 10_000
#: Scans of one simulated session (duration x rate_hz).
MAX_SCANS_PER_SESSION = 200_000
#: Laser readings of one simulated session (scans x beams): 160 MB of ranges.
MAX_READINGS_PER_SESSION = 20_000_000
#: Particles of a localizer or SLAM filter.
MAX_PARTICLES = 1_000_000
#: Bytes one array of a ``.npz`` file may inflate to.
MAX_ARRAY_BYTES = 8 * MAX_GRID_CELLS
#: Largest coordinate [m] of a map origin, a world point or a trajectory pose: |x|, |y| <= this.
MAX_COORDINATE_M = 1.0e6
#: Largest timestamp [s] of a trajectory or relation (the year 5138): a larger one is nanoseconds or garbage.
MAX_TIMESTAMP_S = 1.0e11
