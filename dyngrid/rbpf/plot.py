"""Pictures of RBPF-HMM's up-to-date map: what changed against the prior map."""

from __future__ import annotations

import numpy as np

NEW_COLOUR = (0.85, 0.1, 0.1, 1.0)
GONE_COLOUR = (0.1, 0.3, 0.9, 1.0)


def change_overlay(current, prior, threshold: float = 0.6) -> np.ndarray:
    """RGBA image (H, W, 4): red where ``current`` is occupied (P > threshold) and ``prior`` is not, blue where
    the prior's obstacle is gone, transparent elsewhere (unknown prior cells count as 0.5)."""
    p0 = np.nan_to_num(prior.prob, nan=0.5)
    over = np.zeros(current.shape + (4,))
    over[(current.prob > threshold) & (p0 <= threshold)] = NEW_COLOUR
    over[(current.prob <= threshold) & (p0 > threshold)] = GONE_COLOUR
    return over
