"""Motion generation from a trained model (paper Sec. IV, docs/math.md Sec. 5).

``generate(model, method, start, goal=None, steps=50, **kwargs)`` returns a :class:`Motion`: the latent
path, decoded through ``model.predict`` into joint angles (data mean added back) with the predictive
variance. Methods:

============== =========================================================== ==========================
method         what                                                        needs
============== =========================================================== ==========================
"mean"         recursive mean prediction with the dynamics GP              dynamics; goal optional
"conditional"  whole-path optimization of log p(Y*|X*) + log p(X*|X)       dynamics; goal
"pullback"     geodesic of the expected pullback metric E[G]               goal
"geodesic"     the plain hyperbolic geodesic (a straight line on R^D)      goal
============== =========================================================== ==========================

``start`` and ``goal`` are taxonomy class names (the Frechet mean of their anchored latents, see
:func:`~gphdm.generation.endpoints.class_point`) or latent points. Extra keyword arguments go to the
method: :func:`~gphdm.generation.mean_prediction.mean_prediction` (tol, goal_tol),
:func:`~gphdm.generation.conditional.conditional_path` (via, iterations, ftol),
:func:`~gphdm.generation.pullback.pullback_geodesic` (lam, iterations, init, ftol).
Every path is decoded by ``model.predict``; "pullback" and "geodesic" motions also carry their curve
energy under the expected pullback metric (``Motion.energy``). The methods, what each needs and how it is
called are one registry (:mod:`gphdm.generation.methods`): a new method is a module and an entry there.
"""

from __future__ import annotations

import inspect

import torch

from gphdm._validate import integer
from gphdm.errors import GPHDMError
from gphdm.generation.methods import METHODS, REGISTRY
from gphdm.generation.motion import Motion

__all__ = ["generate", "Motion", "expected_metric", "curve_energy", "METHODS", "class_point"]

def __getattr__(name):  # keep `import gphdm.generation` light: the methods load when used
    if name in ("expected_metric", "curve_energy"):
        from gphdm.generation import pullback

        return getattr(pullback, name)
    if name == "class_point":
        from gphdm.generation.endpoints import class_point

        return class_point
    raise AttributeError(f"module 'gphdm.generation' has no attribute {name!r}")


def _check_steps(steps) -> int:
    return integer(steps, "steps", 2)


def _check_kwargs(func, method: str, kwargs: dict, reserved=("model", "start", "goal", "steps")) -> None:
    allowed = [p for p in inspect.signature(func).parameters if p not in reserved and p != "return_info"]
    unknown = [k for k in kwargs if k not in allowed]
    if unknown:
        raise GPHDMError(f"method {method!r} got unknown option(s) {', '.join(map(repr, unknown))}; "
                         f"it accepts {', '.join(allowed) or 'none'}")


def decode(model, latent: torch.Tensor, method: str, start_label: str, goal_label: str, energy=None,
           info: dict | None = None, timing: str = "raw") -> Motion:
    """A :class:`Motion` for a latent path, retimed by ``timing`` (:func:`gphdm.generation.timing.retime`)
    and decoded through ``model.predict``."""
    from gphdm.generation.timing import retime

    timed, time, how = retime(model, latent.detach(), timing, start_label, goal_label)
    mean, var = model.predict(timed)
    raw = None if timing == "raw" else latent.detach().cpu()
    return Motion(latent=timed.detach().cpu(), mean=mean.cpu(), var=var.cpu(),
                  joint_names=list(model.dataset.joint_names), method=method, start=start_label,
                  goal=goal_label, energy=energy, info={**(info or {}), **how}, time=time, latent_raw=raw)


#: What every motion's ``info`` holds (more keys per method).
INFO_KEYS = ("method", "iterations", "converged", "stop_reason", "returned_start")


def generate(model, method: str, start, goal=None, steps: int = 50, timing: str = "data", **kwargs) -> Motion:
    """Generate a motion with ``method`` from ``start`` (to ``goal``) with ``steps`` latent points.

    ``timing``: how the points are placed in time (:mod:`gphdm.generation.timing`): ``"data"`` (the
    default: along the decoded arc length with the training motions' speed profile), ``"uniform"``
    (constant decoded speed) or ``"raw"`` (the method's own spacing); the method's path is kept as
    ``motion.latent_raw`` and ``motion.time`` is in frames of the training data.

    Raises :class:`GPHDMError` for an unknown method (listing the valid ones), ``steps`` < 2, a missing
    goal where the method needs one, "mean" / "conditional" on a model without dynamics, an unknown
    class or a class without data, and latent points off the manifold. Jitter added to a kernel matrix
    while generating is counted in ``motion.info`` (``jitter_count``, ``max_jitter``).
    """
    if not isinstance(method, str) or method not in METHODS:
        raise GPHDMError(f"unknown generation method {method!r}; valid methods: {', '.join(METHODS)}")
    from gphdm.generation.timing import TIMINGS

    if timing not in TIMINGS:
        raise GPHDMError(f"unknown timing {timing!r}; valid timings: {', '.join(TIMINGS)}")
    steps = _check_steps(steps)
    if REGISTRY[method].needs_dynamics and not model.dynamics:
        raise GPHDMError(f"method {method!r} needs a model with a dynamics prior; {model.name} has none "
                         f"(train with dynamics=True, or use 'pullback' or 'geodesic')")
    if REGISTRY[method].needs_goal and goal is None:
        raise GPHDMError(f"method {method!r} needs a goal (a taxonomy class or a latent point)")
    model._require_fitted()
    from gphdm.generation.endpoints import record_frechet_means
    from gphdm.models.gp import record_jitter

    with record_jitter() as jitter, record_frechet_means() as means:
        motion = _generate(model, method, start, goal, steps, kwargs, timing)
    if jitter.count:
        motion.info.update(jitter_count=jitter.count, max_jitter=jitter.max)
    if jitter.clamped:
        motion.info.update(variances_clamped=jitter.clamped, most_negative_variance=jitter.most_negative)
    if means["unconverged"]:
        motion.info.update(frechet_unconverged=means["unconverged"], frechet_last_step=means["last_step"])
    return motion


def _generate(model, method, start, goal, steps, kwargs, timing) -> Motion:
    from gphdm.generation.endpoints import point_label, resolve_point

    x0 = resolve_point(model, start, "start")
    x1 = None if goal is None else resolve_point(model, goal, "goal")
    labels = (point_label(start, x0), point_label(goal, x1))
    entry = REGISTRY[method]
    func = entry.load()
    _check_kwargs(func, method, kwargs)
    latent, info = func(model, x0, goal=x1, steps=steps, return_info=True, **kwargs)
    info.pop("history", None)
    energy = None
    if entry.energy:
        from gphdm.generation.pullback import curve_energy

        with torch.no_grad():
            energy = float(curve_energy(model, latent))
    info = {"method": method, "returned_start": False, **info}
    info = {k: (float(v) if isinstance(v, torch.Tensor) else v) for k, v in info.items()}
    return decode(model, latent, method, *labels, energy=energy, info=info, timing=timing)
