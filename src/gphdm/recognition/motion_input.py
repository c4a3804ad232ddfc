"""A new motion as the model's joint columns: a [T, Dy] array (the model's joint order), a [T, len(observed)]
array (the observed joints' order), or a mapping joint name -> [T] values (a CSV's columns)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch

from gphdm.errors import GPHDMError


def observed_columns(model, observed) -> list[int]:
    """Indices of the observed joints (all when ``observed`` is None), in the model's joint order."""
    names = list(model.dataset.joint_names)
    if observed is None:
        return list(range(len(names)))
    if isinstance(observed, str):
        observed = [observed]
    try:
        observed = [str(o) for o in observed]
    except TypeError:
        raise GPHDMError("observed must be a list of joint names (or None for all joints)") from None
    if not observed:
        raise GPHDMError("observed is empty: name at least one joint (or None for all joints)")
    unknown = [o for o in observed if o not in names]
    if unknown:
        raise GPHDMError(f"observed: unknown joint(s) {', '.join(unknown)}; the model's joints are {', '.join(names)}")
    twice = sorted({o for o in observed if observed.count(o) > 1})
    if twice:
        raise GPHDMError(f"observed: joint(s) named twice: {', '.join(twice)}")
    return sorted(names.index(o) for o in observed)


def motion_matrix(model, motion, observed=None, what: str = "motion") -> tuple[torch.Tensor, list[int]]:
    """(Y [T, Dy] raw joint angles, float64, unobserved columns NaN; the observed column indices).

    Errors name what is wrong: a mapping without some of the needed joints names them; an array with a
    column count that is neither the model's joints nor the observed ones says both; non-finite values give
    the row and the joint."""
    model._require_fitted()
    names = list(model.dataset.joint_names)
    obs = observed_columns(model, observed)
    if isinstance(motion, Mapping):
        keys = [str(k) for k in motion]
        missing = [names[j] for j in obs if names[j] not in keys]
        if missing:
            raise GPHDMError(f"{what} lacks {len(missing)} of the model's joints: {', '.join(missing)} "
                             f"(it has {', '.join(keys[:8])}{', ...' if len(keys) > 8 else ''}); embed the joints it has "
                             "with observed=[...]")
        columns = {str(k): v for k, v in motion.items()}
        values = [_column(columns[names[j]], names[j], what) for j in obs]
        lengths = {v.shape[0] for v in values}
        if len(lengths) != 1:
            raise GPHDMError(f"{what}: the joints have different numbers of frames ({sorted(lengths)})")
        sub = np.stack(values, 1)
    else:
        try:
            sub = np.asarray(motion.detach().cpu() if torch.is_tensor(motion) else motion, dtype=np.float64)
        except (TypeError, ValueError):
            raise GPHDMError(f"{what} must be a [T, {len(names)}] array of joint angles or a mapping joint name -> values, "
                             f"got {type(motion).__name__}") from None
        if sub.ndim != 2:
            raise GPHDMError(f"{what} must be a [T, joints] array (one row per frame), got shape {sub.shape}")
        if sub.shape[1] == len(names):
            sub = sub[:, obs]
        elif sub.shape[1] != len(obs):
            raise GPHDMError(f"{what} has {sub.shape[1]} columns; the model has {len(names)} joints"
                             + (f" and {len(obs)} are observed" if len(obs) != len(names) else ""))
    if sub.shape[0] < 1:
        raise GPHDMError(f"{what} has no frames")
    bad = np.argwhere(~np.isfinite(sub))
    if bad.size:
        row, col = bad[0]
        raise GPHDMError(f"{what} frame {row} joint {names[obs[col]]}: value {sub[row, col]} is not finite")
    Y = torch.full((sub.shape[0], len(names)), float("nan"), dtype=torch.float64)
    Y[:, obs] = torch.as_tensor(sub)
    return Y.to(model.device), obs


def _column(values, name: str, what: str) -> np.ndarray:
    try:
        v = np.asarray(values.detach().cpu() if torch.is_tensor(values) else values, dtype=np.float64)
    except (TypeError, ValueError):
        raise GPHDMError(f"{what} joint {name}: not a sequence of numbers") from None
    if v.ndim != 1:
        raise GPHDMError(f"{what} joint {name}: expected one value per frame, got shape {v.shape}")
    return v
