"""Training checkpoints: the model file plus the optimizer's state and the training record.

A checkpoint is a model file of kind ``gphdm-checkpoint`` (see :mod:`gphdm.models.serialization`),
written atomically, so that an interrupted fit always leaves its last good checkpoint behind.
"""

from __future__ import annotations

from pathlib import Path

from gphdm.errors import GPHDMError, ModelFileError
from gphdm.models.serialization import current_record, read_payload, save_payload


def save_checkpoint(model, path, optimizer_state: dict, record: dict) -> Path:
    """Write ``model`` with the L-BFGS state and the training record to ``path`` (atomic)."""
    return save_payload(model, path, {"optimizer": optimizer_state, "fit_record": dict(record)})


def load_checkpoint(model, path):
    """Restore ``model`` in place from a checkpoint; returns (optimizer state, training record)."""
    loaded, payload = read_payload(path, type(model))
    if "optimizer" not in payload or "fit_record" not in payload:
        raise ModelFileError(f"{path} is a checkpoint of an older gphdm (no L-BFGS state): start a new fit")
    if payload["version"] < 3 and loaded.config["back_constraints"]:
        raise ModelFileError(f"{path} is a checkpoint of an older gphdm (its optimizer state is for the "
                             f"back-constraints' former weights): start a new fit")
    if loaded.config != model.config:
        raise GPHDMError(f"{path} holds a {loaded.name} with configuration {loaded.config}, not this model's {model.config}")
    model.attach(loaded.dataset)
    model.stress_weight = loaded.stress_weight
    model._init_latent_parameters(loaded.manifold.origin(loaded.n_points), loaded.bc_lengthscale)
    model.load_state_dict(loaded.state_dict(), strict=True)
    model.fitted_iterations = loaded.fitted_iterations
    model.history = loaded.history
    return payload["optimizer"], current_record(payload["fit_record"])
