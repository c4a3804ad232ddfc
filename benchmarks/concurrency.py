"""Several fits at once: K copies of the same fit in their own processes, against K fits back to back.

For each case, the fits run first one after another (K x the time of one alone, measured), then all K
at once; the table gives the batch's wall time over the back-to-back time (1.0: sharing the machine
costs nothing beyond the shared cores; K / cores would be perfect sharing when K > cores, since
the cores are the limit then). Cases: the predecessor GPHLVM (2-D, the 94 recorded poses, K = 2 and 4)
and a 2-D GPHDM on the built-in data (K = 2); 30 iterations each (``--iterations``), each process with
the library's own thread choice (fit()'s threads default), or ``--threads`` for all.

    python benchmarks/concurrency.py [--iterations 30] [--threads T] [--quick]
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

_FIT = r"""
import json, sys, time
spec = json.loads(sys.argv[1])
import torch, gphdm
from gphdm.datasets import hand_grasps, static_poses
if spec["threads"]:
    torch.set_num_threads(spec["threads"])
if spec["case"] == "poses":
    data = static_poses(spec["npz"], spec["csv"])
    model = gphdm.GPHDM(2, dynamics=False, stress_weight=5500.0)
else:
    data = hand_grasps(seed=0, per_grasp=spec["per_grasp"])
    model = gphdm.GPHDM(2)
t = time.perf_counter()
model.fit(data, max_iterations=spec["iterations"], ftol=0, gtol=0, progress=False)
print(json.dumps({"seconds": time.perf_counter() - t, "threads": model.fit_info["threads"]}))
"""


def _launch(spec):
    return subprocess.Popen([sys.executable, "-c", _FIT, json.dumps(spec)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=dict(os.environ))


def _wait(p):
    out, err = p.communicate()
    if p.returncode != 0:
        raise RuntimeError(f"a fit failed:\n{err[-2000:]}")
    return json.loads(out.strip().splitlines()[-1])


def run_case(spec, K: int) -> dict:
    t = time.perf_counter()
    alone = [_wait(_launch(spec)) for _ in range(K)]
    back_to_back = time.perf_counter() - t
    t = time.perf_counter()
    procs = [_launch(spec) for _ in range(K)]
    together = [_wait(p) for p in procs]
    batch = time.perf_counter() - t
    return {"K": K, "back_to_back": back_to_back, "batch": batch, "ratio": batch / back_to_back,
            "fit_alone": sum(a["seconds"] for a in alone) / K, "fit_together": sum(a["seconds"] for a in together) / K,
            "threads": alone[0]["threads"]}


def run(args) -> list[common.Report]:
    common.setup_run(argparse_namespace(args))
    iterations = args.iterations or (3 if args.quick else 30)
    cases = []
    folder = common.HAND_GRASPS_DIR
    if (folder / "grasp_dataset.npz").exists():
        poses = {"case": "poses", "npz": str(folder / "grasp_dataset.npz"), "csv": str(folder / "hand_grasps_closure.csv")}
        cases += [("GPHLVM 2-D, 94 recorded poses", poses, K) for K in ((2,) if args.quick else (2, 4))]
    cases.append(("GPHDM 2-D, built-in data" + (" (one motion per grasp)" if args.quick else ""),
                  {"case": "builtin", "per_grasp": 1 if args.quick else 2}, 2))
    rows = []
    for name, spec, K in cases:
        spec = dict(spec, iterations=iterations, threads=args.threads or 0)
        r = run_case(spec, K)
        rows.append([name, K, r["threads"], common.fmt_s(r["back_to_back"]), common.fmt_s(r["batch"]),
                     f"{r['ratio']:.2f}", common.fmt_s(r["fit_alone"]), common.fmt_s(r["fit_together"])])
        print(f"[concurrency] {name} K={K}: {r['ratio']:.2f}", file=sys.stderr, flush=True)
    rep = common.Report(f"Concurrency: K fits at once against K fits back to back ({iterations} iterations each)")
    rep.table(["fit", "K", "threads per fit", "back to back (wall)", "all at once (wall)", "at once / back to back",
               "one fit alone", "one fit among K"], rows,
              caption=f"{os.cpu_count()} cores; each fit in its own Python process (start-up included in the batch "
                      "times); threads: fit()'s choice unless --threads.")
    two = [r for r, (_, _, K) in zip(rows, cases) if K == 2]
    worst = max(float(r[5]) for r in two) if two else float("nan")
    rep.target("two fits at once <= 1.25x back to back", f"{worst:.2f}x", worst <= 1.25)
    return [rep]


def argparse_namespace(args):
    import argparse

    return argparse.Namespace(device="cpu", threads=None)  # the parent process computes nothing


def parser():
    p = common.base_parser(__doc__.splitlines()[0])
    p.add_argument("--iterations", type=int, default=None, help="iterations of each fit (default 30; 3 with --quick)")
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    common.emit(run(args), "cpu")


if __name__ == "__main__":
    main()
