"""A motion library: one motion for every ordered pair of classes, in one folder, resumable.

:func:`generate_library` writes ``<start>-<goal>.csv`` per pair into the folder (atomically, as every
motion file) and ``summary.csv``: per pair, the taxonomy distance, the time, how the optimizer ended and
the quality figures of :func:`gphdm.metrics.motion_quality`. A pair whose file is already there is not
generated again (its figures are recomputed from the file), so a run interrupted by Ctrl-C goes on where
it stopped; the summary is written after every pair. Pairs run one after the other: each method's
optimizer works on one path at a time (batching paths is not done).
"""

from __future__ import annotations

import csv
import io
import math
import time
from pathlib import Path

from gphdm._files import atomic_write_text
from gphdm.errors import GPHDMError
from gphdm.generation.endpoints import classes_with_data
from gphdm.generation.methods import REGISTRY
from gphdm.generation.motion import Motion
from gphdm.metrics.quality import QUALITY_FIELDS, motion_quality

__all__ = ["library_pairs", "generate_library", "SUMMARY_FIELDS", "worst_pairs"]

SUMMARY_FIELDS = ("start", "goal", "tree_distance", "method", "points", "seconds", "converged", "iterations",
                  "stop_reason") + QUALITY_FIELDS


def library_pairs(model) -> list[tuple[str, str]]:
    """Every ordered pair of distinct classes with training data, the taxonomy's root (the rest pose
    every reach starts from) left out: 19 x 18 on the built-in data."""
    root = model.dataset.taxonomy.root
    classes = [c for c in classes_with_data(model) if c != root]
    return [(a, b) for a in classes for b in classes if a != b]


def _row(model, motion, a, b, seconds) -> dict:
    info = motion.info or {}
    row = {"start": a, "goal": b, "tree_distance": model.dataset.taxonomy.distance(a, b), "method": motion.method,
           "points": int(motion.latent.shape[0]), "seconds": seconds, "converged": info.get("converged"),
           "iterations": info.get("iterations"), "stop_reason": info.get("stop_reason", "")}
    row.update(motion_quality(model, motion))
    return row


def _write_summary(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=SUMMARY_FIELDS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    atomic_write_text(path, buf.getvalue())


def generate_library(model, method: str, folder, pairs=None, steps: int = 50, progress: bool = False,
                     on_pair=None, **kwargs) -> list[dict]:
    """Generate (or pick up) one motion per pair into ``folder``; return the summary rows.

    ``pairs`` default :func:`library_pairs`; ``on_pair(row, reused)`` is called after each pair;
    ``kwargs`` go to :meth:`GPHDM.generate`. A kept file is checked for its method and length only, not
    for the ``kwargs`` it was made with. A pair that fails raises (the pairs before it are kept).
    """
    from tqdm.auto import tqdm

    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise GPHDMError(f"{folder}: exists and is not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    pairs = library_pairs(model) if pairs is None else list(pairs)
    rows = []
    bar = tqdm(total=len(pairs), disable=not progress, desc=f"{method} library", unit="pair")
    try:
        for a, b in pairs:
            path = folder / f"{a}-{b}.csv"
            reused = path.exists()
            if reused:
                motion = Motion.load(path)
                points = motion.latent.shape[0]
                if motion.method != method or (points != steps and REGISTRY[method].needs_goal) or points > steps:
                    raise GPHDMError(f"{path}: a {motion.method} motion of {points} points, not "
                                     f"{method} with {steps}; use another folder or remove it")
                seconds = math.nan
            else:
                t = time.perf_counter()
                motion = model.generate(method, a, goal=b, steps=steps, **kwargs)
                seconds = time.perf_counter() - t
                motion.save(path)
            rows.append(_row(model, motion, a, b, seconds))
            _write_summary(folder / "summary.csv", rows)
            if on_pair is not None:
                on_pair(rows[-1], reused)
            bar.update(1)
    finally:
        bar.close()
    return rows


def worst_pairs(rows: list[dict], field: str, n: int = 3, highest: bool = True) -> list[dict]:
    """The ``n`` rows with the highest (or lowest) finite ``field``."""
    ok = [r for r in rows if isinstance(r.get(field), float) and math.isfinite(r[field])]
    return sorted(ok, key=lambda r: r[field], reverse=highest)[:n]
