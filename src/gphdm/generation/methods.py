"""The registry of generation methods: one entry per method, read by ``generate``, the command line and the
reports (paper Sec. IV).

A method is a function ``f(model, start, goal, steps=..., return_info=True, **options) -> (latent [steps, A],
info)`` (``goal`` None for a method that needs none) and a :class:`GenerationMethod` entry here saying what it
needs and how it is called. Adding a method is one module with its function and one entry in ``REGISTRY``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field


@dataclass(frozen=True)
class GenerationMethod:
    name: str  # the ``method`` argument of ``model.generate`` and ``--method``
    title: str  # in text: logs, tables, figure titles
    function: str  # "module:function" under gphdm.generation, imported when used
    needs_goal: bool  # False: a free rollout from the start (it cannot aim; a goal only stops it; it may stop early)
    needs_dynamics: bool
    energy: bool = False  # the motion carries its curve energy under the expected pullback metric
    quick_options: dict = field(default_factory=dict)  # smaller budgets under ``gphdm demo --quick``
    description: str = ""  # the demo report's paragraph

    def load(self):
        module, _, name = self.function.partition(":")
        return getattr(importlib.import_module(f"gphdm.generation.{module}"), name)


REGISTRY: dict[str, GenerationMethod] = {m.name: m for m in (
    GenerationMethod(
        "mean", "mean prediction", "mean_prediction:mean_prediction", needs_goal=False, needs_dynamics=True,
        description="Mean prediction (Eq. (24), Sec. IV-A): from the start point, each next point maximizes "
                    "the dynamics prior's wrapped conditional density. It follows the learned flow of the training "
                    "motions outwards and slows down where they end; it cannot aim at a goal (the goal only stops it "
                    "once it comes close)."),
    GenerationMethod(
        "conditional", "conditional optimization", "conditional:conditional_path", needs_goal=True,
        needs_dynamics=True, quick_options={"iterations": 80},
        description="Conditional optimization (Eq. (25), Sec. IV-A): the free points between the "
                    "fixed start and goal maximize the joint density of the decoded poses and the dynamics "
                    "prior, starting from the geodesic. The dynamics prior is directional (the training motions "
                    "all run outwards from rest), so a path between two grasps may be pulled towards the "
                    "training flow or away from the data."),
    GenerationMethod(
        "pullback", "pullback-metric geodesic", "pullback:pullback_geodesic", needs_goal=True, needs_dynamics=False,
        energy=True, quick_options={"iterations": 100},
        description="Pullback-metric geodesic (Eqs. (29)-(30), Sec. IV-B): the shortest "
                    "path under the expected metric of the decoder, which makes travel through regions without "
                    "data expensive (the decoder's variance term). It bends to stay on the data support, so its "
                    "decoded motion has low uncertainty and poses like the training grasps."),
    GenerationMethod(
        "geodesic", "hyperbolic geodesic", "geodesic:geodesic_path", needs_goal=True, needs_dynamics=False,
        energy=True,
        description="The plain hyperbolic geodesic: the shortest path in the Poincaré disk, blind to the data. It "
                    "cuts across the training trajectories and through empty regions, where the decoded poses "
                    "revert towards the data mean with a wide uncertainty band (the paper's Fig. 3)."),
)}

#: The method names, in the registry's order.
METHODS = tuple(REGISTRY)
#: Each method's title, for text.
METHOD_TITLES = {name: m.title for name, m in REGISTRY.items()}
