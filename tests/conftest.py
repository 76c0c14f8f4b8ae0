"""Shared fixtures: where the real robot logs live (``../shared/data`` beside the repository)."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
_CANDIDATES = [REPO.parent / "shared" / "data", Path("/work/shared/data")]


def shared_data_dir() -> Path | None:
    for c in _CANDIDATES:
        if (c / "intel-lab").is_dir():
            return c
    return None


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data``; tests that need it are skipped when it is absent."""
    d = shared_data_dir()
    if d is None:
        pytest.skip("../shared/data not present")
    return d


# Property tests draw the same examples on every run (reproducible CI); set HYPOTHESIS_PROFILE=explore to search
# with fresh random examples locally.
from hypothesis import settings as _hsettings  # noqa: E402

_hsettings.register_profile("repro", derandomize=True, print_blob=True)
_hsettings.register_profile("explore", derandomize=False, print_blob=True)
_hsettings.load_profile(__import__("os").environ.get("HYPOTHESIS_PROFILE", "repro"))
