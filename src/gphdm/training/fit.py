"""MAP training to convergence: L-BFGS on the unconstrained parameters, a stopping rule, a training record.

The optimizer is :class:`gphdm.optim.LBFGS` (history 20, strong-Wolfe line search) on every
trainable parameter at once: the latents in the exponential chart at the origin (or the
back-constraints' weights), and the log-hyperparameters. It minimizes the negated objective of
paper Eq. (22) (``model.loss()``).

Stopping rule (the one driver of :mod:`gphdm.optim.driver`, as the path optimizers'; ``fit_info["stop_reason"]``
says which one ended the fit):

- converged: the objective's relative change over the last ``window`` iterations,
  |f_k - f_{k-window}| / max(|f_k|, 1), is at most ``ftol`` (default: less than 0.01 % in 100
  iterations), or the largest entry of its gradient is at most ``gtol``, or the line search found no
  decrease right after an iteration that changed the objective by at most 1e-3 x ``ftol`` (its
  precision floor);
- not converged: ``max_iterations`` (total, resumed runs included) reached, or the line search found
  no better point even along the steepest direction while the objective was still changing (it is then
  not smooth at the current point).

Nothing is silent. ``model.fit_info`` records ``converged``, ``iterations``, ``stop_reason``,
``seconds`` (wall time, resumed runs added), ``evaluations``, ``restarts`` (times the curvature
memory was discarded and the search restarted along the gradient after a failed line search),
``nonfinite_trials`` (trial steps halved because the objective was not finite there; the same names
as the optimizer's state and a generated path's ``motion.info``), ``max_jitter`` and
``jitter_count`` (Cholesky jitter added to any kernel matrix), and ``stages``: one entry per stage of the
fit (``stage``, ``points``, ``iterations``, ``seconds``, ``objective``, ``converged``, ``stop_reason``); the
fit is one stage on all the points. Ctrl-C (KeyboardInterrupt) writes the
last accepted point as a checkpoint (when a checkpoint path is given) and re-raises; resuming
restores the optimizer's whole state, so a resumed fit ends bitwise equal to an uninterrupted one.
"""

from __future__ import annotations

import math
import time

import torch
from tqdm.auto import tqdm

from gphdm._validate import choice, integer, number
from gphdm.errors import GPHDMError, NumericalError
from gphdm.models.curvature import curvature_operators, trajectory_modes
from gphdm.models.gp import record_jitter, separate_jitter
from gphdm.optim.driver import StoppingRule, minimize
from gphdm.optim.lbfgs import LBFGS, BlockPreconditioner, CoarseSplit

#: Below this many samples fit() uses one thread unless told otherwise: the factorizations are too small
#: to gain from a second thread, and idle threads waiting for a busy core cost several times the work
#: (94-point GPHLVM: 9.8 ms per iteration with one thread, 13.0 ms with two on a quiet machine, 51 ms
#: with two beside one other busy process).
SMALL_PROBLEM = 500

#: The one default cap on iterations, for fit() and every command of the CLI.
DEFAULT_MAX_ITERATIONS = 1000
#: Convergence tolerances (see the module docstring). The GP latent-variable objectives are badly
#: conditioned (free latents creep towards interpolating the data, the dynamics prior is stiff once its
#: noise is small): L-BFGS and torch.optim.LBFGS alike gain ~1e-5 relative per iteration for thousands of
#: iterations on a 183-point GPLVM, so a per-iteration test at scipy's 2.2e-9 would never stop.
FTOL = 1e-4
#: 100, not 50: with 50, a free-latent GPLVM on five motions was declared converged on a plateau at
#: iteration 1,209 and gained 1.3 % more by 3,000 (docs/training.md, "The stopping rule").
WINDOW = 100
GTOL = 1e-6
HISTORY = 20
#: fit(precondition=...): the choices (see fit's docstring).
PRECONDITIONERS = ("dynamics", "two-level", "none")
#: fit(coarse=k): the coarse stage's cap (docs/training.md, "Coarse to fine").
COARSE_ITERATIONS = 300
#: The dynamics preconditioner (gphdm.models.curvature) is rebuilt every this many iterations.
PRECONDITIONER_REFRESH = 25


def trainable(model) -> list[tuple[str, torch.nn.Parameter]]:
    """The parameters fit() optimizes, in a fixed order."""
    return [(n, p) for n, p in model.named_parameters() if p.requires_grad]


def flat_parameters(model) -> torch.Tensor:
    return torch.cat([p.detach().reshape(-1) for _, p in trainable(model)])


def set_flat_parameters(model, x: torch.Tensor) -> None:
    with torch.no_grad():
        i = 0
        for _, p in trainable(model):
            n = p.numel()
            p.copy_(x[i : i + n].view_as(p))
            i += n
    model.invalidate()


def make_preconditioner(model, split: bool = False):
    """The optimizer's H0 for ``model`` at its current parameters (a
    :class:`gphdm.optim.BlockPreconditioner`): the latent parameters the inverse of the dynamics prior's
    curvature (:mod:`gphdm.models.curvature`), one solve per latent dimension, scaled by one secant (with
    ``split=True``: each trajectory's translation and linear stretch,
    :func:`gphdm.models.curvature.trajectory_modes`, split off and scaled by a secant of their own,
    :class:`gphdm.optim.CoarseSplit`); the hyperparameters together one scaled identity (one scale for all
    of them: a scale per single log-hyperparameter, from its own secant, took wild trial steps where its
    gradient vanishes). None for a model without dynamics."""
    operators = curvature_operators(model)
    if operators is None:
        return None
    blocks, last_hyper = [], False
    for name, p in trainable(model):
        if name.startswith("latent_map."):
            rows, dims = p.shape

            def solve(Q, rows=rows, dims=dims):  # P^-1 on the columns of Q [rows * dims, k]
                Q = Q.reshape(rows, dims, -1)
                return torch.stack([operators[d].solve(Q[:, d]) for d in range(dims)], 1).reshape(rows * dims, -1)

            def multiply(Q, rows=rows, dims=dims):  # P = L L' on the columns of Q
                Q = Q.reshape(rows, dims, -1)
                return torch.stack([operators[d].multiply(Q[:, d]) for d in range(dims)], 1).reshape(rows * dims, -1)

            if split:
                modes = trajectory_modes(model)
                basis = torch.zeros(rows, dims, modes.shape[1] * dims, dtype=modes.dtype, device=modes.device)
                for d in range(dims):
                    basis[:, d, d * modes.shape[1] : (d + 1) * modes.shape[1]] = modes
                blocks.append((p.numel(), CoarseSplit(solve, multiply, basis.reshape(rows * dims, -1))))
            else:
                blocks.append((p.numel(), lambda q, solve=solve: solve(q[:, None])[:, 0]))
        elif name.startswith("gp_"):  # a sparse GP's inducing points: a block (and a secant scale) of their own
            blocks.append((p.numel(), None))
        elif blocks and blocks[-1][1] is None and last_hyper:  # consecutive hyperparameters share one block
            blocks[-1] = (blocks[-1][0] + p.numel(), None)
        else:
            blocks.append((p.numel(), None))
        last_hyper = not name.startswith(("latent_map.", "gp_"))
    return BlockPreconditioner(blocks)


def make_closure(model):
    """closure(x) -> (loss, flat gradient, objective terms) at parameters x; (inf, None, None) if not finite."""
    params = [p for _, p in trainable(model)]

    def closure(x):
        set_flat_parameters(model, x)
        for p in params:
            p.grad = None
        try:
            terms = model.objective_terms()
            loss = -terms["objective"]
            if not bool(torch.isfinite(loss)):
                return math.inf, None, None
            loss.backward()
        except NumericalError:
            return math.inf, None, None
        g = torch.cat([(p.grad if p.grad is not None else torch.zeros_like(p)).reshape(-1) for p in params])
        return float(loss.detach()), g, {k: float(v.detach()) for k, v in terms.items()}

    return closure


def fit(model, dataset=None, max_iterations: int | None = None, seed: int = 0, *, iterations: int | None = None,
        ftol: float = FTOL, gtol: float = GTOL, window: int = WINDOW, progress: bool | None = None,
        checkpoint_path=None, checkpoint_every: int | None = None, resume: bool = False, callback=None,
        threads: int | None = None, precondition: bool | str = True, coarse: int | None = None,
        coarse_iterations: int | None = None):
    """Fit ``model`` to ``dataset`` by maximizing its MAP objective until convergence.

    Parameters
    ----------
    dataset : a :class:`gphdm.datasets.Dataset`; None continues the model's current fit (or resumes)
    max_iterations : cap on the total number of L-BFGS iterations (default ``DEFAULT_MAX_ITERATIONS``);
        ``iterations=`` is accepted as the same cap
    seed : seeds the initialization (the optimization itself is deterministic)
    ftol, gtol, window : the stopping rule (module docstring); 0 turns a tolerance off
    progress : show a tqdm bar with the objective (default: when stderr is a terminal)
    checkpoint_path, checkpoint_every : write a checkpoint every K iterations (atomic) and at the end
    resume : continue from ``checkpoint_path``
    callback : called as callback(iteration, record) after every iteration
    threads : torch threads during the fit (restored after); None: one below ``SMALL_PROBLEM`` samples,
        else torch's current setting. ``fit_info["threads"]`` records it.
    precondition : for models with dynamics, precondition L-BFGS with the dynamics prior's curvature
        (:func:`make_preconditioner`, rebuilt every ``PRECONDITIONER_REFRESH`` iterations): "dynamics" (or
        True, the default) with one scale for the latent block, "two-level" with each trajectory's coarse
        moves scaled apart (docs/training.md: ahead on 669 points, a draw on 1,346 and on small data, so not
        the default), "none" (or False) the scalar L-BFGS scaling. ``fit_info["preconditioner"]`` says which.
    coarse : k >= 2: a new fit (``dataset`` given) first fits the same model on every k-th frame of each
        trajectory (and its last) for at most ``coarse_iterations`` (default ``COARSE_ITERATIONS``) iterations,
        carries it over to all frames (:mod:`gphdm.training.coarse`) and then fits all points as usual
        (``max_iterations`` caps that stage). ``fit_info["stages"]`` has both stages. No checkpoint is written
        during the coarse stage (it is short and deterministic: a fit interrupted there is rerun); resume works
        in the stage on all points. ``callback`` sees the stage on all points only.
    """
    from gphdm.training.checkpoints import load_checkpoint, save_checkpoint

    if iterations is not None and max_iterations is not None and iterations != max_iterations:
        raise GPHDMError(f"give max_iterations or iterations, not both ({max_iterations} and {iterations})")
    cap = max_iterations if max_iterations is not None else iterations
    cap = DEFAULT_MAX_ITERATIONS if cap is None else integer(cap, "max_iterations", 1)
    ftol, gtol = number(ftol, "ftol"), number(gtol, "gtol")
    window = integer(window, "window", 1)
    precondition = {True: "dynamics", False: "none"}.get(precondition, precondition)
    precondition = choice(precondition, "precondition", PRECONDITIONERS)
    if not model.dynamics:
        precondition = "none"  # the preconditioner is the dynamics prior's curvature
    if coarse is not None:
        integer(coarse, "coarse", 2)
        if resume or dataset is None:
            raise GPHDMError("coarse= starts a new fit: give the dataset (a resumed or continued fit goes on in its "
                             "stage on all points)")
    if checkpoint_every is not None:
        integer(checkpoint_every, "checkpoint_every", 1)
        if checkpoint_path is None:
            raise GPHDMError("checkpoint_every needs a checkpoint_path")
    torch.manual_seed(int(seed))
    optimizer = LBFGS(history=HISTORY)
    record = {"converged": False, "iterations": 0, "stop_reason": "", "seconds": 0.0, "evaluations": 0,
              "restarts": 0, "nonfinite_trials": 0, "max_jitter": 0.0, "jitter_count": 0, "threads": 0,
              "preconditioner_failures": 0, "preconditioner_jitter_count": 0, "preconditioner_max_jitter": 0.0,
              "coarse_stages": []}
    if resume:
        if checkpoint_path is None:
            raise GPHDMError("resume=True needs a checkpoint_path")
        opt_state, saved_record = load_checkpoint(model, checkpoint_path)
        optimizer.load_state_dict(opt_state)
        record.update(saved_record)
    elif dataset is not None:
        if coarse is not None:
            stage = _coarse_stage(model, dataset, coarse, coarse_iterations, seed, ftol, gtol, window, progress,
                                  threads, precondition)
            record.update(seconds=stage["seconds"], coarse_stages=[stage])
        else:
            model.setup(dataset, seed=seed)
        model.fitted_iterations = 0
        model.history = []
    elif model.dataset is None:
        raise GPHDMError("fit needs a dataset (or resume=True with a checkpoint)")
    else:  # continue the current fit, with the optimizer state it ended with when there is one
        if getattr(model, "optimizer_state", None) is not None:
            optimizer.load_state_dict(model.optimizer_state)
        record.update({k: v for k, v in (model.fit_info or {}).items() if k in record})
    before_threads = torch.get_num_threads()
    if threads is None:
        threads = 1 if model.n_points < SMALL_PROBLEM else before_threads
    threads = integer(threads, "threads", 1)
    record["threads"] = threads
    record["max_iterations"] = cap
    try:
        if threads != before_threads:
            torch.set_num_threads(threads)
        return _run(model, optimizer, record, cap, ftol, gtol, window, progress, checkpoint_path, checkpoint_every,
                    callback, save_checkpoint, precondition)
    finally:
        if torch.get_num_threads() != before_threads:
            torch.set_num_threads(before_threads)


def _coarse_stage(model, dataset, k, iterations, seed, ftol, gtol, window, progress, threads, precondition) -> dict:
    """Fit ``model``'s twin on every k-th frame, set ``model`` up on ``dataset`` and carry the twin over
    (:mod:`gphdm.training.coarse`); the stage's record."""
    from gphdm.training.coarse import coarse_dataset, transfer

    started = time.perf_counter()
    iterations = COARSE_ITERATIONS if iterations is None else integer(iterations, "coarse_iterations", 1)
    small = coarse_dataset(dataset, k)
    if threads is None:  # the threads the stage on all points will use
        threads = 1 if dataset.n_points < SMALL_PROBLEM else torch.get_num_threads()
    twin = type(model)(**model.config, device=model.device)
    twin.fit(small, max_iterations=iterations, seed=seed, ftol=ftol, gtol=gtol, window=window, progress=progress,
             threads=threads, precondition=precondition)
    model.setup(dataset, seed=seed)
    transfer(twin, model, dataset, k)
    info = twin.fit_info
    nth = {1: "st", 2: "nd", 3: "rd"}.get(k % 10 if k % 100 not in (11, 12, 13) else 0, "th")
    return {"stage": f"coarse: every {k}{nth} frame", "points": int(twin.n_points), "iterations": info["iterations"],
            "seconds": time.perf_counter() - started, "objective": info["final_objective"],
            "converged": info["converged"], "stop_reason": info["stop_reason"],
            "preconditioner": info.get("preconditioner", "")}


def _refresh_preconditioner(model, optimizer, record, kind, anchor=None, count=True) -> None:
    """Build the preconditioner at ``anchor`` (flat parameters; default: the current point) and keep the
    anchor in the optimizer's state, so that a resumed fit rebuilds the very same one. A failed build is
    counted in ``record["preconditioner_failures"]`` (unless ``count`` is False: a resumed fit rebuilding one
    already counted) and the scalar scaling is used until the next refresh. Jitter its factorizations needed
    is counted apart (``preconditioner_jitter_count``, ``preconditioner_max_jitter``), once."""
    here = optimizer.state["x"]
    anchor = here if anchor is None else anchor
    try:
        set_flat_parameters(model, anchor)
        with separate_jitter() as jitter:  # the preconditioner's own jitter, apart from the objective's
            optimizer.preconditioner = make_preconditioner(model, split=kind == "two-level")
        if count and jitter.count:
            record["preconditioner_jitter_count"] = int(record.get("preconditioner_jitter_count", 0)) + jitter.count
            record["preconditioner_max_jitter"] = max(float(record.get("preconditioner_max_jitter", 0.0)), jitter.max)
    except (NumericalError, torch.linalg.LinAlgError):
        optimizer.preconditioner = None
        if count:
            record["preconditioner_failures"] = int(record.get("preconditioner_failures", 0)) + 1
    finally:
        set_flat_parameters(model, here)
    optimizer.state["aux"]["preconditioner_anchor"] = anchor.clone()


def _run(model, optimizer, record, cap, ftol, gtol, window, progress, checkpoint_path, checkpoint_every, callback,
         save_checkpoint, precondition):
    closure = make_closure(model)
    started = time.perf_counter()
    seconds_before = float(record["seconds"])
    if progress is None:
        import sys

        progress = sys.stderr.isatty()
    with record_jitter() as jitter:
        if not optimizer.state:
            f, g, terms = closure(flat_parameters(model))
            if g is None:
                raise NumericalError(f"the objective of {model.name} is not finite at the initial point")
            optimizer.initialize(flat_parameters(model), f, g)
            optimizer.extra = terms
        st = optimizer.state
        it = model.fitted_iterations
        record["preconditioner"] = {
            "two-level": f"two-level: dynamics prior curvature, each trajectory's translation and linear stretch "
                         f"scaled apart, rebuilt every {PRECONDITIONER_REFRESH} iterations",
            "dynamics": f"dynamics prior curvature{_curvature_kind(model)}, rebuilt every {PRECONDITIONER_REFRESH} iterations",
            "none": "none (scalar L-BFGS scaling)"}[precondition]
        saved_kind = st.get("aux", {}).get("preconditioner_kind")
        if saved_kind is not None and saved_kind != precondition:
            raise GPHDMError(f"this fit was started with precondition={saved_kind!r}; continue it with the same, "
                             f"not {precondition!r}")
        st.setdefault("aux", {})["preconditioner_kind"] = precondition
        if precondition != "none" and "preconditioner_anchor" in st.get("aux", {}):  # resumed: the same one
            _refresh_preconditioner(model, optimizer, record, precondition, st["aux"]["preconditioner_anchor"], count=False)
        bar = tqdm(total=cap, initial=min(it, cap), disable=not progress, desc=f"fit {model.name} D={model.latent_dim}",
                   dynamic_ncols=True, leave=False)
        rule = StoppingRule(ftol=ftol, gtol=gtol, window=window, scale=1.0)
        values = [-h["objective"] for h in model.history]  # the loss after each iteration so far

        def before_step(done):
            if precondition != "none" and done % PRECONDITIONER_REFRESH == 0:
                _refresh_preconditioner(model, optimizer, record, precondition)

        def after_step(done):
            set_flat_parameters(model, st["x"])
            model.fitted_iterations = done
            rec = {"iteration": done, **optimizer.extra, "evaluations": st["evaluations"],
                   "gradient_max": float(st["g"].abs().max()), "step": st["last_step"]}
            model.history.append(rec)
            if progress:
                bar.set_postfix(objective=f"{rec['objective']:.6g}", grad=f"{rec['gradient_max']:.1e}")
            bar.update(1)
            if callback is not None:
                callback(done, rec)
            if checkpoint_every and done % checkpoint_every == 0 and done < cap:
                _update_record(record, model, optimizer, jitter, seconds_before, started, False, "in progress")
                save_checkpoint(model, checkpoint_path, optimizer.state_dict(), record)

        try:
            outcome = minimize(optimizer, closure, rule, cap, values, done=it, before_step=before_step,
                               after_step=after_step)
            set_flat_parameters(model, st["x"])
            stop, converged = outcome.stop_reason, outcome.converged
        except KeyboardInterrupt:
            set_flat_parameters(model, st["x"])
            _update_record(record, model, optimizer, jitter, seconds_before, started, False, "interrupted")
            if checkpoint_path is not None:
                save_checkpoint(model, checkpoint_path, optimizer.state_dict(), record)
            raise
        finally:
            bar.close()
            model.invalidate()
        _update_record(record, model, optimizer, jitter, seconds_before, started, converged, stop)
    model.optimizer_state = optimizer.state_dict()
    if checkpoint_path is not None:
        save_checkpoint(model, checkpoint_path, model.optimizer_state, record)
    return model


def _gram_path(model) -> str:
    """Which code computed the Gram matrices: the fused numba loops, or the torch reference (numba missing,
    another device or dtype, or a kernel whose residual the loops do not know)."""
    from gphdm.kernels.stationary import use_fused

    fused = use_fused(model.Y, model.kernel_y.profile)
    return "fused CPU loops (numba)" if fused else ("torch reference (the fused loops need numba, CPU float64 "
                                                    "and a kernel residual they know)")


def _curvature_kind(model) -> str:
    """How the dynamics curvature is held: '' for the exact GP (Cholesky factors), the sparse GP's form otherwise."""
    return " (sparse GP: banded plus low rank, O(N M^2))" if model.dynamics and model.gp_x.name == "sparse" else ""


def _update_record(record, model, optimizer, jitter, seconds_before, started, converged, stop) -> None:
    st = optimizer.state
    record.update(converged=bool(converged), iterations=int(model.fitted_iterations), stop_reason=stop,
                  seconds=seconds_before + (time.perf_counter() - started), evaluations=int(st["evaluations"]),
                  restarts=int(st["restarts"]), nonfinite_trials=int(st["nonfinite_trials"]),
                  pairs_skipped=int(st.get("pairs_skipped", 0)), nondescent_restarts=int(st.get("nondescent_restarts", 0)),
                  wolfe_curvature_unmet=int(st.get("wolfe_curvature_unmet", 0)),
                  gram=_gram_path(model), gp=model.gp_y.describe(),
                  final_objective=-float(st["f"]), gradient_max=float(st["g"].abs().max()) if st["g"].numel() else 0.0,
                  optimizer=f"L-BFGS (history {optimizer.history}, strong Wolfe line search)")
    record["max_jitter"] = max(float(record.get("max_jitter", 0.0)), jitter.max)
    record["jitter_count"] = int(record.get("jitter_count", 0)) + jitter.count
    jitter.count, jitter.max = 0, 0.0  # counted into the record once
    # the stage on all the points (a continued or resumed fit goes on in it), after the coarse one if any
    earlier = list(record.get("coarse_stages", []))
    record["stages"] = earlier + [{"stage": "all points", "points": int(model.n_points), "iterations": record["iterations"],
                                   "seconds": record["seconds"] - sum(st["seconds"] for st in earlier),
                                   "objective": record["final_objective"], "converged": record["converged"],
                                   "stop_reason": stop, "preconditioner": record.get("preconditioner", "")}]
    model.fit_info = dict(record)
