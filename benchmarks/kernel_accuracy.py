"""Accuracy and cost of H^2 heat-kernel Gram matrices: this project against Monte-Carlo estimators.

N points in the Poincare disk (``Lorentz(2).random(N, scale=1.5)`` mapped to the disk, N = 1321 by
default), lengthscale l = 1 (``--lengthscale``). Methods:

- this project: ``gphdm.kernels.HeatKernel(2)`` (deterministic quadrature + spline);
- the paper's estimator (Jaquier et al. 2024, GPHLVM), written here from its formula, in torch
  complex128 and differentiable in the points: b_l ~ U(S^1), s_l = |N(0, 1)| / l, weights
  w_l = s_l tanh(pi s_l), features phi_l(x) = exp((1 + 2 i s_l) <x, b_l>) with
  <x, b> = 1/2 log((1 - |x|^2) / |x - b|^2); K = Re(sum_l w_l phi_l(x) conj(phi_l(z))), scaled to a
  unit diagonal; 1,000 and 10,000 random features, drawn anew at every call (as the paper's code);
- GeometricKernels' heat kernel (``MaternGeometricKernel`` with nu = inf on its ``Hyperbolic(2)``,
  torch backend): also a random-feature estimator (rejection-sampled spectral density), 1,000 features.

Reference: the normalized kernel k(rho) = I(rho) / I(0), I(rho) = int_rho^inf s exp(-s^2 / 2l^2) /
sqrt(cosh s - cosh rho) ds, by ``scipy.integrate.quad`` (algebraic weight (s - rho)^-1/2, relative
tolerance 1e-13) on a 1-D grid of rho (step 0.005), interpolated by a quintic spline; the spline is
checked against direct quad at a random subsample of pairs (its error is printed; it must be far
below the errors it is used to measure).

Reported: max and RMS error over all N^2 pairs, run-to-run spread (RMS over the pairs of the std of
each entry over 5 calls), forward and forward + backward time (gradient w.r.t. the disk points and
the lengthscale). Targets: our error >= 1,000x lower than MC-1000, and >= 5x faster (forward + backward).

    python benchmarks/kernel_accuracy.py [--n 1321] [--lengthscale 1.0] [--device cpu] [--quick]
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

from gphdm.kernels import HeatKernel  # noqa: E402
from gphdm.manifolds import Lorentz  # noqa: E402


# -- reference ----------------------------------------------------------------------------------
def h2_integral(rho: float, l: float) -> float:
    """I(rho) = int_rho^inf s exp(-s^2/2l^2) / sqrt(cosh s - cosh rho) ds, QUADPACK with weight (s-rho)^-1/2."""
    from scipy.integrate import quad

    def f(s):
        d = s - rho
        # (cosh s - cosh rho) / (s - rho) = 2 sinh((s + rho)/2) sinh((s - rho)/2) / (s - rho), finite at s = rho
        if d <= 0.0:
            den = math.sinh(rho) if rho > 0 else 0.0
        else:
            den = 2.0 * math.sinh(0.5 * (s + rho)) * math.sinh(0.5 * d) / d
        if den <= 0.0:  # rho = 0 and s = 0: s / sqrt(den) -> sqrt(2 s) -> 0
            return 0.0
        return s * math.exp(-s * s / (2.0 * l * l)) / math.sqrt(den)

    v, _ = quad(f, rho, rho + 40.0 * l + 40.0, weight="alg", wvar=(-0.5, 0.0), epsabs=0.0, epsrel=1e-13,
                limit=1000)
    return v


class Reference:
    """k(rho) / k(0) by quad on a grid of rho, interpolated by a quintic spline."""

    def __init__(self, l: float, rho_max: float, step: float = 0.005):
        from scipy.interpolate import make_interp_spline

        self.l = float(l)
        self.i0 = h2_integral(0.0, self.l)
        n = int(math.ceil(rho_max / step)) + 6
        self.grid = np.arange(n) * step
        self.values = np.array([h2_integral(r, self.l) for r in self.grid]) / self.i0
        self.spline = make_interp_spline(self.grid, self.values, k=5)

    def direct(self, rho: np.ndarray) -> np.ndarray:
        return np.array([h2_integral(float(r), self.l) for r in rho]) / self.i0

    def __call__(self, rho: np.ndarray) -> np.ndarray:
        return self.spline(rho)


# -- the paper's Monte-Carlo estimator ----------------------------------------------------------
def mc_features(p: torch.Tensor, lengthscale: torch.Tensor, n_features: int, generator: torch.Generator):
    """sqrt(w_l) phi_l(x) for disk points p [N, 2]: [N, L] complex128, differentiable in p and l."""
    dev, dt = p.device, p.dtype
    theta = 2.0 * math.pi * torch.rand(n_features, generator=generator, dtype=dt, device=dev)
    b = torch.stack([torch.cos(theta), torch.sin(theta)], dim=-1)  # [L, 2] uniform on S^1
    s = torch.randn(n_features, generator=generator, dtype=dt, device=dev).abs() / lengthscale  # [L]
    w = s * torch.tanh(math.pi * s)
    n2 = (p * p).sum(-1, keepdim=True)  # [N, 1]
    d2 = n2 - 2.0 * p @ b.T + 1.0  # |x - b|^2, |b| = 1: [N, L]
    xb = 0.5 * (torch.log1p(-n2) - torch.log(d2))  # <x, b>
    expo = torch.complex(xb, 2.0 * s * xb)  # (1 + 2 i s) <x, b>
    return torch.exp(expo) * torch.sqrt(w).to(torch.complex128)


def mc_gram(p: torch.Tensor, lengthscale: torch.Tensor, n_features: int, generator: torch.Generator):
    """Re(sum_l w_l phi_l(x) conj(phi_l(z))) with a unit diagonal (the paper's H^2 kernel estimator)."""
    phi = mc_features(p, lengthscale, n_features, generator)
    K = (phi @ phi.conj().T).real
    d = torch.sqrt(K.diagonal())
    return K / d[:, None] / d[None, :]


# -- GeometricKernels ------------------------------------------------------------------------------
def geometric_kernels_factory(n_features: int):
    """A function (X_lorentz, lengthscale, generator) -> K, or (None, reason) when unusable."""
    try:
        import numpy as _np

        shim = False
        if not hasattr(_np, "trapz"):
            # geomstats (a dependency of geometric-kernels) still imports numpy.trapz, removed in
            # NumPy 2.4 (renamed numpy.trapezoid in 2.0); the alias is for that import only.
            _np.trapz = _np.trapezoid
            shim = True
        import logging

        logging.getLogger("geometric_kernels").setLevel(logging.WARNING)
        import geometric_kernels.torch  # noqa: F401  (registers the torch backend)
        from geometric_kernels.kernels import MaternGeometricKernel
        from geometric_kernels.spaces import Hyperbolic

    except Exception as e:  # noqa: BLE001 - report exactly why
        return None, f"geometric-kernels not usable: {type(e).__name__}: {e}"
    from importlib.metadata import version as _version

    version = _version("geometric-kernels")
    space = Hyperbolic(dim=2)

    def gram(X, lengthscale, generator):
        kernel = MaternGeometricKernel(space, num=n_features, key=generator, normalize=True)
        params = {"nu": torch.tensor([float("inf")], dtype=X.dtype, device=X.device),
                  "lengthscale": lengthscale.reshape(1)}
        return kernel.K(params, X)

    note = f"geometric-kernels {version}" + (" (with numpy.trapz aliased to numpy.trapezoid for geomstats)" if shim else "")
    return gram, note


# -- the benchmark ---------------------------------------------------------------------------------
def run(args) -> list[common.Report]:
    device = common.setup_run(args)
    n = 150 if args.quick and args.n is None else (args.n or 1321)
    reps = common.repeats(args, full=5, quick=1)
    spread_runs = 2 if args.quick else 5
    l0 = float(args.lengthscale)
    g = torch.Generator(device=device).manual_seed(args.seed)
    X = Lorentz(2).random(n, scale=1.5, generator=g, device=device)
    manifold = Lorentz(2)
    P = manifold.to_poincare(X)  # disk points, the common input of every method
    with torch.no_grad():
        rho = manifold.dist(X, X).cpu().numpy()
    ref = Reference(l0, float(rho.max()) + 0.01, step=0.02 if args.quick else 0.005)
    K_ref = ref(rho)
    # check the reference's interpolation against direct quad at a subsample of pairs
    rng = np.random.default_rng(1)
    idx = rng.integers(0, n, size=(60 if args.quick else 2000, 2))
    sub_rho = rho[idx[:, 0], idx[:, 1]]
    interp_err = float(np.max(np.abs(ref(sub_rho) - ref.direct(sub_rho))))

    ours = HeatKernel(2, lengthscale=l0).to(device)

    def our_gram(P_in, l_in, gen):
        # l_in is the lengthscale tensor; ours is parametrized by log l (raw_lengthscale)
        return ours(manifold.from_poincare(P_in))

    methods = {"this project (HeatKernel(2))": (our_gram, "deterministic")}
    feature_counts = args.mc_features or ([200] if args.quick else [1000, 10000])
    for L in feature_counts:
        methods[f"paper MC, {L:,} features"] = (lambda P_in, l_in, gen, L=L: mc_gram(P_in, l_in, L, gen), "random")
    gk_counts = [] if args.no_geometric_kernels else (args.gk_features or ([200] if args.quick else [1000]))
    gk_note = None
    for L in gk_counts:
        gram, note = geometric_kernels_factory(L)
        gk_note = note
        if gram is not None:
            methods[f"GeometricKernels heat, {L:,} features"] = (
                lambda P_in, l_in, gen, gram=gram: gram(manifold.from_poincare(P_in), l_in, gen), "random")

    l_param = torch.tensor(l0, dtype=torch.float64, device=device)
    rows, stats = [], {}
    for name, (fn, kind) in methods.items():
        gens = [torch.Generator(device=device).manual_seed(1000 + r) for r in range(spread_runs)]
        with torch.no_grad():
            Ks = [fn(P, l_param, gen).cpu().numpy() for gen in gens]
        err = Ks[0] - K_ref
        max_err = float(np.max(np.abs(err)))
        rms_err = float(np.sqrt(np.mean(err * err)))
        # differences from the first run (exactly 0 for a deterministic method), then the per-entry std
        dev = np.stack(Ks) - Ks[0]
        spread = float(np.sqrt(np.mean(np.var(dev, axis=0)))) if len(Ks) > 1 else float("nan")
        gen = torch.Generator(device=device).manual_seed(7)

        def fwd(fn=fn, gen=gen):
            with torch.no_grad():
                return fn(P, l_param, gen)

        Pr = P.clone().requires_grad_(True)
        lr_ = l_param.clone().requires_grad_(True)
        Gc = torch.randn(n, n, generator=torch.Generator(device=device).manual_seed(3), dtype=torch.float64,
                         device=device)

        def fb(fn=fn, gen=gen):
            Pr.grad = None
            lr_.grad = None
            ours.zero_grad(set_to_none=True)
            (fn(Pr, lr_, gen) * Gc).sum().backward()

        t = common.interleaved({"fwd": fwd, "fb": fb}, repeats=reps, warmup=1, device=device)
        stats[name] = {"max": max_err, "rms": rms_err, "spread": spread, "fwd": t["fwd"]["median"],
                       "fb": t["fb"]["median"]}
        rows.append([name, f"{max_err:.2e}", f"{rms_err:.2e}", "0 (deterministic)" if kind == "deterministic"
                     and spread == 0.0 else f"{spread:.2e}", common.fmt_s(t["fwd"]["median"]),
                     common.fmt_s(t["fb"]["median"])])

    rep = common.Report(f"Kernel accuracy: H^2 heat kernel, N = {n} disk points, lengthscale {l0:g}")
    rep.table(["method", "max error", "RMS error", "run-to-run spread (RMS std, "
               f"{spread_runs} runs)", "forward", "forward + backward"], rows,
              caption=(f"Errors against scipy quad over all {n * n:,} pairs (normalized kernels, k(0) = 1); "
                       f"times: median of {reps} repeats; backward w.r.t. the disk points and the lengthscale."))
    rep.add(f"Reference check: quintic spline of quad (grid step {ref.grid[1]:.3g}, rho <= {ref.grid[-1]:.3g}) "
            f"vs direct quad at {len(sub_rho)} random pairs: max difference {interp_err:.1e}. "
            f"Max distance between the points: {rho.max():.3g}.")
    if gk_note:
        rep.add(f"GeometricKernels: {gk_note}.")
    ours_s = stats["this project (HeatKernel(2))"]
    mc_key = next(k for k in stats if k.startswith("paper MC"))
    mc = stats[mc_key]
    acc_ratio = mc["max"] / max(ours_s["max"], 1e-300)
    rms_ratio = mc["rms"] / max(ours_s["rms"], 1e-300)
    speed = mc["fb"] / ours_s["fb"]
    rep.table(["comparison with " + mc_key, "value"],
              [["max error ratio (MC / ours)", f"{acc_ratio:.3g}"], ["RMS error ratio (MC / ours)", f"{rms_ratio:.3g}"],
               ["forward speed-up", common.fmt_x(mc["fwd"] / ours_s["fwd"])],
               ["forward + backward speed-up", common.fmt_x(speed)]])
    rep.target(f"error >= 1000x lower than {mc_key} (max error)", f"{acc_ratio:.3g}x", acc_ratio >= 1000)
    rep.target(f">= 5x faster than {mc_key} (forward + backward)", common.fmt_x(speed), speed >= 5)
    return [rep]


def parser():
    p = common.base_parser(__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=None, help="number of points (default 1321; 150 with --quick)")
    p.add_argument("--lengthscale", type=float, default=1.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--mc-features", type=int, nargs="+", default=None,
                   help="feature counts of the paper's estimator (default 1000 10000; 200 with --quick)")
    p.add_argument("--gk-features", type=int, nargs="+", default=None,
                   help="feature counts of GeometricKernels' estimator (default 1000; 200 with --quick)")
    p.add_argument("--no-geometric-kernels", action="store_true", help="leave GeometricKernels out")
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    common.emit(run(args), args.device)


if __name__ == "__main__":
    main()
