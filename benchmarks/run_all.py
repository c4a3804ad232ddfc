"""Run every benchmark and print one report: a summary of all targets, then each benchmark's tables.

    python benchmarks/run_all.py [--quick] [--device cpu] [--threads N] [--only kernels training ...]
                                 [--fit-iterations 1000] [--out report.md]

``--quick`` runs each script's smallest configuration (a smoke run of a few minutes at most). A
benchmark that fails is reported with its error and the others still run.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

#: Module names, in the order they run (cheap first).
BENCHMARKS = ("kernels", "kernel_accuracy", "gpy_parity", "training", "predecessor", "scaling", "concurrency",
              "generation", "recognition", "sparse")


def module_argv(name: str, args) -> list[str]:
    argv = ["--device", args.device]
    if args.quick:
        argv.append("--quick")
    if args.threads is not None:
        argv += ["--threads", str(args.threads)]
    if args.repeats is not None:
        argv += ["--repeats", str(args.repeats)]
    if name == "scaling":
        argv += ["--gp", "both"]
    if name == "recognition" and args.quick:
        argv += ["--data", "builtin"]
    if name == "training":
        argv += ["--max-iterations", str(args.fit_iterations)] if args.fit_iterations else ["--no-fit"]
    return argv


def run_one(name: str, args):
    """(reports, seconds, error or None)."""
    t = time.perf_counter()
    try:
        mod = importlib.import_module(name)
        margs = mod.parser().parse_args(module_argv(name, args))
        reports = mod.run(margs)
        return reports, time.perf_counter() - t, None
    except SystemExit as e:  # a benchmark's own "cannot run" message
        return [], time.perf_counter() - t, f"exited: {e}"
    except Exception:  # noqa: BLE001 - keep going, report it
        return [], time.perf_counter() - t, traceback.format_exc(limit=6)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--repeats", type=int, default=None)
    p.add_argument("--fit-iterations", type=int, default=0, help="training.py's fits to convergence, capped at this many iterations (default 0: no fits; "
                        "they take tens of minutes)")
    p.add_argument("--only", nargs="+", choices=BENCHMARKS, default=None)
    p.add_argument("--out", default=None, help="also write the report (markdown) to this file")
    args = p.parse_args(argv)
    common.setup_run(argparse.Namespace(device=args.device, threads=args.threads))
    names = args.only or BENCHMARKS
    start = common.machine_line(args.device)
    sections, summary, failures = [], [], 0
    for name in names:
        print(f"[run_all] {name} ...", file=sys.stderr, flush=True)
        reports, secs, err = run_one(name, args)
        if err:
            failures += 1
            sections.append(f"## {name}: FAILED after {secs:.0f} s\n\n```\n{err}\n```\n")
            summary.append([name, "(benchmark failed)", "", "**FAILED**"])
            continue
        for r in reports:
            sections.append(r.markdown())
            summary += [[name, *t] for t in r.targets]
        sections.append(f"_{name}: {secs:.0f} s wall; {common.machine_line(args.device)}_\n")
        print(f"[run_all] {name} done in {secs:.0f} s", file=sys.stderr, flush=True)
    head = ["# gphdm benchmarks" + (" (quick)" if args.quick else ""), "",
            f"Command: `python benchmarks/run_all.py {' '.join(argv if argv is not None else sys.argv[1:])}`", "",
            f"Start: {start}", "",
            *(["Quick run: small sizes and one repeat, a smoke run; its verdicts say nothing about the targets, "
               "which are stated for the full sizes.", ""] if args.quick else []),
            "## Summary of targets", "",
            common.markdown_table(["benchmark", "target", "measured", "verdict"], summary), ""]
    text = "\n".join(head + sections + [f"End: {common.machine_line(args.device)}", ""])
    print(text)
    if args.out:
        Path(args.out).write_text(text)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
