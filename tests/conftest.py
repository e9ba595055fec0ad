import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
REALDATA = Path(os.environ.get("MOLT_REALDATA", ROOT.parent / "shared" / "realdata"))


@pytest.fixture(scope="session")
def realdata() -> Path:
    """The shared real footage folder; tests that need it skip with a reason when absent."""
    if not REALDATA.is_dir():
        pytest.skip(f"real footage folder {REALDATA} is absent (it is not part of a clone)")
    return REALDATA
