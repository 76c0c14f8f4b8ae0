"""Shared fixtures: where the real robot logs live (``$DYNGRID_DATA``, else ``../shared/data`` beside the
repository)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
_CANDIDATES = [REPO.parent / "shared" / "data", Path("/work/shared/data")]


def shared_data_dir() -> Path | None:
    env = os.environ.get("DYNGRID_DATA")
    for c in ([Path(env)] if env else []) + _CANDIDATES:
        if (c / "intel-lab").is_dir():
            return c
    return None


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``$DYNGRID_DATA`` or ``../shared/data``; tests that need it are skipped when it is absent."""
    d = shared_data_dir()
    if d is None:
        pytest.skip("no data directory ($DYNGRID_DATA or ../shared/data with intel-lab/)")
    return d


# Property tests draw the same examples on every run (reproducible CI); set HYPOTHESIS_PROFILE=explore to search
# with fresh random examples locally.
from hypothesis import settings as _hsettings  # noqa: E402

_hsettings.register_profile("repro", derandomize=True, print_blob=True)
_hsettings.register_profile("explore", derandomize=False, print_blob=True)
_hsettings.load_profile(__import__("os").environ.get("HYPOTHESIS_PROFILE", "repro"))
