"""Smoke test of the benchmark scripts: import each one and run its smallest configuration.

This only keeps the scripts from rotting (API changes, broken tables); it checks no timing. Optional
comparison packages (GPy, geometric-kernels) may be missing: the scripts then say so in their report.
"""

import contextlib
import importlib
import math
import sys
import tempfile
from pathlib import Path

import pytest
import torch

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"

#: The smallest configuration of each script (tiny sizes, one repeat).
SMOKE_ARGS = {
    "kernels": ["--n", "40", "--repeats", "1", "--quick"],
    "kernel_accuracy": ["--n", "30", "--repeats", "1", "--quick", "--mc-features", "50", "--gk-features", "20"],
    "gpy_parity": ["--n", "40", "--repeats", "1", "--quick"],
    "training": ["--quick", "--repeats", "1"],
    "predecessor": ["--quick", "--iterations", "3"],
    "scaling": ["--quick", "--sizes", "40", "80", "--dims", "2", "--repeats", "1", "--gp", "both",
                "--sparse-sizes", "60", "120", "--inducing", "16"],
    "gpu": ["--quick"],
    "sparse": ["--quick", "--models-dir", str(Path(tempfile.gettempdir()) / "gphdm-bench-smoke")],
    "concurrency": ["--quick", "--iterations", "2"],
    "generation": ["--quick", "--models-dir", str(Path(tempfile.gettempdir()) / "gphdm-bench-smoke")],
    "long_run": ["--quick"],
    "slow_directions": ["--quick"],
    "recognition": ["--quick", "--data", "builtin", "--models-dir", str(Path(tempfile.gettempdir()) / "gphdm-bench-smoke")],
}


@pytest.fixture(autouse=True)
def _bench_path_and_threads():
    """benchmarks/ importable; one torch (and BLAS) thread during the test, restored after."""
    sys.path.insert(0, str(BENCH))
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        from threadpoolctl import threadpool_limits

        limits = threadpool_limits(1)
    except ImportError:
        limits = contextlib.nullcontext()
    with limits:
        yield
    torch.set_num_threads(old)
    sys.path.remove(str(BENCH))


def _run(name, argv):
    mod = importlib.import_module(name)
    args = mod.parser().parse_args(argv)
    reports = mod.run(args)
    assert reports, name
    for r in reports:
        text = r.markdown()
        assert text.startswith("## ") and "|" in text, text
    return reports


#: The scripts that read the shared data folder (the recorded poses): only these need it beside the checkout.
NEEDS_SHARED_DATA = {"predecessor", "concurrency"}


@pytest.mark.parametrize("name", list(SMOKE_ARGS))
def test_benchmark_smallest_configuration(name, request):
    if name in NEEDS_SHARED_DATA:
        request.getfixturevalue("hand_grasps_dir")  # skips (fails under CI) without the shared folder
    reports = _run(name, SMOKE_ARGS[name])
    assert any(r.targets for r in reports), f"{name} reports no target"


def test_common_helpers():
    import common

    t = common.interleaved({"a": lambda: None, "b": lambda: sum(range(1000))}, repeats=3, warmup=0)
    assert set(t) == {"a", "b"} and t["a"]["n"] == 3
    # the median of the per-repeat ratios, worked by hand: wall 2/1, 9/3, 1/4 (the pair with a zero
    # denominator skipped) -> 2, where the ratio of the medians is 3.5 / 2; CPU 1/2, 2/4, 6/1 -> 0.5, where
    # the ratio of the medians is 2 / 2
    a = {"all": [2.0, 9.0, 1.0, 5.0], "cpu_all": [1.0, 2.0, 6.0]}
    b = {"all": [1.0, 3.0, 4.0, 0.0], "cpu_all": [2.0, 4.0, 1.0]}
    assert common.paired_ratio(a, b) == pytest.approx(2.0)
    assert common.paired_ratio(a, b, key="cpu_all") == pytest.approx(0.5)
    assert common.paired_ratio(b, a) == pytest.approx(5.0 / 12.0)  # 1/2, 3/9, 4/1, 0/5 -> (1/3 + 1/2) / 2
    assert math.isnan(common.paired_ratio({"all": []}, {"all": []}))
    mem = common.peak_memory(lambda: torch.ones(1_000_000, dtype=torch.float64).sum())
    assert mem["peak_bytes"] > 0
    table = common.markdown_table(["x", "y"], [[1, 2]])
    assert table.splitlines()[1] == "|---|---|"
    ds = common.hand_grasps_n(100)
    assert 100 <= common.n_points(ds) <= 100 + 40


def test_run_all_quick_subset(capsys):
    import run_all

    assert run_all.main(["--quick", "--only", "kernels", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "## Summary of targets" in out and "H^2 / H^3" in out


def test_long_run_floor_continuation_ends_on_the_shipped_objective(tmp_path):
    """benchmarks/long_run.py --floor-continuation: each stage's floors, the iterations counted over the stages,
    and the last stage on gphdm's own floors and noise priors, so that its objective is the shipped objective
    (a freshly set-up model's floors and priors) at its point."""
    import long_run

    import gphdm
    from gphdm.datasets import hand_grasps

    data = hand_grasps(per_grasp=1).subset(range(3))
    result = long_run.long_run(data, "none", cap=14, every=1, continuation=[(100.0, 4), (10.0, 4)], threads=1,
                               save=tmp_path / "m.pt")
    stages = result["stages"]
    assert [s["floor_multiple"] for s in stages] == [100.0, 10.0, 1.0]
    assert [s["iterations"] for s in stages] == [4, 4, 6]  # the last stage: what the cap leaves
    assert [r["iteration"] for r in result["rows"]] == list(range(1, 15))
    assert [r["stage"] for r in result["rows"]] == [100.0] * 4 + [10.0] * 4 + [1.0] * 6
    fresh = gphdm.GPHDM(2).setup(data, seed=0)
    assert result["noise_floors"] == {"y": float(fresh.likelihood_noise.floor), "x": float(fresh.dynamics_noise.floor)}
    model = gphdm.load(tmp_path / "m.pt")
    for name in ("likelihood_noise", "dynamics_noise"):
        ours, theirs = getattr(model, name), getattr(fresh, name)
        assert float(ours.floor) == float(theirs.floor) and float(ours.prior_loc) == float(theirs.prior_loc), name
    fresh.load_state_dict(model.state_dict())
    with torch.no_grad():
        objective = -float(fresh.loss())
    assert objective == pytest.approx(stages[-1]["objective"], rel=1e-10)


def test_long_run_rejects_an_increasing_continuation():
    import argparse

    import long_run

    with pytest.raises(argparse.ArgumentTypeError, match="decreasing"):
        long_run.continuation_plan("10:5,100:5")
    with pytest.raises(argparse.ArgumentTypeError, match="above 1"):
        long_run.continuation_plan("1:5")
