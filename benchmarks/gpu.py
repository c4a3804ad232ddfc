"""The same GPHDM evaluations on the GPU (float64 CUDA) beside the CPU: exact at N = 1,346 and 10,000, sparse
(M = 256) at 100,000 (issue "Past the exact GP", item 4).

    python benchmarks/gpu.py [--threads 2] [--cpu-sizes ...] [--gpu-sizes ...]

One evaluation = the MAP objective and its gradient in every parameter (one L-BFGS evaluation of ``fit``),
median after a warm-up. On ``cuda`` the Gram matrices run through torch (the fused numba loops are
CPU-only). Without a CUDA device the GPU column says so and only the CPU runs (the project builds, tests and
runs without one). ``--cpu-sizes`` defaults to the configurations a 2-core machine finishes in minutes
(the exact GP at 10,000 points takes minutes per evaluation there: add ``exact:10000`` to run it).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402
from training import evaluation_fn, make_model  # noqa: E402

GPU_CONFIGS = ("exact:1346", "exact:10000", "sparse:100000")
CPU_CONFIGS = ("exact:1346", "sparse:100000")
QUICK = ("exact:120", "sparse:400")
INDUCING = 256


def parser():
    p = common.base_parser(__doc__.splitlines()[0])
    p.add_argument("--gpu-sizes", nargs="+", default=None, help="GP:N configurations on cuda (default: " + " ".join(GPU_CONFIGS) + ")")
    p.add_argument("--cpu-sizes", nargs="+", default=None, help="GP:N configurations on the CPU (default: " + " ".join(CPU_CONFIGS) + ")")
    p.add_argument("--inducing", type=int, default=INDUCING, help="inducing points of the sparse runs (default 256)")
    return p


def _config(text: str):
    gp, _, n = text.partition(":")
    if gp not in ("exact", "sparse") or not n.isdigit():
        raise SystemExit(f"bad configuration {text!r}: expected exact:N or sparse:N")
    return gp, int(n)


def measure(gp: str, n: int, device, inducing: int, repeats: int) -> dict:
    import torch

    dataset = common.hand_grasps_n(n)
    model, setup_s = make_model(dataset, 2, device, gp=gp, inducing=inducing if gp == "sparse" else None)
    ev = evaluation_fn(model)
    if torch.device(device).type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    t = common.time_median(ev, repeats=repeats, warmup=1, device=device)
    peak = torch.cuda.max_memory_allocated(device) if torch.device(device).type == "cuda" else float("nan")
    return {"N": common.n_points(dataset), "s": t["median"], "setup": setup_s, "peak": peak}


def run(args) -> list[common.Report]:
    import torch

    common.setup_run(args)
    rep = common.Report("GPU beside CPU: one GPHDM(2) evaluation, exact and sparse")
    gpu = torch.cuda.is_available()
    cpu_cfg = [_config(c) for c in (args.cpu_sizes or (QUICK if args.quick else CPU_CONFIGS))]
    gpu_cfg = [_config(c) for c in (args.gpu_sizes or (QUICK if args.quick else GPU_CONFIGS))]
    repeats = args.repeats or (1 if args.quick else 3)
    results = {}
    for gp, n in cpu_cfg:
        results[(gp, n, "cpu")] = measure(gp, n, "cpu", args.inducing, repeats)
        print(f"[gpu] cpu {gp} N={n}: {common.fmt_s(results[(gp, n, 'cpu')]['s'])}", file=sys.stderr, flush=True)
    if gpu:
        for gp, n in gpu_cfg:
            results[(gp, n, "cuda")] = measure(gp, n, "cuda", args.inducing, repeats)
            print(f"[gpu] cuda {gp} N={n}: {common.fmt_s(results[(gp, n, 'cuda')]['s'])}", file=sys.stderr, flush=True)
    rows = []
    for gp, n in dict.fromkeys(cpu_cfg + gpu_cfg):
        c, g = results.get((gp, n, "cpu")), results.get((gp, n, "cuda"))
        label = gp if gp == "exact" else f"sparse M={args.inducing}"
        rows.append([label, (c or g or {"N": n})["N"], common.fmt_s(c["s"]) if c else "not run",
                     common.fmt_s(g["s"]) if g else ("not run" if gpu else "no CUDA device"),
                     common.fmt_x(c["s"] / g["s"]) if c and g else "-",
                     common.fmt_bytes(g["peak"]) if g else "-"])
    rep.table(["GP", "N", "CPU (wall)", "GPU (wall)", "CPU / GPU", "GPU peak allocated"], rows,
              caption="Medians after one warm-up call; the CPU uses the fused numba Gram loops, the GPU torch's "
                      f"reference path. {'' if gpu else 'No CUDA device here: CPU only.'}")
    if gpu:
        key = ("sparse", 100000, "cuda")
        if key in results:
            rep.target("sparse M=256 at N = 100,000 on the GPU: one evaluation measured", common.fmt_s(results[key]["s"]), True)
    else:
        rep.target("a CUDA device to run on", "none on this machine", None)
    return [rep]


def main(argv=None):
    args = parser().parse_args(argv)
    t = time.perf_counter()
    common.emit(run(args), args.device)
    print(f"[gpu] {time.perf_counter() - t:.0f} s in all", file=sys.stderr)


if __name__ == "__main__":
    main()
