"""Bad input at every Python entry point, model-file corruption, numerical robustness (issue 'Reliability')."""

import io
import math

import numpy as np
import pytest
import torch

import gphdm
from gphdm.datasets import Dataset, hand_grasps
from gphdm.errors import GPHDMError, ModelFileError, NumericalError
from gphdm.kernels import HeatKernel
from gphdm.taxonomy import Taxonomy

from old_formats import as_format_3

F64 = torch.float64


@pytest.fixture(scope="module")
def small():
    return hand_grasps(per_grasp=1).subset(range(4))


@pytest.fixture(scope="module")
def trained(small):
    return gphdm.GPHDM(2).fit(small, iterations=3, progress=False)


def _traj(ds, i=0):
    return [t.clone() for t in ds.trajectories]


def _dataset(ds, trajectories=None, ends=None, **kw):
    return Dataset(trajectories if trajectories is not None else ds.trajectories, ds.start_nodes,
                   ends if ends is not None else ds.end_nodes, ds.taxonomy, ds.joint_names, **kw)


def _with_nan(ds):
    t = _traj(ds)
    t[1][3, 5] = float("nan")
    return _dataset(ds, t)


def _with_inf(ds):
    t = _traj(ds)
    t[2][0, 0] = float("inf")
    return _dataset(ds, t)


def _ragged_dim(ds):
    t = _traj(ds)
    t[1] = t[1][:, :20]
    return _dataset(ds, t)


def _one_dim(ds):
    t = _traj(ds)
    t[0] = t[0][:, 0]
    return _dataset(ds, t)


def _too_short(ds):
    t = _traj(ds)
    t[3] = t[3][:1]
    return _dataset(ds, t)


def _unknown_node(ds):
    return _dataset(ds, ends=["La", "Nope", "St", "Ri"])


def _far_point(trained, d=15.0):
    M = trained.manifold
    o = M.origin(1)
    return M.exp(o, M.from_local(o, torch.tensor([[d, 0.0]], dtype=F64)))


CASES = [
    # (id, thunk taking (small, trained), error type, substring the message must contain)
    ("latent-dim-0", lambda s, m: gphdm.GPHDM(0), GPHDMError, "latent_dim"),
    ("latent-dim-float", lambda s, m: gphdm.GPHDM(2.5), GPHDMError, "latent_dim"),
    ("geometry", lambda s, m: gphdm.GPHDM(2, geometry="spherical"), GPHDMError, "spherical"),
    ("stress-weight", lambda s, m: gphdm.GPHDM(2, stress_weight=-3), GPHDMError, "stress_weight"),
    ("graph-radius", lambda s, m: gphdm.GPHDM(2, graph_radius=0), GPHDMError, "graph_radius"),
    ("iterations-0", lambda s, m: gphdm.GPHDM(2).fit(s, iterations=0), GPHDMError, "iterations"),
    ("iterations-negative", lambda s, m: gphdm.GPHDM(2).fit(s, iterations=-4), GPHDMError, "iterations"),
    ("max-iterations-float", lambda s, m: gphdm.GPHDM(2).fit(s, max_iterations=2.5), GPHDMError, "max_iterations"),
    ("cap-given-twice", lambda s, m: gphdm.GPHDM(2).fit(s, max_iterations=3, iterations=4), GPHDMError, "not both"),
    ("ftol-negative", lambda s, m: gphdm.GPHDM(2).fit(s, iterations=2, ftol=-1), GPHDMError, "ftol"),
    ("gtol-nan", lambda s, m: gphdm.GPHDM(2).fit(s, iterations=2, gtol=float("nan")), GPHDMError, "gtol"),
    ("dynamics-weight-word", lambda s, m: gphdm.GPHDM(2, dynamics_weight="heavy"), GPHDMError, "balanced"),
    ("checkpoint-without-path", lambda s, m: gphdm.GPHDM(2).fit(s, iterations=2, checkpoint_every=1), GPHDMError, "checkpoint_path"),
    ("nan-in-data", lambda s, m: _with_nan(s), GPHDMError, "sample 3"),
    ("inf-in-data", lambda s, m: _with_inf(s), GPHDMError, "trajectory 2"),
    ("joint-count", lambda s, m: _ragged_dim(s), GPHDMError, "trajectory 1"),
    ("not-2d", lambda s, m: _one_dim(s), GPHDMError, "trajectory 0"),
    ("too-short", lambda s, m: _too_short(s), GPHDMError, "trajectory 3"),
    ("unknown-node", lambda s, m: _unknown_node(s), GPHDMError, "Nope"),
    ("taxonomy-cycle", lambda s, m: Taxonomy.from_edges([("a", "b"), ("b", "c"), ("c", "a")]), GPHDMError, "cycle"),
    ("taxonomy-disconnected", lambda s, m: Taxonomy.from_edges([("a", "b"), ("c", "d")]), GPHDMError, "c"),
    ("dynamics-static-poses", lambda s, m: gphdm.GPHDM(2).fit(_dataset(s, [t[:1] for t in s.trajectories], min_length=1), iterations=2),
     GPHDMError, "at least 2 samples"),
    ("predict-nan", lambda s, m: m.predict(torch.tensor([[float("nan"), 0.0, 0.0]])), GPHDMError, "non-finite"),
    ("predict-shape", lambda s, m: m.predict(torch.zeros(3, 2, dtype=F64)), GPHDMError, "shape"),
    ("predict-off-manifold", lambda s, m: m.predict(torch.tensor([[3.0, 0.2, 0.1]], dtype=F64)), GPHDMError, "off the hyperbolic manifold"),
    ("predict-unfitted", lambda s, m: gphdm.GPHDM(2).predict(torch.zeros(1, 3)), GPHDMError, "fit"),
    ("kernel-lengthscale", lambda s, m: HeatKernel(2, lengthscale=-1.0), GPHDMError, "lengthscale"),
    ("kernel-dim", lambda s, m: HeatKernel(0), GPHDMError, "dimension"),
    ("load-missing", lambda s, m: gphdm.load("/nonexistent/model.pt"), ModelFileError, "not found"),
    ("dataset-missing", lambda s, m: gphdm.datasets.load("/nonexistent/folder"), GPHDMError, "/nonexistent/folder"),
    ("dataset-source", lambda s, m: gphdm.datasets.resolve_source("poses:only-one-path"), GPHDMError, "poses"),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input(case, small, trained):
    _, thunk, etype, text = case
    with pytest.raises(etype) as info:
        thunk(small, trained)
    assert text in str(info.value), str(info.value)
    assert isinstance(info.value, ValueError)
    assert "\n" not in str(info.value).strip() or len(str(info.value)) < 500


def test_points_within_tolerance_are_projected(trained):
    x = trained.latents[0][:3] + 1e-10
    mean, var = trained.predict(x)
    assert torch.isfinite(mean).all() and torch.isfinite(var).all()


def test_far_latent_points_keep_working(trained):
    mean, var = trained.predict(_far_point(trained, 15.0))
    assert torch.allclose(mean[0], trained.y_mean, atol=1e-8)  # no data there: the prior mean
    assert abs(var[0].item() - trained.kernel_y.outputscale.item()) < 1e-8
    ms, vs = trained.dynamics_step(_far_point(trained, 15.0))
    assert torch.isfinite(ms).all() and torch.isfinite(vs).all()


# -- model files ----------------------------------------------------------------------------------
def _corruptions(path, tmp_path):
    data = path.read_bytes()
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(data[: len(data) // 2])
    noise = tmp_path / "noise.pt"
    noise.write_bytes(np.random.default_rng(0).bytes(4096))
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.ones(3)}, foreign)
    payload = torch.load(path, weights_only=True)
    future = tmp_path / "future.pt"
    torch.save(dict(payload, version=99), future)
    broken_meta = tmp_path / "meta.pt"
    torch.save(dict(payload, meta="{not json"), broken_meta)
    off = tmp_path / "off.pt"
    state = dict(payload["state"])
    state["latent_map.coords"] = state["latent_map.coords"] * float("nan")
    torch.save(dict(payload, state=state), off)
    pickled = tmp_path / "pickled.pt"
    torch.save(dict(payload, meta=io.StringIO("code")), pickled)  # an arbitrary Python object
    return [(truncated, "truncated"), (noise, "not a readable"), (foreign, "format tag"), (future, "newer gphdm"),
            (broken_meta, "metadata"), (off, "non-finite values"), (pickled, "not a readable")]


def test_corrupt_model_files(trained, tmp_path):
    path = tmp_path / "model.pt"
    trained.save(path)
    assert gphdm.load(path).config == trained.config
    for bad, text in _corruptions(path, tmp_path):
        with pytest.raises(ModelFileError) as info:
            gphdm.load(bad)
        assert text in str(info.value), (bad.name, str(info.value))
        assert str(bad) in str(info.value)


def test_version_1_files_still_load(trained, tmp_path):
    """Version 1 stored the free latent points themselves; they are converted to the chart coordinates."""
    path = tmp_path / "model.pt"
    trained.save(path)
    payload = as_format_3(torch.load(path, weights_only=True))
    state = dict(payload["state"])
    X = trained.latent_matrix().detach()
    del state["latent_map.coords"]
    state["latent"] = X
    old = tmp_path / "v1.pt"
    torch.save(dict(payload, version=1, state=state), old)
    loaded = gphdm.load(old)
    assert torch.allclose(loaded.latent_matrix().detach(), X, atol=1e-12)


def test_save_is_atomic(trained, tmp_path, monkeypatch):
    path = tmp_path / "model.pt"
    trained.save(path)
    before = path.read_bytes()
    import gphdm.models.serialization as ser

    def boom(payload):
        raise KeyboardInterrupt

    monkeypatch.setattr(ser, "_serialize", boom)
    with pytest.raises(KeyboardInterrupt):
        trained.save(path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["model.pt"]


# -- numerical robustness ---------------------------------------------------------------------------
def test_nonfinite_trial_steps_are_halved_and_recorded(small, monkeypatch):
    """A non-finite objective at a trial point of the line search halves the step, is counted in the
    training record, and the CLI's report says so in one line."""
    from gphdm.cli.context import training_report

    calls = {"n": 0}
    original = gphdm.GPHDM.objective_terms

    def flaky(self, X=None):
        calls["n"] += 1
        terms = original(self, X)
        if calls["n"] in (3, 4):
            terms["objective"] = terms["objective"] * float("nan")
        return terms

    monkeypatch.setattr(gphdm.GPHDM, "objective_terms", flaky)
    m = gphdm.GPHDM(2).fit(small, iterations=5, progress=False)
    assert m.fitted_iterations == 5 and len(m.history) == 5
    assert all(math.isfinite(h["objective"]) for h in m.history)
    assert all(torch.isfinite(p).all() for p in m.parameters())
    assert m.fit_info["nonfinite_trials"] == 2 and m.fit_info["converged"] is False
    notes = [line for line in training_report(m) if "non-finite" in line]
    assert len(notes) == 1 and "2 trial step(s)" in notes[0]


def test_jitter_during_training_is_recorded(small, monkeypatch):
    """A kernel matrix whose factorization needs jitter shows up in fit_info and in the CLI's report."""
    from gphdm.cli.context import training_report
    from gphdm.models import gp

    real = torch.linalg.cholesky_ex
    calls = {"n": 0}

    class Linalg:
        def __getattr__(self, name):
            return getattr(torch.linalg, name)

        @staticmethod
        def cholesky_ex(A, *args, **kwargs):
            calls["n"] += 1
            L, info = real(A, *args, **kwargs)
            if calls["n"] == 2:  # the second factorization "fails" once: the jitter ladder takes over
                return L, torch.ones_like(info)
            return L, info

    class Torch:
        def __getattr__(self, name):
            return getattr(torch, name)

        linalg = Linalg()

    monkeypatch.setattr(gp, "torch", Torch())
    m = gphdm.GPHDM(2).fit(small, iterations=2, progress=False)
    assert m.fit_info["jitter_count"] == 1 and m.fit_info["max_jitter"] > 0
    assert any("jitter was added 1 time(s)" in line for line in training_report(m))


def test_persistent_nonfinite_objective_stops_with_clear_error(small, monkeypatch):
    original = gphdm.GPHDM.objective_terms

    def broken(self, X=None):
        terms = original(self, X)
        terms["objective"] = terms["objective"] * float("nan")
        return terms

    monkeypatch.setattr(gphdm.GPHDM, "objective_terms", broken)
    with pytest.raises(NumericalError, match="not finite at the initial point"):
        gphdm.GPHDM(2).fit(small, iterations=3, progress=False)


def test_nonfinite_objective_after_the_start_stops_the_fit_and_says_why(small, monkeypatch):
    calls = {"n": 0}
    original = gphdm.GPHDM.objective_terms

    def breaks_later(self, X=None):
        calls["n"] += 1
        terms = original(self, X)
        if calls["n"] > 4:
            terms["objective"] = terms["objective"] * float("nan")
        return terms

    monkeypatch.setattr(gphdm.GPHDM, "objective_terms", breaks_later)
    m = gphdm.GPHDM(2).fit(small, iterations=10, progress=False)
    info = m.fit_info
    assert info["converged"] is False and "line search" in info["stop_reason"]
    assert info["restarts"] >= 1 and info["nonfinite_trials"] > 0
    assert all(torch.isfinite(p).all() for p in m.parameters())
    assert m.fitted_iterations == len(m.history) < 10


@pytest.mark.parametrize("precondition", ["dynamics", "two-level"])
def test_keyboard_interrupt_keeps_last_good_checkpoint_and_resumes_bitwise(small, tmp_path, monkeypatch, precondition):
    """Interrupted at iteration 4 with the preconditioner rebuilt every 3 iterations: the resumed fit
    rebuilds the one of iteration 3 from the checkpoint and takes the same steps."""
    import importlib

    monkeypatch.setattr(importlib.import_module("gphdm.training.fit"), "PRECONDITIONER_REFRESH", 3)
    ckpt = tmp_path / "run.ckpt"

    def stop(it, record):
        if it == 4:
            raise KeyboardInterrupt

    m = gphdm.GPHDM(2)
    with pytest.raises(KeyboardInterrupt):
        m.fit(small, iterations=8, seed=1, progress=False, checkpoint_path=ckpt, checkpoint_every=2, callback=stop,
              precondition=precondition)
    assert gphdm.load(ckpt).fitted_iterations == 4
    resumed = gphdm.GPHDM(2)
    resumed.fit(iterations=8, seed=1, progress=False, checkpoint_path=ckpt, resume=True, precondition=precondition)
    straight = gphdm.GPHDM(2).fit(small, iterations=8, seed=1, progress=False, precondition=precondition)
    assert resumed.fitted_iterations == 8
    for (n, p), (_, q) in zip(resumed.named_parameters(), straight.named_parameters()):
        assert torch.equal(p, q), n
    assert [h["objective"] for h in resumed.history] == [h["objective"] for h in straight.history]
    assert resumed.fit_info["evaluations"] == straight.fit_info["evaluations"]
    other = "two-level" if precondition == "dynamics" else "dynamics"
    with pytest.raises(gphdm.GPHDMError, match=f"started with precondition='{precondition}'"):
        gphdm.GPHDM(2).fit(iterations=9, progress=False, checkpoint_path=ckpt, resume=True, precondition=other)
    strip = lambda stages: [{k: v for k, v in st.items() if k != "seconds"} for st in stages]
    assert strip(resumed.fit_info["stages"]) == strip(straight.fit_info["stages"])


def test_a_format_3_checkpoint_resumes_bitwise(small, tmp_path):
    """A checkpoint written before the noises owned their floors and priors (format 3: raw_noise_*, the
    metadata's prior_locs, the record's former names) resumes to the same parameters and objectives as an
    uninterrupted fit: the conversion keeps the optimizer's parameter order and every prior."""
    ckpt = tmp_path / "run.ckpt"

    def stop(it, record):
        if it == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        gphdm.GPHDM(2).fit(small, iterations=8, seed=1, progress=False, checkpoint_path=ckpt, checkpoint_every=2,
                           callback=stop)
    torch.save(as_format_3(torch.load(ckpt, weights_only=True)), ckpt)
    resumed = gphdm.GPHDM(2)
    resumed.fit(iterations=8, seed=1, progress=False, checkpoint_path=ckpt, resume=True)
    straight = gphdm.GPHDM(2).fit(small, iterations=8, seed=1, progress=False)
    for (n, p), (_, q) in zip(resumed.named_parameters(), straight.named_parameters()):
        assert torch.equal(p, q), n
    assert [h["objective"] for h in resumed.history] == [h["objective"] for h in straight.history]
    assert (resumed.fit_info["restarts"], resumed.fit_info["nonfinite_trials"]) == (
        straight.fit_info["restarts"], straight.fit_info["nonfinite_trials"])


@pytest.mark.slow
@pytest.mark.parametrize("D", [2, 3])
def test_ten_seeds_never_nan(D):
    """Ten datasets and initializations: every fit runs its 12 iterations (no line search gave up), and no
    trial step was non-finite, rolled back or needed jitter (the optimizer would survive those; this checks
    that the initialization and the first steps never get there). Finite values alone the optimizer
    guarantees, so they are not what this asserts."""
    for seed in range(10):
        data = hand_grasps(seed=seed, per_grasp=1)
        m = gphdm.GPHDM(D).fit(data, iterations=12, seed=seed, progress=False)
        info = m.fit_info
        assert m.fitted_iterations == 12 and "max_iterations 12" in info["stop_reason"], (seed, info["stop_reason"])
        assert (info["nonfinite_trials"], info["restarts"], info["nondescent_restarts"], info["jitter_count"]) == (0, 0, 0, 0), (seed, info)


@pytest.mark.parametrize("raw", [-400.0, 400.0], ids=["lengthscale-underflow", "lengthscale-overflow"])
def test_a_kernel_lengthscale_out_of_range_is_a_numerical_error_not_a_crash(raw):
    """A trial step that sends exp(raw lengthscale) to 0 or inf: the fused Gram loops raised ZeroDivisionError
    (an L-BFGS trial on five motions hit it); now NumericalError, which the fit counts as a non-finite trial."""
    from gphdm.kernels import stationary

    assert stationary.use_fused(torch.zeros(1, dtype=torch.float64))  # numba is a dependency: the fused path runs
    k = HeatKernel(2)
    with torch.no_grad():
        k.raw_lengthscale.fill_(raw)
    X = gphdm.manifolds.Lorentz(2).from_coordinates(torch.randn(6, 2, dtype=torch.float64))
    with pytest.raises(NumericalError, match="out of range"):
        k(X, X)


def test_a_coarse_stage_is_recorded_carried_over_and_resumable(small, tmp_path):
    """fit(coarse=3): the twin fitted on every 3rd frame (and each last) is one stage of the record, its
    latents pass through the coarse frames of the model on all points (the spline's knots), its
    hyperparameters are copied (the dynamics outputscale / 9, the dynamics noise setup's), and a fit
    interrupted in the stage on all points resumes bitwise equal to an uninterrupted one, both stages in
    its record."""
    from gphdm.training.coarse import coarse_dataset, coarse_frames, transfer

    frames = coarse_frames(small, 3)
    assert all(i[0] == 0 and i[-1] == len(t) - 1 and (np.diff(i) <= 3).all() for t, i in zip(small.trajectories, frames))
    twin = gphdm.GPHDM(2).fit(coarse_dataset(small, 3), iterations=6, seed=1, progress=False)
    full = gphdm.GPHDM(2).setup(small, seed=1)
    noise_x = full.dynamics_noise.raw.detach().clone()
    transfer(twin, full, small, 3)
    at = torch.as_tensor(np.concatenate([i + o for i, o in zip(frames, np.cumsum([0] + small.lengths[:-1]))]))
    assert torch.allclose(full.latent_matrix().detach()[at], twin.latent_matrix().detach(), rtol=0, atol=1e-10)
    assert torch.equal(full.kernel_y.raw_lengthscale, twin.kernel_y.raw_lengthscale) and torch.equal(full.likelihood_noise.raw, twin.likelihood_noise.raw)
    assert float(full.kernel_x.outputscale.detach()) == pytest.approx(float(twin.kernel_x.outputscale.detach()) / 9, rel=1e-12)
    assert torch.equal(full.dynamics_noise.raw.detach(), noise_x)

    ckpt = tmp_path / "run.ckpt"

    def stop(it, record):
        if it == 4:
            raise KeyboardInterrupt

    kw = dict(iterations=8, seed=1, progress=False, coarse=3, coarse_iterations=6)
    with pytest.raises(KeyboardInterrupt):
        gphdm.GPHDM(2).fit(small, checkpoint_path=ckpt, checkpoint_every=2, callback=stop, **kw)
    resumed = gphdm.GPHDM(2)
    resumed.fit(iterations=8, seed=1, progress=False, checkpoint_path=ckpt, resume=True)
    straight = gphdm.GPHDM(2).fit(small, **kw)
    for (n, p), (_, q) in zip(resumed.named_parameters(), straight.named_parameters()):
        assert torch.equal(p, q), n
    stages = straight.fit_info["stages"]
    assert [st["stage"] for st in stages] == ["coarse: every 3rd frame", "all points"]
    assert stages[0]["points"] == sum(len(i) for i in frames) and stages[0]["iterations"] == 6
    assert stages[0]["objective"] == twin.fit_info["final_objective"]  # the same twin, the same seed
    assert stages[1]["points"] == small.n_points and stages[1]["iterations"] == 8
    assert straight.fit_info["seconds"] == pytest.approx(sum(st["seconds"] for st in stages), rel=1e-9)
    strip = lambda stages: [{k: v for k, v in st.items() if k != "seconds"} for st in stages]
    assert strip(resumed.fit_info["stages"]) == strip(stages)
    for bad, match in ((dict(coarse=1), "coarse"), (dict(coarse=3, resume=True, checkpoint_path=ckpt), "new fit")):
        with pytest.raises(gphdm.GPHDMError, match=match):
            gphdm.GPHDM(2).fit(None if "resume" in bad else small, iterations=2, progress=False, **bad)
