"""Argument checks shared by the whole package: one wording for every "must be" error.

Each returns the value converted (``int`` or ``float``) or raises :class:`~gphdm.errors.GPHDMError`
naming the argument and what it got. numpy integers count as integers; booleans never do.
"""

from __future__ import annotations

import math

from gphdm.errors import GPHDMError


def integer(value, name: str, minimum: int = 0) -> int:
    """An integer >= ``minimum`` (1: "a positive integer", 0: "a non-negative integer")."""
    try:
        import numpy as np

        if isinstance(value, np.integer):
            value = int(value)
    except ImportError:  # pragma: no cover
        pass
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        what = {0: "a non-negative integer", 1: "a positive integer"}.get(minimum, f"an integer >= {minimum}")
        raise GPHDMError(f"{name} must be {what}, got {value!r}")
    return int(value)


def number(value, name: str, allow_zero: bool = True) -> float:
    """A finite number >= 0 (> 0 when ``allow_zero`` is False)."""
    what = "a non-negative" if allow_zero else "a positive"
    if isinstance(value, bool):
        raise GPHDMError(f"{name} must be {what} number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise GPHDMError(f"{name} must be {what} number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise GPHDMError(f"{name} must be {what} finite number, got {value!r}")
    return v


def choice(value, name: str, options) -> str:
    """One of the strings ``options`` (compared lower-case, stripped)."""
    text = value.strip().lower() if isinstance(value, str) else None
    if text not in options:
        raise GPHDMError(f"{name} must be one of {', '.join(map(repr, options))}, got {value!r}")
    return text
