"""Shared pytest fixtures.

Reference data lives in ``../shared/reference/`` beside the repository (CI always has it). It is
read in place, never copied into the repo; tests that need it skip with a clear reason when the
folder is absent, as in a user's clone.
"""

from __future__ import annotations

from pathlib import Path

import pytest

# In CI (CI=true) a skip is a failure: see tests/ci_skips.py.
from tests.ci_skips import pytest_runtest_makereport  # noqa: F401 (a pytest hook)

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DIR = REPO_ROOT.parent / "shared"
REFERENCE_DIR = SHARED_DIR / "reference"

EVOSORO_VXA_FILES = [
    "evosoro_Example_1.vxa",
    "evosoro_Example_stickyFloorBC.vxa",
    "evosoro_Example_withPhaseOffset.vxa",
    "evosoro_full_cross.vxa",
    "evosoro_hexapus.vxa",
    "evosoro_hopper.vxa",
    "evosoro_land_stiffness_phaseoffset.vxa",
    "evosoro_quadruped_land.vxa",
]
"""The thermally actuated evosoro robots among the reference VoxCAD files (reference/vxa)."""

REFERENCE_VXA_FILES = [*EVOSORO_VXA_FILES, "voxcad_SampleSimulation.vxa", "voxcraft_base.vxa"]
"""Every reference VoxCAD file (reference/vxa)."""


@pytest.fixture(scope="session")
def reference_dir() -> Path:
    """The shared reference data folder, or skip when this clone has none beside it."""
    if not REFERENCE_DIR.is_dir():
        pytest.skip(
            f"reference data folder {REFERENCE_DIR} is absent (only CI and the team have it)"
        )
    return REFERENCE_DIR
