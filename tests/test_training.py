"""Training to convergence: the L-BFGS optimizer, the stopping rule, the training record, and the fast
(one-pass) Gram matrices against the plain torch reference."""

import math

import pytest
import torch

import gphdm
from gphdm.datasets import hand_grasps
from gphdm.kernels import HeatKernel, RBFKernel, stationary
from gphdm.manifolds import Lorentz
from gphdm.training.fit import DEFAULT_MAX_ITERATIONS, FTOL, WINDOW
from gphdm.optim.lbfgs import LBFGS, BlockPreconditioner, CoarseSplit

F64 = torch.float64


@pytest.fixture(scope="module")
def five():
    return hand_grasps(per_grasp=1).subset(range(5))


# -- the optimizer on problems with known minima -------------------------------------------------
def _run(closure, x0, iterations):
    opt = LBFGS(history=10)
    f, g, _ = closure(x0)
    opt.initialize(x0, f, g)
    for _ in range(iterations):
        if float(opt.state["g"].abs().max()) < 1e-10 or not opt.step(closure).ok:
            break
    return opt


def test_lbfgs_finds_the_rosenbrock_minimum_monotonically():
    def rosen(x):
        x = x.clone().requires_grad_(True)
        f = (100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2).sum()
        f.backward()
        return float(f.detach()), x.grad, None

    x0 = torch.tensor([-1.2, 1.0, -0.5, 0.8, 1.5], dtype=F64)
    seen = []
    opt = LBFGS(history=10)
    f, g, _ = rosen(x0)
    opt.initialize(x0, f, g)
    for _ in range(200):
        if float(opt.state["g"].abs().max()) < 1e-10:
            break
        assert opt.step(rosen).ok
        seen.append(opt.state["f"])
    assert torch.allclose(opt.state["x"], torch.ones(5, dtype=F64), atol=1e-6)
    assert all(b <= a for a, b in zip(seen, seen[1:]))


def test_lbfgs_on_an_ill_conditioned_quadratic():
    """Conditioning 1e6 in 20 dimensions, with a memory as long as the dimension (torch.optim.LBFGS with a
    memory of 10 is still 7.7 away from the minimum after 500 iterations here, as is this one)."""
    d = torch.logspace(0, 6, 20, dtype=F64)
    b = torch.linspace(-1, 1, 20, dtype=F64)

    def quad(x):
        return float(0.5 * (d * x * x).sum() - (b * x).sum()), d * x - b, None

    opt = LBFGS(history=30)
    x0 = torch.full((20,), 10.0, dtype=F64)
    f, g, _ = quad(x0)
    opt.initialize(x0, f, g)
    for _ in range(500):
        if float(opt.state["g"].abs().max()) < 1e-10 or not opt.step(quad).ok:  # not ok: flat to rounding
            break
    assert torch.allclose(opt.state["x"], b / d, atol=1e-7)


def test_lbfgs_steps_back_from_a_nonfinite_trial():
    calls = {"n": 0}

    def quad(x):
        calls["n"] += 1
        if calls["n"] == 3:  # the first trial of the second iteration
            return math.nan, None, None
        return float((x * x).sum()), 2 * x, None

    opt = _run(quad, torch.ones(3, dtype=F64), 1)
    result = opt.step(quad)
    assert result.ok and opt.state["nonfinite_trials"] == 1
    assert float((opt.state["x"] ** 2).sum()) < 3.0


def test_lbfgs_state_round_trips():
    def quad(x):
        return float((x * x).sum()), 2 * x, None

    opt = _run(quad, torch.ones(3, dtype=F64), 1)
    other = LBFGS()
    other.load_state_dict(opt.state_dict())
    assert torch.equal(other.direction(), opt.direction())


def test_block_preconditioner_scales_each_block_by_its_own_curvature_pair():
    M = torch.tensor([[2.0, 0.5], [0.5, 1.0]], dtype=F64)
    pre = BlockPreconditioner([(3, None), (2, lambda q: M @ q)])
    q, s, y = (torch.randn(5, dtype=F64, generator=torch.Generator().manual_seed(k)) for k in range(3))
    y = y.abs() * s.sign()  # positive curvature in both blocks
    out = pre.apply(q, s, y)
    g0 = float(s[:3].dot(y[:3]) / y[:3].dot(y[:3]))
    g1 = float(s[3:].dot(y[3:]) / y[3:].dot(M @ y[3:]))
    assert torch.allclose(out, torch.cat([g0 * q[:3], g1 * (M @ q[3:])]), rtol=1e-14, atol=0)
    assert torch.equal(pre.apply(q, None, None), torch.cat([q[:3], M @ q[3:]]))
    with pytest.raises(ValueError, match="cover 5 entries, not 4"):
        pre.apply(q[:4], None, None)


def _spd_and_basis(n=9, k=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    B = torch.randn(n, n, generator=g, dtype=F64)
    P = B @ B.T + 0.5 * torch.eye(n, dtype=F64)
    return P, torch.randn(n, k, generator=g, dtype=F64)


def test_coarse_split_is_the_p_orthogonal_projection_onto_the_basis():
    """M_c = V (V'PV)^-1 V' checked by its defining identities, with P^-1 and P given as operators: M_c P
    fixes the span of V and annihilates its P-orthogonal complement, and the fine part P^-1 - M_c stays
    positive semi-definite (its P-weighted form is I minus a projection)."""
    P, V = _spd_and_basis()
    split = CoarseSplit(lambda Q: torch.linalg.solve(P, Q), lambda Q: P @ Q, V)
    Mc = torch.stack([split.coarse(e) for e in torch.eye(9, dtype=F64)], 1)
    assert torch.allclose(Mc @ P @ V, V, rtol=0, atol=1e-10)
    w = torch.randn(9, dtype=F64, generator=torch.Generator().manual_seed(5))
    w_perp = w - V @ torch.linalg.solve(V.T @ P @ V, V.T @ P @ w)  # P-orthogonal to span(V)
    assert float((V.T @ P @ w_perp).abs().max()) < 1e-10 and float((Mc @ P @ w_perp).abs().max()) < 1e-10
    fine = torch.linalg.inv(P) - Mc
    assert float(torch.linalg.eigvalsh(0.5 * (fine + fine.T)).min()) > -1e-10
    s, y = torch.randn(9, dtype=F64), torch.randn(9, dtype=F64)
    assert math.isclose(split.coarse_pair(s, y), float(s @ P @ Mc @ y), rel_tol=1e-10)
    assert torch.allclose(split(w), torch.linalg.solve(P, w), rtol=1e-12, atol=0)


def test_block_preconditioner_scales_the_coarse_part_and_the_rest_by_their_own_secants():
    P, V = _spd_and_basis()
    split = CoarseSplit(lambda Q: torch.linalg.solve(P, Q), lambda Q: P @ Q, V)
    pre = BlockPreconditioner([(2, None), (9, split)])
    g = torch.Generator().manual_seed(3)
    q, s = torch.randn(11, dtype=F64, generator=g), torch.randn(11, dtype=F64, generator=g)
    H = torch.eye(11, dtype=F64)
    H[2:, 2:] = P + 10.0 * P @ V @ V.T @ P / float((V.T @ P @ V).diagonal().mean())  # stiffer along span(V)
    y = H @ s
    Pinv = torch.linalg.inv(P)
    Mc = V @ torch.linalg.solve(V.T @ P @ V, V.T)
    sb, yb = s[2:], y[2:]
    gc = float(sb @ P @ Mc @ yb) / float(yb @ Mc @ yb)
    gf = float(sb @ yb - sb @ P @ Mc @ yb) / float(yb @ Pinv @ yb - yb @ Mc @ yb)
    g0 = float(s[:2] @ y[:2]) / float(y[:2] @ y[:2])
    want = torch.cat([g0 * q[:2], gf * (Pinv - Mc) @ q[2:] + gc * Mc @ q[2:]])
    assert gc < 0.5 * gf  # the two scales really differ here, so a shared scale would fail the next line
    assert torch.allclose(pre.apply(q, s, y), want, rtol=1e-9, atol=1e-12)


def test_two_level_split_converges_faster_on_a_quadratic_stiff_along_the_coarse_span():
    """A quadratic whose Hessian is the preconditioner's P plus a stiff term on the span of V: the split
    preconditioner learns the coarse scale from its pairs and gets within 1e-6 sooner than one shared scale
    (a comparison that can go either way: the split loses on a quadratic where P is right everywhere)."""
    P, V = _spd_and_basis(n=40, k=4, seed=1)
    H = P + 300.0 * P @ V @ V.T @ P / float((V.T @ P @ V).diagonal().mean())
    b = torch.linspace(-1, 1, 40, dtype=F64)
    quad = lambda x: (float(0.5 * x @ H @ x - b @ x), H @ x - b, None)
    x_star = torch.linalg.solve(H, b)

    def iterations(pre):
        opt = LBFGS(history=3)
        opt.preconditioner = pre
        x0 = torch.zeros(40, dtype=F64)
        opt.initialize(x0, *quad(x0)[:2])
        for it in range(1, 500):
            assert opt.step(quad).ok
            if float((opt.state["x"] - x_star).norm() / x_star.norm()) < 1e-6:
                return it
        return 500

    solve = lambda Q: torch.linalg.solve(P, Q)
    split = iterations(BlockPreconditioner([(40, CoarseSplit(solve, lambda Q: P @ Q, V))]))
    shared = iterations(BlockPreconditioner([(40, lambda q: solve(q[:, None])[:, 0])]))
    assert split < shared, (split, shared)


def test_lbfgs_with_the_exact_inverse_hessian_as_preconditioner_solves_a_quadratic_in_two_steps():
    """Conditioning 1e8: with H0 = the inverse Hessian every direction is Newton's; the first step's length
    comes from the gradient's size (no curvature pair yet), the second lands on the minimum."""
    A = torch.diag(torch.logspace(0, 8, 6, dtype=F64))
    A[0, 1] = A[1, 0] = 0.5
    b = torch.linspace(-1, 1, 6, dtype=F64)

    def quad(x):
        return float(0.5 * x @ A @ x - b @ x), A @ x - b, None

    opt = LBFGS(history=5)
    opt.preconditioner = BlockPreconditioner([(6, lambda q: torch.linalg.solve(A, q))])
    x0 = torch.ones(6, dtype=F64)
    opt.initialize(x0, *quad(x0)[:2])
    assert opt.step(quad).ok and opt.step(quad).ok
    assert torch.allclose(opt.state["x"], torch.linalg.solve(A, b), rtol=0, atol=1e-10)


@pytest.mark.parametrize("geometry,back_constraints", [("euclidean", False), ("hyperbolic", False),
                                                       ("hyperbolic", True)])
def test_dynamics_curvature_is_the_priors_hessian_with_the_kernel_held(five, geometry, back_constraints):
    """Against autograd's Hessian of the dynamics GP term in the latent parameters, with the kernel matrix
    held at its value and the steps taken as chart differences (exact on R^D); its shift removed."""
    from gphdm.models.curvature import SHIFT, dynamics_curvature

    data = five.subset(range(3))
    m = gphdm.GPHDM(2, geometry=geometry, back_constraints=back_constraints)
    m.setup(data, seed=0)
    lm = m.latent_map
    param = lm.coefficients if back_constraints else lm.coords
    J = lm.basis if back_constraints else torch.eye(m.n_points, dtype=F64)
    X = m.latent_matrix().detach()
    K = m.kernel_x(X[m.step_src]).detach()

    for d, L in enumerate(dynamics_curvature(m)):
        Kd = K + m.noise_x.detach()[d] * torch.eye(K.shape[0], dtype=F64)

        def term(c):  # the negated Gaussian log-density's quadratic part, / N as the loss
            v = J @ c
            steps = v[m.step_dst] - v[m.step_src]
            return m.resolved_dynamics_weight / m.n_points * 0.5 * steps @ torch.linalg.solve(Kd, steps)

        H = torch.autograd.functional.hessian(term, param.detach()[:, d].clone())
        P = L @ L.T
        P.diagonal().sub_(SHIFT * float(H.diagonal().mean()))
        assert torch.allclose(P, H, rtol=1e-9, atol=1e-9 * float(H.abs().max())), float((P - H).abs().max())


def test_fit_records_the_preconditioner(five):
    m = gphdm.GPHDM(2).fit(five, iterations=3, progress=False)
    assert m.fit_info["preconditioner"].startswith("dynamics prior curvature") and m.fit_info["preconditioner_failures"] == 0
    m = gphdm.GPHDM(2).fit(five, iterations=3, progress=False, precondition="two-level")
    assert m.fit_info["preconditioner"].startswith("two-level")
    with pytest.raises(gphdm.GPHDMError, match="precondition must be one of"):
        gphdm.GPHDM(2).fit(five, iterations=3, progress=False, precondition="newton")
    m = gphdm.GPHDM(2).fit(five, iterations=3, progress=False, precondition=False)
    assert m.fit_info["preconditioner"].startswith("none")
    m = gphdm.GPHDM(2, dynamics=False).fit(five, iterations=3, progress=False)
    assert m.fit_info["preconditioner"].startswith("none")


# -- the stopping rule -------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("kw", [
    # platform-dependent: it held on 2026-12-18's VM and in CI; on 2026-12-19's VM (an Intel Xeon with other
    # rounding in its BLAS kernels; the code of 2026-12-18 fails there too) the rule stops on a plateau and the
    # objective climbs 1.28e-4 (relative) in the next 100 iterations (98.8541 -> 98.8668). Not strict, because
    # it passes where the rounding differs; it still runs and reports
    pytest.param(dict(geometry="euclidean", dynamics=False), id="GPLVM",
                 marks=pytest.mark.xfail(strict=False, reason="the window rule stops on a plateau on some CPUs")),
    # a known failure of the window rule (docs/training.md, "The stopping rule stops on plateaus"): the free
    # GPHDM on five motions is flat to 1e-4 over iterations 218-318, the rule stops at 318, then it climbs
    # out of the plateau, +4.1e-4 in the next 100 iterations and +7.5e-4 by 1,000 (the two-level option:
    # stops at 286, +2.4e-4); no cheap local test (the gradient, a 60-step Lanczos: no negative curvature)
    # sees it coming
    pytest.param(dict(), id="GPHDM", marks=pytest.mark.xfail(strict=True, reason="the window rule stops on a plateau")),
    # the same plateau with the taxonomy back-constraints: the rule stops at 295, +2.1e-4 in the next 100
    pytest.param(dict(back_constraints=True, back_constraint_kernel="taxonomy"), id="GPHDM-taxonomy-bc",
                 marks=pytest.mark.xfail(strict=True, reason="the window rule stops on a plateau")),
])
def test_converged_fit_stays_put_for_the_rules_window(five, kw):
    """After fit says converged, WINDOW (100) more L-BFGS iterations with the rule off change the objective by
    less than ftol (the free GPLVM climbs in plateaus and bursts: a window of 50 once stopped on a plateau
    and failed this)."""
    m = gphdm.GPHDM(2, **kw).fit(five, max_iterations=4000, progress=False)
    info = m.fit_info
    assert info["converged"] is True, info["stop_reason"]
    assert info["iterations"] < 4000 and "converged" in info["stop_reason"]
    assert info["stages"][-1]["converged"] is True and info["stages"][-1]["iterations"] == info["iterations"]
    before = m.history[-1]["objective"]
    done = m.fitted_iterations
    m.fit(max_iterations=done + WINDOW, ftol=0, gtol=0, progress=False)
    assert m.fitted_iterations == done + WINDOW
    after = m.history[-1]["objective"]
    assert abs(after - before) / max(abs(after), 1.0) < FTOL, (before, after)


@pytest.mark.slow
def test_two_level_option_ends_higher_than_the_shipped_fit_on_669_points():
    """hand_grasps(per_grasp=1) (669 points), 2-D GPHDM, 300 iterations each from the same start: the
    two-level preconditioner against the shipped one with one scale for the latent block (measured
    2026-12-17: 206.2 against 203.8). The claim docs/training.md makes for the option, on the one size where
    it was measured ahead (on 1,346 points it ends 0.1 lower after 1,000 iterations; on five motions a draw)."""
    import json

    from processes import run_parallel

    # the two fits at once, one core each (each process fits exactly as in-process with threads=1)
    code = ("import json, sys, gphdm\nfrom gphdm.datasets import hand_grasps\n"
            "kw = {} if sys.argv[1] == 'shipped' else {'precondition': sys.argv[1]}\n"
            "m = gphdm.GPHDM(2).fit(hand_grasps(per_grasp=1), max_iterations=300, progress=False, threads=1, **kw)\n"
            "print(json.dumps({k: m.fit_info[k] for k in ('preconditioner', 'final_objective')}))")
    outputs = run_parallel({k: [code, k] for k in ("two-level", "shipped")}, "the {} fit")
    info = {k: json.loads([line for line in out.splitlines() if line.startswith("{")][-1]) for k, out in outputs.items()}
    two_level, shipped = info["two-level"], info["shipped"]
    assert two_level["preconditioner"].startswith("two-level")
    assert shipped["preconditioner"].startswith("dynamics")
    assert two_level["final_objective"] > shipped["final_objective"], (
        two_level["final_objective"], shipped["final_objective"])


def test_capped_fit_is_not_converged_and_says_so(five):
    m = gphdm.GPHDM(2).fit(five, max_iterations=7, progress=False)
    info = m.fit_info
    assert info["converged"] is False and info["iterations"] == 7 and "max_iterations 7" in info["stop_reason"]
    assert set(info) >= {"converged", "iterations", "stop_reason", "seconds", "restarts", "nonfinite_trials", "max_jitter"}
    (stage,) = info["stages"]
    assert stage["points"] == m.n_points and stage["iterations"] == 7 and stage["converged"] is False
    assert stage["stop_reason"] == info["stop_reason"] and stage["objective"] == info["final_objective"]
    assert info["seconds"] > 0 and info["evaluations"] >= 8


def test_fit_info_is_saved_with_the_model(five, tmp_path):
    m = gphdm.GPHDM(2).fit(five, iterations=3, progress=False)
    m.save(tmp_path / "m.pt")
    assert gphdm.load(tmp_path / "m.pt").fit_info == m.fit_info


def test_the_recorded_objective_is_the_objective_at_each_iterations_parameters(five):
    """model.history's objective after each iteration against the objective evaluated afresh (a new model
    object, the iteration's parameters copied in) at the parameters that iteration ended at."""
    m = gphdm.GPHDM(2)
    states = []
    m.fit(five, iterations=12, progress=False,
          callback=lambda it, rec: states.append({k: v.detach().clone() for k, v in m.state_dict().items()}))
    fresh = gphdm.GPHDM(2).setup(five, seed=0)
    for h, state in zip(m.history, states):
        fresh.load_state_dict(state)
        fresh.invalidate()
        with torch.no_grad():
            assert -float(fresh.loss()) == pytest.approx(h["objective"], rel=1e-12, abs=1e-12), h["iteration"]
    assert len(states) == len(m.history) == 12


def test_one_default_budget():
    from gphdm.cli.main import build_parser

    parser = build_parser()
    documented = 1000  # docs/training.md, README and docs/cli.md: "default 1000"
    assert DEFAULT_MAX_ITERATIONS == documented
    for argv in (["train", "--out", "m.pt"], ["compare", "--out", "d"]):
        assert parser.parse_args(argv).iterations == documented
    import inspect

    from gphdm.training import fit

    assert inspect.signature(fit).parameters["max_iterations"].default is None


# -- the one-pass Gram matrices against the torch reference --------------------------------------
def _points(kernel, n, scale, seed):
    g = torch.Generator().manual_seed(seed)
    V = torch.randn(n, kernel.dim, generator=g, dtype=F64) * scale
    X = Lorentz(kernel.dim).from_coordinates(V) if isinstance(kernel, HeatKernel) else V
    return torch.cat([X, X[:4] + 1e-9 * (isinstance(kernel, RBFKernel))])  # near-coincident rows


@pytest.mark.parametrize("kernel", [HeatKernel(1, 0.8), HeatKernel(2, 0.6, 1.7), HeatKernel(3, 1.3),
                                    HeatKernel(4, 0.9), HeatKernel(5, 0.7), RBFKernel(2, 0.5, 2.0)],
                         ids=["H1", "H2", "H3", "H4", "H5", "R2"])
@pytest.mark.parametrize("symmetric", [True, False])
def test_fused_gram_matches_the_torch_reference(kernel, symmetric, monkeypatch, fused_loops):
    assert stationary.use_fused(torch.zeros(1, dtype=F64))
    X = _points(kernel, 150, 1.5, 0)
    Z = X if symmetric else _points(kernel, 90, 3.0, 1)
    G = torch.randn(X.shape[0], Z.shape[0], dtype=F64)
    if symmetric:
        G = (G + G.T).T.contiguous().T  # symmetric cotangent in a transposed layout
    results = []
    for fused in (False, True):
        monkeypatch.setattr(stationary, "FUSED", fused)
        Xr = X.clone().requires_grad_(True)
        Zr = Xr if symmetric else Z.clone().requires_grad_(True)
        for p in kernel.parameters():
            p.grad = None
        K = kernel(Xr, None if symmetric else Zr)
        (K * G).sum().backward()
        grads = [Xr.grad.clone()] + ([] if symmetric else [Zr.grad.clone()]) + [p.grad.clone() for p in kernel.parameters()]
        results.append((K.detach().clone(), grads))
    (K0, g0), (K1, g1) = results
    assert torch.allclose(K0, K1, rtol=1e-12, atol=1e-14)
    for a, b in zip(g0, g1):
        assert torch.allclose(a, b, rtol=1e-10, atol=1e-11 * float(a.abs().max())), float((a - b).abs().max())


def test_vectorized_exp_and_log_match_libm(fused_loops):
    """The fused forward's polynomial exp and log against numpy's, over their whole range and edges."""
    import numpy as np

    _fused = fused_loops
    rng = np.random.default_rng(0)
    t = np.concatenate([rng.uniform(-708, 709, 20000), rng.uniform(-1e-6, 1e-6, 1000),
                        [0.0, -0.0, 1e-300, -707.9, 708.9, np.log(2.0) / 2, -np.log(2.0) / 2]])
    x = np.concatenate([np.exp(rng.uniform(-700, 700, 20000)), 1.0 + rng.uniform(0, 1e-12, 1000),
                        [1.0, np.sqrt(2.0), np.nextafter(np.sqrt(2.0), 3), 2.0, 1e-310, 5e-324, 1.7e308]])
    for f, ref, v in ((_fused.vexp, np.exp, t), (_fused.vlog, np.log, x)):
        out = np.empty_like(v)
        buf = np.empty_like(v)
        f(v, out, buf, buf.view(np.int64), v.shape[0])
        expect = ref(v)
        err = np.abs(out - expect) / np.maximum(np.abs(expect), 1e-300)
        assert err.max() < 4e-16, (f.__name__, v[err.argmax()], err.max())
    # outside the normal range: 0 / inf below and above exp's, log's special values, NaN kept
    edge = np.array([-800.0, -708.5, 710.0, np.inf, -np.inf, np.nan])
    out = np.empty(6)
    buf = np.empty(6)
    _fused.vexp(edge, out, buf, buf.view(np.int64), 6)
    assert out[:5].tolist() == [0.0, 0.0, np.inf, np.inf, 0.0] and np.isnan(out[5])
    edge = np.array([0.0, -1.0, np.inf, np.nan])
    _fused.vlog(edge, out, buf, buf.view(np.int64), 4)
    assert out[0] == -np.inf and np.isnan(out[1]) and out[2] == np.inf and np.isnan(out[3])


def test_fused_and_reference_fits_agree(five, monkeypatch):
    """Five iterations of the whole model, once with each path: the same objective to ~1e-10."""
    runs = []
    for fused in (False, True):
        monkeypatch.setattr(stationary, "FUSED", fused)
        runs.append(gphdm.GPHDM(2).fit(five, iterations=5, progress=False).history[-1]["objective"])
    assert runs[0] == pytest.approx(runs[1], rel=1e-9)


def test_a_non_descent_direction_is_counted_apart_from_failed_line_searches():
    """A preconditioner that points uphill: the optimizer steps along the gradient instead and counts it in
    nondescent_restarts; restarts (failed line searches, fit_info's too) stays 0."""

    class Uphill:
        def apply(self, q, s, y):
            return -q

    quad = lambda x: (float(0.5 * x @ x), x.clone(), None)
    opt = LBFGS(history=3)
    opt.preconditioner = Uphill()
    x0 = torch.ones(4, dtype=F64)
    opt.initialize(x0, *quad(x0)[:2])
    assert opt.step(quad).ok
    assert opt.state["nondescent_restarts"] == 1 and opt.state["restarts"] == 0
    assert float(opt.state["f"]) < 2.0


def test_the_preconditioners_jitter_is_recorded_apart_from_the_objectives():
    from gphdm.models.gp import cholesky_with_jitter, record_jitter, separate_jitter

    singular = torch.ones(3, 3, dtype=F64)
    with record_jitter() as outer:
        with separate_jitter() as inner:
            cholesky_with_jitter(singular, "test matrix")
        assert inner.count == 1 and outer.count == 0
        cholesky_with_jitter(singular, "test matrix")
    assert outer.count == 1


def test_fit_records_which_code_computed_the_gram_matrices(five, monkeypatch):
    from gphdm.cli.context import training_report

    m = gphdm.GPHDM(2).fit(five, iterations=2, progress=False)
    assert m.fit_info["gram"].startswith("fused CPU loops")
    assert not any("torch reference" in line for line in training_report(m))
    monkeypatch.setattr(stationary, "FUSED", False)
    m = gphdm.GPHDM(2).fit(five, iterations=2, progress=False)
    assert m.fit_info["gram"].startswith("torch reference")
    assert any(line.startswith("note: the Gram matrices were computed by the torch reference") for line in training_report(m))


def test_the_cli_prints_a_line_per_stage_when_there_are_several(five):
    from gphdm.cli.context import training_report

    m = gphdm.GPHDM(2).fit(five, iterations=2, progress=False)
    assert not any(line.startswith("stage ") for line in training_report(m))  # one stage: the headline says it
    second = dict(m.fit_info["stages"][0], stage="all points, again", converged=True, stop_reason="converged: test")
    m.fit_info = dict(m.fit_info, stages=[m.fit_info["stages"][0], second])
    lines = [line for line in training_report(m) if line.startswith("stage ")]
    assert len(lines) == 2 and lines[0].startswith("stage 1/2 (all points, ") and "NOT converged" in lines[0]
    assert lines[1].startswith("stage 2/2 (all points, again, ") and lines[1].endswith("converged: converged: test")


def test_a_continued_fit_keeps_the_preconditioners_jitter_record(five):
    """fit(None, ...) continues a fit: the counts of its record carry over, the preconditioner's jitter
    (kept apart from the objective's) included, and grow from there rather than restart at zero. (The
    optimizer's own counters, restarts and the like, live in its state, which the continued fit takes up.)"""
    model = gphdm.GPHDM(2)
    model.fit(five, max_iterations=3, progress=False)
    model.fit_info.update(preconditioner_jitter_count=3, preconditioner_max_jitter=1e-9)
    model.fit(None, max_iterations=5, progress=False)
    info = model.fit_info
    assert info["iterations"] == 5 and info["preconditioner_jitter_count"] >= 3, info
    assert info["preconditioner_max_jitter"] >= 1e-9, info


def test_a_step_accepted_without_the_curvature_condition_is_counted():
    """A line search whose budget ends after one trial that decreases enough but is too short for the strong
    Wolfe curvature condition accepts it and counts it (wolfe_curvature_unmet); with a budget, none."""
    quad = lambda x: (float(0.5 * x @ x), x.clone(), None)
    x0 = torch.ones(100, dtype=F64)  # first trial step 1 / |g|_1 = 0.01: x -> 0.99 x, |g.d| 99 > 0.9 x 100
    for budget, unmet in ((1, 1), (25, 0)):
        opt = LBFGS(history=3)
        opt.max_ls = budget
        opt.initialize(x0, *quad(x0)[:2])
        assert opt.step(quad).ok
        assert opt.state.get("wolfe_curvature_unmet", 0) == unmet, (budget, opt.state.get("wolfe_curvature_unmet"))
