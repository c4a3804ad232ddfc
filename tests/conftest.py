import os
import pathlib

import pytest
import torch

import trained

# the one place for the paths of what lies beside the checkout (CI has it; a user's clone does not)
SHARED = pathlib.Path(__file__).resolve().parents[2] / "shared"
HAND_GRASPS = SHARED / "data" / "hand_grasps"
GRASP_POSES_NPZ = HAND_GRASPS / "grasp_dataset.npz"
GRASP_CLOSURE_CSV = HAND_GRASPS / "hand_grasps_closure.csv"
PAPER_TEX = SHARED / "paper" / "gphdm-paper.tex"


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


# one fixture per missing thing, used only by the tests that need it; each skip names what is missing
# (and under CI is a failure: pytest_runtest_makereport below)
@pytest.fixture
def hand_grasps_dir():
    if not HAND_GRASPS.exists():  # a user's clone: the recorded poses are fetched on request, not shipped
        pytest.skip(f"shared data folder not beside the checkout: {HAND_GRASPS}")
    return HAND_GRASPS


def _beside_checkout(path: pathlib.Path, what: str) -> pathlib.Path:
    if not path.is_file():
        pytest.skip(f"{what} not beside the checkout: {path}")
    return path


@pytest.fixture
def grasp_poses_npz():
    """The 94 recorded poses (the shared data's npz)."""
    return _beside_checkout(GRASP_POSES_NPZ, "the recorded poses are")


@pytest.fixture
def grasp_closure_csv():
    """The grasp taxonomy's closure table (the shared data's csv)."""
    return _beside_checkout(GRASP_CLOSURE_CSV, "the grasp taxonomy table is")


@pytest.fixture
def paper_tex():
    """The paper's LaTeX source."""
    return _beside_checkout(PAPER_TEX, "the paper's source is")


@pytest.fixture
def fused_loops():
    """The fused CPU loops (gphdm.kernels._fused), which need numba."""
    from gphdm.kernels import _fused

    if not _fused.AVAILABLE:
        pytest.skip("numba is not installed: only the torch path of the Gram matrices exists")
    return _fused


def pytest_configure(config):
    config.addinivalue_line("markers", "trained(*names): the test uses these models of tests/trained.py")


@pytest.hookimpl(trylast=True)  # after -k / -m deselected theirs: a subset trains only what it uses
def pytest_collection_modifyitems(config, items):
    """Remember which trained models the selected tests need, so that one session trains them all at once
    (those on the recorded poses only when the poses are beside the checkout: their tests skip otherwise)."""
    names = {n for item in items for m in item.iter_markers("trained") for n in m.args}
    poses = GRASP_POSES_NPZ.is_file() and GRASP_CLOSURE_CSV.is_file()
    config._gphdm_trained = sorted(n for n in names if poses or not trained.needs_poses(n))


@pytest.fixture(scope="session")
def trained_paths(request):
    """{name: path} of every trained test model that a selected test asks for (tests/trained.py)."""
    try:
        return trained.ensure(request.config._gphdm_trained, poses=(GRASP_POSES_NPZ, GRASP_CLOSURE_CSV))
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
