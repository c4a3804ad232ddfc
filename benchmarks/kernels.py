"""Gram-matrix cost of the exact heat kernels on H^2 and H^3 (issue 'Foundation').

For N random Lorentz points (``Lorentz(D).random(N, scale=1.5)``, N = 1321 by default) it times
k(X, X) forward (no graph) and forward + backward (gradient with respect to the points, the
lengthscale and the outputscale, with a fixed random cotangent), H^2 and H^3 interleaved, and reports
the ratio H^2 / H^3 (target <= 2: the H^2 kernel has no closed form, it is a quadrature on a small
grid of distances and a spline). The Euclidean RBF on R^2 is timed alongside as a floor.

    python benchmarks/kernels.py [--n 1321] [--device cpu] [--repeats 7] [--quick] [--profile]
"""

from __future__ import annotations

import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

from gphdm.kernels import HeatKernel, RBFKernel  # noqa: E402
from gphdm.manifolds import Euclidean, Lorentz  # noqa: E402


def make_case(kind: str, n: int, device, seed: int = 0):
    """(kernel, points, cotangent) for kind in {'H2', 'H3', 'R2'}."""
    g = torch.Generator(device=device).manual_seed(seed)
    if kind == "R2":
        manifold, kernel = Euclidean(2), RBFKernel(2)
    else:
        D = int(kind[1:])
        manifold, kernel = Lorentz(D), HeatKernel(D)
    X = manifold.random(n, scale=1.5, generator=g, device=device)
    G = torch.randn(n, n, generator=g, dtype=X.dtype, device=device)
    return kernel.to(device), X, G


def forward_fn(kernel, X):
    def f():
        with torch.no_grad():
            return kernel(X)
    return f


def backward_fn(kernel, X, G):
    Xr = X.clone().requires_grad_(True)

    def f():
        kernel.zero_grad(set_to_none=True)
        Xr.grad = None
        K = kernel(Xr)
        (K * G).sum().backward()
        return Xr.grad
    return f


def run(args) -> list[common.Report]:
    device = common.setup_run(args)
    n = 200 if args.quick and args.n is None else (args.n or 1321)
    reps = common.repeats(args, full=7, quick=1)
    kinds = ["H2", "H3", "R2"]
    cases = {k: make_case(k, n, device) for k in kinds}
    fns = {}
    for k, (kern, X, G) in cases.items():
        fns[f"{k} fwd"] = forward_fn(kern, X)
        fns[f"{k} fwd+bwd"] = backward_fn(kern, X, G)
    t = common.interleaved(fns, repeats=reps, warmup=1, device=device)
    rep = common.Report(f"Kernels: Gram matrix of N = {n} random points (scale 1.5), float64")
    rows = []
    for k in kinds:
        f, b = t[f"{k} fwd"], t[f"{k} fwd+bwd"]
        name = {"H2": "heat kernel H^2 (quadrature + spline)", "H3": "heat kernel H^3 (closed form)",
                "R2": "RBF on R^2 (reference)"}[k]
        rows.append([name, common.fmt_s(f["median"]), common.fmt_s(b["median"]),
                     f"{common.fmt_s(f['min'])} / {common.fmt_s(f['max'])}",
                     f"{common.fmt_s(b['min'])} / {common.fmt_s(b['max'])}"])
    rep.table(["kernel", "forward (median)", "forward + backward (median)", "forward min / max",
               "fwd+bwd min / max"], rows,
              caption=f"Median of {reps} interleaved repeats; backward: gradient w.r.t. points, lengthscale, outputscale.")
    r_f = common.paired_ratio(t["H2 fwd"], t["H3 fwd"])
    r_b = common.paired_ratio(t["H2 fwd+bwd"], t["H3 fwd+bwd"])
    rep.table(["ratio", "forward", "forward + backward"],
              [["H^2 / H^3 (median of paired ratios)", common.fmt_x(r_f), common.fmt_x(r_b)],
               ["H^3 / RBF R^2", common.fmt_x(common.paired_ratio(t["H3 fwd"], t["R2 fwd"])),
                common.fmt_x(common.paired_ratio(t["H3 fwd+bwd"], t["R2 fwd+bwd"]))]])
    rep.target("H^2 / H^3 forward <= 2", common.fmt_x(r_f), r_f <= 2.0)
    rep.target("H^2 / H^3 forward + backward <= 2", common.fmt_x(r_b), r_b <= 2.0)
    if args.profile or (not args.quick and (r_f > 2.0 or r_b > 2.0)):
        kern, X, _ = cases["H2"]
        rep.table(*common.profile_table(forward_fn(kern, X)), caption="Where the H^2 forward time goes (torch.profiler, one call):")
        kern, X, _ = cases["H3"]
        rep.table(*common.profile_table(forward_fn(kern, X)), caption="... and the H^3 forward:")
        kern, X, G = cases["H2"]
        rep.table(*common.profile_table(backward_fn(kern, X, G), rows=10),
                  caption="H^2 forward + backward (torch.profiler, one call):")
        kern, X, G = cases["H3"]
        rep.table(*common.profile_table(backward_fn(kern, X, G), rows=10),
                  caption="H^3 forward + backward (torch.profiler, one call):")
    return [rep]


def parser():
    p = common.base_parser(__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=None, help="number of points (default 1321; 200 with --quick)")
    p.add_argument("--profile", action="store_true", help="also show where the forward time goes")
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    reports = run(args)
    common.emit(reports, args.device)


if __name__ == "__main__":
    main()
