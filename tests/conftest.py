"""Shared fixtures. Real data lives outside the repository, in ``../shared/data`` beside the
checkout (or where ``MAPBENCH_SHARED_DATA`` points); tests that need it skip when it is absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

# In CI the property tests draw the same examples every run, so a red CI always reproduces; run
# locally they explore new examples each time.
settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

_DEFAULT = Path(__file__).resolve().parents[2] / "shared" / "data"
SHARED_DATA = Path(os.environ.get("MAPBENCH_SHARED_DATA", _DEFAULT))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real maps and logs, or a skip naming where it was looked for."""
    if not (SHARED_DATA / "maps").is_dir():
        pytest.skip(f"real data folder not found at {SHARED_DATA} (set MAPBENCH_SHARED_DATA)")
    return SHARED_DATA


def real_map_yamls() -> list[Path]:
    """Every map YAML under the shared data folder (empty when the folder is absent)."""
    return sorted((SHARED_DATA / "maps").glob("*.yaml")) if SHARED_DATA.is_dir() else []
