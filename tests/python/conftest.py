import sys
from pathlib import Path

import pytest
from handtrack.feasible import build_feasible_space
from handtrack.synth import make_sequence

sys.path.insert(0, str(Path(__file__).parent))  # reference.py

SHARED_DATA = (Path(__file__).resolve().parents[2] / ".." / "shared" / "data").resolve()


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared data not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture(scope="session")
def sequence(tmp_path_factory) -> Path:
    """A rendered paper-like sequence, 8 frames at 320x240 (seed 3), for tracking tests."""
    out = tmp_path_factory.mktemp("seq") / "paper"
    make_sequence("paper", out, n_frames=8, seed=3)
    return out


@pytest.fixture(scope="session")
def feasible():
    """A synthetic feasible space (20,000 samples, seed 0): tests need no glove data."""
    space, _ = build_feasible_space(None, synthetic_size=20000, seed=0)
    return space
