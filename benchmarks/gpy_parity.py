"""Euclidean GPLVM objective and gradient: this project against GPy, same numbers, then the time.

One evaluation of the GPLVM log marginal likelihood sum_d log N(Y_d; 0, K_RBF(X) + sigma^2 I) and
its gradient with respect to the latents X and the hyperparameters (RBF variance and lengthscale,
noise variance), N = 1300, Dy = 24 (the first 1,300 samples of the built-in hand-grasp motions,
centered), Dx = 2 (PCA of Y, scaled to unit variance), at the same latent values and hyperparameters:

- this project: ``gphdm.kernels.RBFKernel`` + ``gphdm.models.gp.gaussian_log_likelihood``, autograd;
- GPy: ``GPy.models.GPLVM`` with an isotropic ``GPy.kern.RBF`` and its Gaussian likelihood; one
  evaluation is ``model._objective_grads(x)`` (what GPy's optimizers call per step: set the
  parameters, recompute the objective and all gradients).

GPy adds ``ExactGaussianInference.DEFAULT_JITTER`` (1e-8) to the diagonal with the noise; this side
adds the same, so that both compute the same function. First the numbers are checked equal (relative
difference <= 1e-8 for the objective and each gradient block, as max |a - b| / max |b|), then both are
timed interleaved (median of repeats) and the ratio reported. Target: this project no slower.

    python benchmarks/gpy_parity.py [--n 1300] [--device cpu] [--repeats 7] [--quick]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

from gphdm.kernels import RBFKernel  # noqa: E402
from gphdm.models.gp import gaussian_log_likelihood, with_noise  # noqa: E402

TOL = 1e-8


def problem(n: int, seed: int = 0):
    """(X [n, 2], Y [n, 24], lengthscale, variance, noise) as float64 numpy arrays / floats."""
    from gphdm.datasets import hand_grasps

    ds = hand_grasps(seed=seed, per_grasp=max(1, -(-n // 670)))
    Y = np.concatenate([np.asarray(t) for t in ds.trajectories])[:n]
    Y = Y - Y.mean(0)
    U, S, Vt = np.linalg.svd(Y, full_matrices=False)
    X = U[:, :2] * S[:2]
    X = X / X.std(0)
    var = float(Y.var(0).mean())
    return X, Y, 1.0, var, 1e-2 * var


class Ours:
    """This project's objective: value and gradients by autograd."""

    def __init__(self, X, Y, lengthscale, variance, noise, jitter, device):
        self.X = torch.tensor(X, dtype=torch.float64, device=device, requires_grad=True)
        self.Y = torch.tensor(Y, dtype=torch.float64, device=device)
        self.kernel = RBFKernel(2, lengthscale=lengthscale, outputscale=variance).to(device)
        self.noise = torch.tensor(noise, dtype=torch.float64, device=device, requires_grad=True)
        self.jitter = jitter

    def evaluate(self):
        self.X.grad = None
        self.noise.grad = None
        self.kernel.zero_grad(set_to_none=True)
        K = with_noise(self.kernel(self.X), self.noise + self.jitter)
        value = gaussian_log_likelihood(K, self.Y)
        value.backward()
        return value

    def numbers(self):
        v = float(self.evaluate().detach())
        l, s2 = float(self.kernel.lengthscale.detach()), float(self.kernel.outputscale.detach())
        # the kernel is parametrized by log l and log sigma^2: d/dtheta = (d/dlog theta) / theta
        return {"objective": np.array([v]), "X": self.X.grad.detach().cpu().numpy(),
                "variance": np.array([float(self.kernel.raw_outputscale.grad) / s2]),
                "lengthscale": np.array([float(self.kernel.raw_lengthscale.grad) / l]),
                "noise": np.array([float(self.noise.grad)])}


def gpy_model(X, Y, lengthscale, variance, noise):
    import GPy

    kern = GPy.kern.RBF(2, variance=variance, lengthscale=lengthscale, ARD=False)
    m = GPy.models.GPLVM(Y, 2, X=X.copy(), kernel=kern)
    m.likelihood.variance = noise
    return m


def gpy_numbers(m):
    x = m.optimizer_array.copy()
    m._objective_grads(x)
    return {"objective": np.array([float(m.log_likelihood())]), "X": np.array(m.X.gradient),
            "variance": np.array(m.kern.variance.gradient).reshape(1),
            "lengthscale": np.array(m.kern.lengthscale.gradient).reshape(1),
            "noise": np.array(m.likelihood.variance.gradient).reshape(1)}


def rel_diff(a, b) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def run(args) -> list[common.Report]:
    device = common.setup_run(args)
    n = 200 if args.quick and args.n is None else (args.n or 1300)
    reps = common.repeats(args, full=7, quick=1)
    rep = common.Report(f"GPy parity: Euclidean GPLVM objective + gradient, N = {n}, Dy = 24, Dx = 2")
    X, Y, l0, s2, noise = problem(n)
    try:
        import GPy
        from GPy.inference.latent_function_inference.exact_gaussian_inference import ExactGaussianInference
    except Exception as e:  # noqa: BLE001 - say exactly why
        rep.add(f"GPy is not usable here: {type(e).__name__}: {e}. Install it with `pip install GPy` "
                "(the `bench` extra).")
        rep.target("numbers equal to GPy's (1e-8 relative)", "GPy missing", None)
        return [rep]
    jitter = float(getattr(ExactGaussianInference, "DEFAULT_JITTER", 0.0))
    m = gpy_model(X, Y, l0, s2, noise)
    jitter = float(getattr(m.inference_method, "jitter", jitter))
    ours = Ours(X, Y, l0, s2, noise, jitter, device)
    a, b = ours.numbers(), gpy_numbers(m)
    rows, all_ok = [], True
    for key in ("objective", "X", "variance", "lengthscale", "noise"):
        d = rel_diff(a[key], b[key])
        ok = d <= TOL
        all_ok &= ok
        shown = f"{a[key][0]:.12g} / {b[key][0]:.12g}" if a[key].size == 1 else f"[{a[key].shape[0]} x {a[key].shape[1]}]"
        rows.append([{"objective": "log marginal likelihood", "X": "d/dX", "variance": "d/d sigma_f^2",
                      "lengthscale": "d/d lengthscale", "noise": "d/d sigma_n^2"}[key], shown, f"{d:.1e}",
                     "yes" if ok else "**NO**"])
    rep.table(["quantity", "ours / GPy", "relative difference", f"<= {TOL:g}"], rows,
              caption=f"Same X, Y, lengthscale {l0:g}, variance {s2:.4g}, noise {noise:.4g} "
                      f"(+ GPy's diagonal jitter {jitter:g} on both sides); GPy {GPy.__version__}.")
    x = m.optimizer_array.copy()
    t = common.interleaved({"ours": ours.evaluate, "gpy": lambda: m._objective_grads(x)}, repeats=reps, warmup=1,
                           device=device)
    ratio = common.paired_ratio(t["ours"], t["gpy"])
    rep.table(["implementation", "objective + gradient (median)", "min", "max"],
              [["this project (torch autograd)", common.fmt_s(t["ours"]["median"]), common.fmt_s(t["ours"]["min"]),
                common.fmt_s(t["ours"]["max"])],
               ["GPy GPLVM (_objective_grads)", common.fmt_s(t["gpy"]["median"]), common.fmt_s(t["gpy"]["min"]),
                common.fmt_s(t["gpy"]["max"])],
               ["ratio ours / GPy (median of paired ratios)", common.fmt_x(ratio), "", ""]],
              caption=f"Median of {reps} interleaved repeats.")
    rep.target("objective and gradients equal to GPy's (1e-8 relative)", "all equal" if all_ok else "differ", all_ok)
    rep.target("no slower than GPy (ours / GPy <= 1)", common.fmt_x(ratio), ratio <= 1.0)
    return [rep]


def parser():
    p = common.base_parser(__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=None, help="number of samples (default 1300; 200 with --quick)")
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    common.emit(run(args), args.device)


if __name__ == "__main__":
    main()
