"""MAP training with Riemannian Adam (geoopt), progress bar, atomic checkpoints and resume (SPEC Sec. 4).

A non-finite objective or gradient rolls the parameters and optimizer back to the last finite step and
halves the learning rate; after ``max_rollbacks`` in a row training stops with a
:class:`~gphdm.errors.NumericalError` that says so. Ctrl-C (KeyboardInterrupt) writes the last good
checkpoint (if a checkpoint path is given) and re-raises. Resuming restores parameters, optimizer
state, learning rate and iteration count, so a resumed run ends with the same parameters as an
uninterrupted one with the same seed.
"""

from __future__ import annotations

import copy
import math

import geoopt
import torch
from tqdm.auto import tqdm

from gphdm.errors import GPHDMError, NumericalError


def _check_iterations(iterations):
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
        raise GPHDMError(f"iterations must be a positive integer, got {iterations!r}")


def _check_lr(lr):
    try:
        v = float(lr)
    except (TypeError, ValueError):
        raise GPHDMError(f"lr (learning rate) must be a positive number, got {lr!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise GPHDMError(f"lr (learning rate) must be a positive finite number, got {lr!r}")
    return v


def _snapshot(model, optimizer):
    """The trainable state only (parameters and optimizer moments), not the data buffers."""
    return {n: p.detach().clone() for n, p in model.named_parameters()}, copy.deepcopy(optimizer.state_dict())


def _load_optimizer_state(optimizer, state) -> None:
    """Load optimizer state, keeping geoopt's integer step counts integers (torch's loader may turn
    them into float32 tensors, whose bias corrections differ from an uninterrupted run's in the 7th digit)."""
    optimizer.load_state_dict(state)
    for st in optimizer.state.values():
        if "step" in st and torch.is_tensor(st["step"]):
            st["step"] = int(st["step"].item())


def _restore(model, optimizer, snapshot):
    params = dict(model.named_parameters())
    with torch.no_grad():
        for n, v in snapshot[0].items():
            params[n].copy_(v)
    _load_optimizer_state(optimizer, copy.deepcopy(snapshot[1]))


def fit(model, dataset=None, iterations: int = 1000, seed: int = 0, lr: float = 0.05, progress: bool | None = None,
        checkpoint_path=None, checkpoint_every: int | None = None, resume: bool = False, max_rollbacks: int = 8,
        callback=None):
    """Fit ``model`` to ``dataset`` by maximizing its MAP objective for ``iterations`` steps in total.

    Parameters
    ----------
    dataset : a :class:`gphdm.datasets.Dataset` (not needed when resuming or continuing a fit)
    iterations : total number of optimizer steps (a resumed fit runs only the missing ones)
    seed : seeds the initialization (the optimization itself is deterministic)
    lr : Riemannian Adam learning rate
    progress : show a tqdm bar with the loss terms (default: when stderr is a terminal)
    checkpoint_path, checkpoint_every : write a checkpoint every K iterations (atomic) and at the end
    resume : continue from ``checkpoint_path``
    callback : called as callback(iteration, terms) after every step
    """
    from gphdm.models.serialization import load_checkpoint, save_checkpoint

    _check_iterations(iterations)
    lr = _check_lr(lr)
    if checkpoint_every is not None and (isinstance(checkpoint_every, bool) or not isinstance(checkpoint_every, int) or checkpoint_every < 1):
        raise GPHDMError(f"checkpoint_every must be a positive integer, got {checkpoint_every!r}")
    if checkpoint_every is not None and checkpoint_path is None:
        raise GPHDMError("checkpoint_every needs a checkpoint_path")
    torch.manual_seed(int(seed))
    opt_state = None
    if resume:
        if checkpoint_path is None:
            raise GPHDMError("resume=True needs a checkpoint_path")
        opt_state, lr = load_checkpoint(model, checkpoint_path)
    elif dataset is not None:
        model.setup(dataset, seed=seed)
        model.fitted_iterations = 0
        model.history = []
    elif model.dataset is None:
        raise GPHDMError("fit needs a dataset (or resume=True with a checkpoint)")
    optimizer = geoopt.optim.RiemannianAdam([p for p in model.parameters() if p.requires_grad], lr=lr)
    if opt_state is not None:
        _load_optimizer_state(optimizer, opt_state)
        for g in optimizer.param_groups:
            g["lr"] = lr
    start = model.fitted_iterations
    if progress is None:
        import sys

        progress = sys.stderr.isatty()
    bar = tqdm(total=iterations, initial=start, disable=not progress, desc=f"fit {model.name} D={model.latent_dim}",
               dynamic_ncols=True, leave=False)
    good, good_it = _snapshot(model, optimizer), start
    rollbacks = 0
    it = start
    try:
        while it < iterations:
            optimizer.zero_grad(set_to_none=True)
            try:
                terms = model.objective_terms()
                loss = -terms["objective"]
                finite = bool(torch.isfinite(loss))
                if finite:
                    loss.backward()
                    finite = all(p.grad is None or bool(torch.isfinite(p.grad).all()) for p in model.parameters())
            except NumericalError:
                finite = False
            if not finite:
                rollbacks += 1
                if rollbacks > max_rollbacks:
                    raise NumericalError(
                        f"training of {model.name} diverged at iteration {it}: the objective stayed non-finite "
                        f"after {max_rollbacks} rollbacks (learning rate now {lr:.3g})"
                    )
                _restore(model, optimizer, good)
                lr *= 0.5
                for g in optimizer.param_groups:
                    g["lr"] = lr
                continue
            optimizer.step()
            it += 1
            model.fitted_iterations = it
            rollbacks = 0
            record = {k: float(v.detach()) for k, v in terms.items()}
            model.history.append({"iteration": it, **record})
            good, good_it = _snapshot(model, optimizer), it
            model.invalidate()  # predictions inside a callback see the new parameters
            if progress and (it % 5 == 0 or it == iterations):
                bar.set_postfix(loss=f"{-record['objective']:.4g}", loglik=f"{record['loglik']:.4g}",
                                prior=f"{record['log_prior_x']:.4g}", stress=f"{record['stress']:.3g}")
            bar.update(1)
            if callback is not None:
                callback(it, record)
            if checkpoint_every and it % checkpoint_every == 0 and it < iterations:
                save_checkpoint(model, optimizer, checkpoint_path, lr)
    except KeyboardInterrupt:
        if checkpoint_path is not None:
            _restore(model, optimizer, good)
            model.fitted_iterations = good_it
            model.history = [h for h in model.history if h["iteration"] <= good_it]
            save_checkpoint(model, optimizer, checkpoint_path, lr)
        raise
    finally:
        bar.close()
        model.invalidate()
    if checkpoint_path is not None:
        save_checkpoint(model, optimizer, checkpoint_path, lr)
    return model
