import pathlib

import pytest
import torch

SHARED = pathlib.Path(__file__).resolve().parents[2] / "shared"
HAND_GRASPS = SHARED / "data" / "hand_grasps"


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


@pytest.fixture
def hand_grasps_dir():
    if not HAND_GRASPS.exists():
        pytest.fail(f"shared data folder missing: {HAND_GRASPS}")
    return HAND_GRASPS
