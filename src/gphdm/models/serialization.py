"""Model files: a versioned, pickle-free format, written atomically (the public surface in README.md).

A file is ``torch.save`` of plain containers of tensors, strings and numbers, read back with
``torch.load(weights_only=True)``, which refuses anything that would execute code. It holds the
configuration, every parameter and buffer, the training data (raw trajectories, nodes, joint names)
and the taxonomy's edges: all that predicting and generating need.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import torch

from gphdm._files import atomic_write_bytes
from gphdm.errors import GPHDMError, ModelFileError
from gphdm.kernels import DEFAULT_KERNEL, kernel_names
from gphdm.kernels.priors import OUTPUTSCALE

FORMAT = "gphdm-model"
CHECKPOINT = "gphdm-checkpoint"
#: 2: free latents stored in the exponential chart at the origin ("latent_map.coords"), the training
#: record ("fit_info") and an L-BFGS optimizer state in checkpoints. 3: back-constrained latents as
#: coefficients in the kernel map's eigenbasis ("latent_map.basis", "latent_map.coefficients") instead of
#: the map's matrix and weights. 4: the noise floors and the prior locations in the state, with the
#: parameters they constrain ("likelihood_noise.*", "dynamics_noise.*", "kernel_*.outputscale_prior_*")
#: instead of the metadata's "prior_locs". Older files are converted (their latent points unchanged).
VERSION = 4


def _payload(model, kind: str) -> dict:
    if model.dataset is None:
        raise GPHDMError("cannot save a model that has not been fitted (no data attached)")
    ds = model.dataset
    meta = {
        "name": model.name,
        "config": model.config,
        "lengths": model.lengths,
        "start_nodes": model.start_nodes,
        "end_nodes": model.end_nodes,
        "joint_names": list(ds.joint_names),
        "dataset_name": getattr(ds, "name", "dataset"),
        "taxonomy_edges": [list(e) for e in ds.taxonomy.edges],
        "fitted_iterations": int(model.fitted_iterations),
        "fit_info": getattr(model, "fit_info", None),
        "stress_weight": float(model.stress_weight),
        "bc_lengthscale": model.bc_lengthscale,
        "gphdm_version": __import__("gphdm").__version__,
    }
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    return {"format": kind, "version": VERSION, "meta": json.dumps(meta), "state": state,
            "data": torch.cat([torch.as_tensor(t, dtype=torch.float64) for t in ds.trajectories]).cpu(),
            "history": json.dumps(model.history[-2000:])}


def _serialize(payload: dict) -> bytes:
    buf = io.BytesIO()
    torch.save(payload, buf)
    return buf.getvalue()


def save(model, path) -> Path:
    """Save a fitted model to ``path`` (any suffix; ``.pt`` is customary), atomically."""
    atomic_write_bytes(path, _serialize(_payload(model, FORMAT)))
    return Path(path)


def save_payload(model, path, extra: dict) -> Path:
    """A checkpoint-kind file: the model plus ``extra`` entries (plain containers of tensors and numbers)."""
    payload = _payload(model, CHECKPOINT)
    payload.update(extra)
    atomic_write_bytes(path, _serialize(payload))
    return Path(path)


def _read(path, kinds) -> dict:
    path = Path(path)
    if not path.exists():
        raise ModelFileError(f"model file not found: {path}")
    if path.is_dir():
        raise ModelFileError(f"{path} is a folder, not a model file")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # truncated zip, foreign file, pickled objects refused by weights_only
        # in our words only: torch's message suggests loading with weights_only=False, which would run
        # whatever code the file holds
        raise ModelFileError(f"{path} is not a readable gphdm model file: it is truncated, corrupt, or holds "
                             "something other than gphdm's tensors and numbers (it was not loaded)") from None
    if not isinstance(payload, dict) or payload.get("format") not in (FORMAT, CHECKPOINT):
        raise ModelFileError(f"{path} is not a gphdm model file (no '{FORMAT}' format tag)")
    if payload["format"] not in kinds:
        raise ModelFileError(f"{path} is a {payload['format']} file, expected {' or '.join(kinds)}")
    version = payload.get("version")
    if not isinstance(version, int):
        raise ModelFileError(f"{path}: missing or invalid format version")
    if version > VERSION:
        raise ModelFileError(f"{path} was written by a newer gphdm (format version {version}; this one reads up to {VERSION})")
    for key in ("meta", "state", "data"):
        if key not in payload:
            raise ModelFileError(f"{path} is incomplete: missing '{key}'")
    try:
        payload["meta"] = json.loads(payload["meta"])
    except (TypeError, ValueError):
        raise ModelFileError(f"{path}: the metadata block is corrupt") from None
    return payload


#: Training-record keys of older files, by their present names (the optimizer's own: one name per fact).
LEGACY_RECORD_KEYS = {"rollbacks": "restarts", "lr_cuts": "nonfinite_trials"}


def current_record(record: dict | None) -> dict | None:
    """A training record with older key names replaced by the present ones."""
    if record is None:
        return None
    return {LEGACY_RECORD_KEYS.get(k, k): v for k, v in record.items()}


def _state_with_priors(state: dict, locs: dict, dynamics: bool) -> dict:
    """A format-3 state (raw_noise_y, raw_noise_x) with its metadata's prior locations and noise floors
    as today's buffers."""
    f64 = torch.float64
    state = dict(state)
    for name, key, kernel in (("likelihood_noise", "y", "kernel_y"), ("dynamics_noise", "x", "kernel_x")):
        if key == "x" and not dynamics:
            continue
        state[f"{name}.raw"] = state.pop(f"raw_noise_{key}")
        state[f"{name}.floor"] = torch.tensor(float(locs.get(f"noise_floor_{key}", 0.0)), dtype=f64)
        state[f"{name}.prior_loc"] = torch.tensor(float(locs[f"noise_{key}"]), dtype=f64)
        loc = locs.get(f"outputscale_{key}")
        state[f"{kernel}.outputscale_prior_loc"] = torch.tensor(float("nan") if loc is None else float(loc), dtype=f64)
        state[f"{kernel}.outputscale_prior_scale"] = torch.tensor(float("nan") if loc is None else OUTPUTSCALE.scale, dtype=f64)
    return state


def _check_kernel(cfg: dict, path) -> None:
    """A model file names its kernel (older files: the default); one registered by its user must be
    registered again before the file loads."""
    name = cfg.get("kernel", DEFAULT_KERNEL)
    if name not in kernel_names():
        raise ModelFileError(f"{path}: the model's kernel {name!r} is not registered in this session (known: "
                             f"{', '.join(kernel_names())}); register it with gphdm.kernels.register_kernel before loading")


def _build(payload, path, cls):
    from gphdm.datasets import Dataset
    from gphdm.taxonomy import Taxonomy

    meta = payload["meta"]
    version = payload["version"]
    try:
        cfg = meta["config"]
        _check_kernel(cfg, path)
        model = cls(**cfg)
        taxonomy = Taxonomy.from_edges([tuple(e) for e in meta["taxonomy_edges"]], source=str(path))
        data = payload["data"]
        lengths = [int(t) for t in meta["lengths"]]
        if not isinstance(data, torch.Tensor) or data.dim() != 2 or sum(lengths) != data.shape[0]:
            raise ModelFileError(f"{path}: the stored data do not match the stored trajectory lengths")
        trajectories = list(torch.split(data.to(torch.float64), lengths))
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds = Dataset(trajectories, meta["start_nodes"], meta["end_nodes"], taxonomy, meta["joint_names"],
                         name=meta.get("dataset_name", "dataset"), min_length=1)
        model.attach(ds)
        model.stress_weight = float(meta["stress_weight"])
        placeholder = model.manifold.origin(data.shape[0])
        saved_ls = meta.get("bc_lengthscale")
        model._init_latent_parameters(placeholder, None if saved_ls is None else float(saved_ls))
        state = dict(payload["state"])
        if version < 2 and "latent" in state:  # version 1 kept the points themselves
            X = state.pop("latent").to(torch.float64)
            o = model.manifold.origin(X.shape[0])
            state["latent_map.coords"] = model.manifold.to_local(o, model.manifold.log(o, X))
        if version < 3 and "latent_map.kernel" in state:  # version 2 kept the map's matrix and weights
            v = state.pop("latent_map.kernel").to(torch.float64) @ state.pop("latent_map.weights").to(torch.float64)
            model.latent_map.match(v)
            state.update({f"latent_map.{k}": t for k, t in model.latent_map.state_dict().items()})
        if version < 4:  # the floors and prior locations were the metadata's "prior_locs"
            state = _state_with_priors(state, meta["prior_locs"], model.dynamics)
        model.load_state_dict(state, strict=True)
        model.fit_info = current_record(meta.get("fit_info"))
        model.fitted_iterations = int(meta["fitted_iterations"])
        model.history = json.loads(payload.get("history", "[]"))
    except ModelFileError:
        raise
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise ModelFileError(f"{path}: inconsistent model file ({type(exc).__name__}: {str(exc)[:200]})") from None
    for name, p in model.named_parameters():
        if not torch.isfinite(p).all():
            raise ModelFileError(f"{path}: parameter {name} has non-finite values (corrupt file)")
    return model


def load(path, cls):
    """Load a model saved by :meth:`GPHDM.save` (or a training checkpoint) as an instance of ``cls``
    (this module converts files and payloads and imports no model class)."""
    payload = _read(path, (FORMAT, CHECKPOINT))
    return _build(payload, path, cls)


def read_payload(path, cls, kinds=(CHECKPOINT,)):
    """(model, payload) of a model or checkpoint file (the payload's extra entries for the caller)."""
    payload = _read(path, kinds)
    return _build(payload, path, cls), payload
