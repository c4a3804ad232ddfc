"""Shared helpers of the benchmark scripts: arguments, timing, peak memory, tables, data paths.

Timing rules (the machine is small and shared, so absolute times drift with its load):

- every figure is the median of several repeats after a warm-up call;
- quantities that are compared are measured in the same run, interleaved round-robin
  (:func:`interleaved`), so that a change of load hits both sides alike, and reported as ratios;
- the load average (``uptime``) is printed with every result (:func:`machine_line`).

Peak memory on the CPU is the process's resident-set high-water mark (``VmHWM``), reset before the
measured call through ``/proc/self/clear_refs`` (Linux); torch's tensors do not go through Python's
allocator, so ``tracemalloc`` would not see them. Where the reset is not possible the figure is
``resource.getrusage``'s lifetime peak and is marked as such. On CUDA it is
``torch.cuda.max_memory_allocated`` after ``reset_peak_memory_stats``.
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Callable, Iterable, Sequence



def _threads_from_argv(argv) -> str | None:
    for i, a in enumerate(argv):
        if a == "--threads" and i + 1 < len(argv):
            return argv[i + 1]
        if a.startswith("--threads="):
            return a.split("=", 1)[1]
    return None


# --threads must reach the BLAS libraries before they start (numpy/scipy's OpenBLAS, torch's OpenMP):
# with their default of one thread per core, a second, busy process on this 2-core machine makes their
# spinning worker threads wait on each other (a 200 x 200 LAPACK potri took 0.7 s instead of 1 ms here).
_THREADS = _threads_from_argv(sys.argv)
if _THREADS is not None and _THREADS.isdigit():
    for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[_var] = _THREADS

import torch  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
#: The shared data folder beside the checkout (never copied into the project).
HAND_GRASPS_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "hand_grasps"


# -- arguments ------------------------------------------------------------------------------------
def base_parser(description: str) -> argparse.ArgumentParser:
    """The arguments every benchmark takes: --device, --quick, --repeats, --threads."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--device", default="cpu", help="torch device for every tensor (default cpu)")
    p.add_argument("--quick", action="store_true", help="small sizes and few repeats (a smoke run)")
    p.add_argument("--repeats", type=int, default=None, help="timed repeats per figure (median taken)")
    p.add_argument("--threads", type=int, default=None,
                   help="torch intra-op threads (default: torch's own choice, usually the core count)")
    return p


def setup_run(args) -> torch.device:
    """Apply --threads, check --device, and return the device."""
    if args.threads is not None:
        torch.set_num_threads(int(args.threads))
        try:  # also when imported (run_all, tests) after numpy's BLAS has started
            from threadpoolctl import threadpool_limits

            threadpool_limits(int(args.threads))
        except ImportError:
            pass
    device = torch.device(args.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise SystemExit(f"--device {args.device}: CUDA is not available in this torch build")
    torch.zeros(1, device=device)  # fail early on a wrong device string
    return device


def repeats(args, full: int, quick: int = 1) -> int:
    """--repeats if given, else ``quick`` with --quick, else ``full``."""
    if getattr(args, "repeats", None):
        return int(args.repeats)
    return quick if args.quick else full


# -- timing ---------------------------------------------------------------------------------------
def sync(device) -> None:
    """Wait for queued device work (CUDA kernels are asynchronous)."""
    device = torch.device(device)
    if device.type == "cuda":
        torch.cuda.synchronize(device)


_LAST_CPU = [0.0]


def time_once(fn: Callable[[], object], device="cpu") -> float:
    """Wall-clock seconds of one call of ``fn`` (its process CPU time is left in :func:`last_cpu_time`)."""
    sync(device)
    c = time.process_time()
    t = time.perf_counter()
    fn()
    sync(device)
    wall = time.perf_counter() - t
    _LAST_CPU[0] = time.process_time() - c
    return wall


def last_cpu_time() -> float:
    """Process CPU seconds (all threads) of the last :func:`time_once` call.

    With one thread this is the work itself, nearly independent of the machine's load (which only
    stretches the wall time); with several threads it also counts their spinning.
    """
    return _LAST_CPU[0]


def time_median(fn: Callable[[], object], repeats: int = 5, warmup: int = 1, device="cpu") -> dict:
    """Median (and min, max, all) wall-clock seconds of ``fn`` over ``repeats`` calls after ``warmup``."""
    for _ in range(warmup):
        fn()
    times, cpu = [], []
    for _ in range(max(1, repeats)):
        times.append(time_once(fn, device))
        cpu.append(last_cpu_time())
    return summarize(times, cpu)


def interleaved(fns: dict[str, Callable[[], object]], repeats: int = 5, warmup: int = 1, device="cpu") -> dict:
    """Time several functions round-robin (A B C A B C ...), so that load changes affect all alike.

    Returns {name: summary} (see :func:`summarize`).
    """
    for _ in range(warmup):
        for fn in fns.values():
            fn()
    times = {k: [] for k in fns}
    cpu = {k: [] for k in fns}
    for _ in range(max(1, repeats)):
        for k, fn in fns.items():
            times[k].append(time_once(fn, device))
            cpu[k].append(last_cpu_time())
    return {k: summarize(v, cpu[k]) for k, v in times.items()}


def summarize(times: Sequence[float], cpu: Sequence[float] | None = None) -> dict:
    """Median, min, max and all of wall times (and the median and all of process CPU times, if given)."""
    times = list(times)
    out = {"median": statistics.median(times), "min": min(times), "max": max(times), "n": len(times),
           "all": times}
    if cpu:
        out["cpu_median"] = statistics.median(cpu)
        out["cpu_all"] = list(cpu)
    return out


def paired_ratio(a: dict, b: dict, key: str = "all") -> float:
    """Median of the per-repeat ratios a_i / b_i of two interleaved timings (robust to load drift).

    ``key="cpu_all"`` takes the ratio of process CPU times instead of wall times.
    """
    ra = [x / y for x, y in zip(a.get(key, []), b.get(key, [])) if y > 0]
    return statistics.median(ra) if ra else float("nan")


# -- memory ---------------------------------------------------------------------------------------
def _status_kb(field: str) -> int | None:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def _reset_hwm() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def peak_memory(fn: Callable[[], object], device="cpu") -> dict:
    """Run ``fn`` once and return its peak memory: {"peak_bytes", "delta_bytes", "kind", "result"}.

    CPU: peak resident set during the call (VmHWM after a reset) and its rise over the resident set
    before the call. CUDA: peak allocated bytes and its rise over the bytes allocated before.
    """
    device = torch.device(device)
    gc.collect()
    if device.type == "cuda":
        sync(device)
        torch.cuda.reset_peak_memory_stats(device)
        before = torch.cuda.memory_allocated(device)
        out = fn()
        sync(device)
        peak = torch.cuda.max_memory_allocated(device)
        return {"peak_bytes": peak, "delta_bytes": peak - before, "kind": "cuda allocated", "result": out}
    before = _status_kb("VmRSS")
    if before is not None and _reset_hwm():
        out = fn()
        peak = _status_kb("VmHWM")
        return {"peak_bytes": peak * 1024, "delta_bytes": (peak - before) * 1024, "kind": "RSS", "result": out}
    import resource

    out = fn()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return {"peak_bytes": peak, "delta_bytes": float("nan"), "kind": "lifetime max RSS", "result": out}


# -- formatting -----------------------------------------------------------------------------------
def fmt_s(seconds: float) -> str:
    """Seconds with a unit that keeps 3 significant digits."""
    if seconds is None or not math.isfinite(seconds):
        return "n/a"
    if seconds >= 1.0:
        return f"{seconds:.3g} s"
    if seconds >= 1e-3:
        return f"{seconds * 1e3:.3g} ms"
    return f"{seconds * 1e6:.3g} us"


def fmt_bytes(n: float) -> str:
    if n is None or not math.isfinite(n):
        return "n/a"
    for unit, size in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if abs(n) >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} B"


def fmt_x(r: float) -> str:
    return "n/a" if r is None or not math.isfinite(r) else f"{r:.3g}x"


def fmt_g(v: float, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return f"{v:.{digits}g}"


def verdict(ok: bool | None) -> str:
    return "n/a" if ok is None else ("met" if ok else "**MISSED**")


def markdown_table(headers: Sequence[str], rows: Iterable[Sequence[object]]) -> str:
    """A GitHub markdown table."""
    rows = [[str(c) for c in r] for r in rows]
    out = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


class Report:
    """Sections of one benchmark: a title and markdown blocks (tables, notes)."""

    def __init__(self, title: str):
        self.title = title
        self.blocks: list[str] = []
        self.targets: list[tuple[str, str, str]] = []  # (target, measured, verdict)

    def add(self, text: str) -> None:
        self.blocks.append(text)

    def table(self, headers, rows, caption: str | None = None) -> None:
        if caption:
            self.blocks.append(caption)
        self.blocks.append(markdown_table(headers, rows))

    def target(self, what: str, measured: str, ok: bool | None) -> None:
        self.targets.append((what, measured, verdict(ok)))

    def markdown(self, level: int = 2) -> str:
        parts = ["#" * level + " " + self.title, ""]
        for b in self.blocks:
            parts += [b, ""]
        if self.targets:
            parts += ["Targets:", "", markdown_table(["target", "measured", "verdict"], self.targets), ""]
        return "\n".join(parts)


def load_average() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def blas_threads() -> str:
    """Threads of the BLAS/OpenMP libraries loaded in this process (threadpoolctl, when installed)."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return "BLAS threads: threadpoolctl not installed"
    libs = sorted({f"{i.get('internal_api', '?')}={i.get('num_threads', '?')}" for i in threadpool_info()})
    return "BLAS/OpenMP threads: " + (", ".join(libs) or "none loaded")


def machine_line(device) -> str:
    """One line: host, cores, torch threads, versions, load average (1, 5, 15 min)."""
    return (f"Machine: {platform.node()}, {os.cpu_count()} cores, torch {torch.__version__} "
            f"({torch.get_num_threads()} threads; {blas_threads()}), Python {platform.python_version()}, "
            f"device {device}; load average {load_average()} (1/5/15 min) at {time.strftime('%Y-%m-%d %H:%M:%S')}")


def emit(reports: Sequence[Report] | Report, device) -> str:
    """Print the reports (markdown) with the machine line; return the text."""
    if isinstance(reports, Report):
        reports = [reports]
    text = "\n".join(r.markdown() for r in reports) + "\n" + machine_line(device) + "\n"
    print(text)
    sys.stdout.flush()
    return text


# -- data -----------------------------------------------------------------------------------------
def require_hand_grasps_dir() -> Path:
    if not (HAND_GRASPS_DIR / "grasp_dataset.npz").exists():
        raise SystemExit(f"shared data folder missing: {HAND_GRASPS_DIR} (it lies beside the checkout)")
    return HAND_GRASPS_DIR


def subset_dataset(dataset, n_points: int):
    """The first trajectories of ``dataset``, taken round-robin over grasp types, until >= n_points samples.

    Round-robin keeps every grasp type present as long as possible (the stress term keeps its shape).
    """
    from gphdm.datasets import Dataset

    order, by_end = [], {}
    for i, e in enumerate(dataset.end_nodes):
        by_end.setdefault(e, []).append(i)
    queues = list(by_end.values())
    while any(queues):
        for q in queues:
            if q:
                order.append(q.pop(0))
    picked, total = [], 0
    for i in order:
        if total >= n_points:
            break
        picked.append(i)
        total += int(dataset.trajectories[i].shape[0])
    picked.sort()
    return Dataset([dataset.trajectories[i] for i in picked], [dataset.start_nodes[i] for i in picked],
                   [dataset.end_nodes[i] for i in picked], dataset.taxonomy, list(dataset.joint_names),
                   name=f"{getattr(dataset, 'name', 'dataset')} (first {len(picked)} trajectories)")


def hand_grasps_n(n_points: int, seed: int = 0):
    """Built-in hand-grasp motions with about ``n_points`` samples (per_grasp ~ N / 673, then a subset)."""
    from gphdm.datasets import hand_grasps

    per_grasp = max(1, math.ceil(n_points / 673.0))
    ds = hand_grasps(seed=seed, per_grasp=per_grasp)
    total = sum(int(t.shape[0]) for t in ds.trajectories)
    return ds if total <= n_points * 1.03 else subset_dataset(ds, n_points)


def n_points(dataset) -> int:
    return sum(int(t.shape[0]) for t in dataset.trajectories)


def model_to(model, device):
    """Move a set-up model to ``device`` (its tensors are created on the model's own device)."""
    return model.to(torch.device(device))


def profile_table(fn: Callable[[], object], rows: int = 8):
    """(headers, rows) of the ops with the most self CPU time in one call of ``fn`` (torch.profiler).

    ``fn`` is called once untimed first (warm-up). Custom autograd functions appear under their class
    names (``_Gram``, ``_GaussianLogLikBackward``, ...); their self time excludes the aten ops inside.
    """
    from torch.profiler import profile

    fn()
    with profile() as p:
        fn()
    ev = sorted(p.key_averages(), key=lambda e: e.self_cpu_time_total, reverse=True)
    total = sum(e.self_cpu_time_total for e in ev) or 1.0
    return (["op", "self CPU", "share", "calls"],
            [[e.key, fmt_s(e.self_cpu_time_total / 1e6), f"{100 * e.self_cpu_time_total / total:.0f}%", e.count]
             for e in ev[:rows]])


#: Profiler events of one training iteration, grouped (custom autograd functions of the package).
ITERATION_GROUPS = (
    ("GP solves, forward (Cholesky, solves: _GaussianLogLik)", ("_GaussianLogLik",)),
    ("GP solves, backward (Cholesky inverse: _GaussianLogLikBackward)", ("_GaussianLogLikBackward",)),
    ("kernel Gram matrices, forward (_Gram)", ("_Gram",)),
    ("kernel Gram matrices, backward (_GramBackward)", ("_GramBackward",)),
)


def iteration_breakdown(fn: Callable[[], object], device="cpu"):
    """(headers, rows, other_share): where one call of ``fn`` (a training iteration) spends its time.

    torch.profiler's total CPU time of the package's custom autograd functions (forward and backward of
    the Gram matrices and of the Gaussian log-likelihoods) and of the optimizer step, against the wall
    time of the profiled call; "other" is the rest (the remaining elementwise work of the objective:
    distances, local steps, stress, priors; autograd bookkeeping; Python).
    """
    from torch.profiler import profile

    fn()
    with profile() as p:
        wall = time_once(fn, device)
    ev = p.key_averages()
    by_name = {e.key: e for e in ev}
    rows, accounted = [], 0.0
    for label, names in ITERATION_GROUPS:
        t = sum(by_name[n].cpu_time_total for n in names if n in by_name) / 1e6
        calls = sum(by_name[n].count for n in names if n in by_name)
        accounted += t
        rows.append([label, fmt_s(t), f"{100 * t / wall:.0f}%", calls])
    other = max(wall - accounted, 0.0)
    rows.append(["other (objective's remaining ops, autograd, Python)", fmt_s(other), f"{100 * other / wall:.0f}%", ""])
    rows.append(["total (wall, under the profiler)", fmt_s(wall), "100%", ""])
    return ["part", "time", "share", "calls"], rows, other / wall
