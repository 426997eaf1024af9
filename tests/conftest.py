"""Shared fixtures: the York dataset (skipped when absent) and small synthetic pairs."""

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
YORK = Path(os.environ.get("JDR_YORK", REPO.parent / "shared" / "york"))


@pytest.fixture(scope="session")
def york_root() -> Path:
    if not (YORK / "fov160to16mm512px.mat").is_file():
        pytest.skip(f"York dataset not found at {YORK} (set JDR_YORK to its folder)")
    return YORK


@pytest.fixture(scope="session")
def smooth_pair():
    from jdr.synthetic import synthetic_pair

    return synthetic_pair(128, 180.0, texture_name="smooth")


@pytest.fixture(scope="session")
def textured_pair():
    from jdr.synthetic import synthetic_pair

    return synthetic_pair(128, 180.0, texture_name="astronaut")
