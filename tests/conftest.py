"""Test settings: every test run gets its own embedded home (SQLite, Celery over SQLite, local storage).

The environment is set before any project module is imported, because Settings and the Celery app
read it once.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

_HOME = Path(tempfile.mkdtemp(prefix="fleetcast-test-"))
os.environ["FLEETCAST_HOME_DIR"] = str(_HOME)
for _var in ("FLEETCAST_DATABASE_URL", "FLEETCAST_BROKER_URL", "FLEETCAST_RESULT_BACKEND",
             "FLEETCAST_STORAGE_BACKEND", "FLEETCAST_STORAGE_DIR"):
    os.environ.pop(_var, None)

REPO_ROOT = Path(__file__).resolve().parents[1]
# The real data lives beside the checkout (../shared/data); FLEETCAST_SHARED_DATA points elsewhere.
SHARED_DATA = Path(os.environ.get("FLEETCAST_SHARED_DATA", REPO_ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def test_home() -> Path:
    return _HOME


@pytest.fixture(scope="session")
def ngsim_dir() -> Path:
    path = SHARED_DATA / "ngsim"
    if not path.is_dir():
        pytest.skip(f"real NGSIM data not found at {path} (present in CI; see ../shared/data/README.md)")
    return path
