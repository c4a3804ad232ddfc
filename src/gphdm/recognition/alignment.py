"""Dynamic time warping (DTW) of a motion prefix against a longer motion, in joint space."""

from __future__ import annotations

import numpy as np

__all__ = ["dtw"]


def dtw(prefix: np.ndarray, motion: np.ndarray, open_end: bool = True) -> tuple[float, np.ndarray]:
    """(cost, match): the DTW alignment [Sakoe and Chiba 1978] of ``prefix`` [n, Dy] with ``motion`` [m, Dy]
    (Euclidean frame cost; steps (1, 0), (0, 1), (1, 1); both first frames paired). ``open_end``: the
    prefix's last frame may pair with any frame of the motion (the best-matching start of it); else with
    its last. ``match`` [n]: for each prefix frame, the last motion frame the warping path pairs it with."""
    a, b = np.asarray(prefix, dtype=np.float64), np.asarray(motion, dtype=np.float64)
    cost = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1))
    n, m = cost.shape
    acc = np.full((n, m), np.inf)
    acc[0] = np.cumsum(cost[0])
    for i in range(1, n):
        diag = np.concatenate([[np.inf], acc[i - 1, :-1]])
        best = np.minimum(acc[i - 1], diag)  # from above or the diagonal
        row = cost[i] + best
        for j in range(1, m):  # from the left, sequentially
            row[j] = min(row[j], cost[i, j] + row[j - 1])
        acc[i] = row
    j = int(np.argmin(acc[-1])) if open_end else m - 1
    match = np.empty(n, dtype=np.int64)
    i = n - 1
    match[i] = j
    while i > 0 or j > 0:
        options = []
        if i > 0 and j > 0:
            options.append((acc[i - 1, j - 1], i - 1, j - 1))
        if i > 0:
            options.append((acc[i - 1, j], i - 1, j))
        if j > 0:
            options.append((acc[i, j - 1], i, j - 1))
        _, i2, j2 = min(options)
        if i2 != i:
            match[i2] = j2
        i, j = i2, j2
    return float(acc[-1, int(match[-1])]), match
