import os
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


#: A skip whose reason contains this is one CI cannot meet either (none today); any other skip fails under CI.
CI_CANNOT = "[CI cannot]"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Under CI (CI set in the environment, as .ci/run runs) nothing skips silently: a skip is turned into
    a failure that says what was missing, unless its reason says CI cannot meet it (``CI_CANNOT``). In a
    user's clone the skips stay skips, each naming what is missing."""
    outcome = yield
    report = outcome.get_result()
    if not os.environ.get("CI") or not report.skipped or hasattr(report, "wasxfail"):
        return
    reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
    if CI_CANNOT in reason:
        return
    report.outcome = "failed"
    report.longrepr = f"skipped under CI (CI must provide what it needs, or the reason must say {CI_CANNOT}): {reason}"
