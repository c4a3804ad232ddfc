import pathlib

import pytest
import torch

import trained

SHARED = pathlib.Path(__file__).resolve().parents[2] / "shared"
HAND_GRASPS = SHARED / "data" / "hand_grasps"


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


@pytest.fixture
def hand_grasps_dir():
    if not HAND_GRASPS.exists():  # a user's clone: the recorded poses are fetched on request, not shipped
        pytest.skip(f"shared data folder not beside the checkout: {HAND_GRASPS}")
    return HAND_GRASPS


def pytest_configure(config):
    config.addinivalue_line("markers", "trained(*names): the test uses these models of tests/trained.py")


def pytest_collection_modifyitems(config, items):
    """Remember which trained models the selected tests need, so that one session trains them all at once."""
    config._gphdm_trained = sorted({n for item in items for m in item.iter_markers("trained") for n in m.args})


@pytest.fixture(scope="session")
def trained_paths(request):
    """{name: path} of every trained test model that a selected test asks for (tests/trained.py)."""
    try:
        return trained.ensure(request.config._gphdm_trained)
    except RuntimeError as e:
        pytest.fail(str(e))


@pytest.fixture(scope="session")
def trained_models(trained_paths):
    """{name: model}, loaded once per session."""
    import gphdm

    return {n: gphdm.load(p) for n, p in trained_paths.items()}
