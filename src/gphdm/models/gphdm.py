"""GPLVM, GPDM, GPHLVM and GPHDM behind one class (paper Sec. II-III, docs/math.md Sec. 4).

Two switches give the four models of the paper's Table I:

=============  ==============  ============
geometry       dynamics=False  dynamics=True
=============  ==============  ============
"euclidean"    GPLVM           GPDM
"hyperbolic"   GPHLVM          GPHDM
=============  ==============  ============

The MAP objective (Eq. (22), Sec. III-C) is
    beta1 log p(Y | X) + beta2 log p(X) - beta3 stress(X) + log-priors(theta),
divided by the number of samples N (as the authors' code does). Without dynamics, log p(X) is the
wrapped-Gaussian prior N_H(x_n; mu0, I) of every point.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from gphdm._validate import choice, integer, number
from gphdm.errors import GPHDMError
from gphdm.kernels import DEFAULT_KERNEL, kernel_names, make_kernel
from gphdm.kernels.graph import graph_matern_kernel
from gphdm.manifolds import make_manifold
from gphdm.manifolds.select import geometry_name
from gphdm.models import priors
from gphdm.models.dynamics import local_steps, step_indices
from gphdm.models.gp import record_jitter
from gphdm.models.latents import BackConstrainedLatents, FreeLatents, sample_classes
from gphdm.models.noise import GaussianNoise
from gphdm.models.objective import map_objective_terms
from gphdm.models.gp_registry import make_gaussian_process
from gphdm.models.stress import anchors, graph_distance_matrix

MODEL_NAMES = {("euclidean", False): "GPLVM", ("euclidean", True): "GPDM",
               ("hyperbolic", False): "GPHLVM", ("hyperbolic", True): "GPHDM"}
#: The back-constraint map's kernels: an RBF of the joint angles, or that RBF times a taxonomy class kernel.
BACK_CONSTRAINT_KERNELS = ("data", "taxonomy")


#: Noise floors, relative to the variance of each GP's targets (the data for the likelihood, the latent
#: steps at initialization for the dynamics prior): sigma^2 = floor + exp(raw). GPyTorch's Gaussian
#: likelihood, which the paper's authors' code builds on, constrains the noise variance to >= 1e-4 on
#: (standardized) targets; this is the same bound, free of the data's units. Without it the dynamics
#: noise of a free-latent GPHDM falls without limit (1e-8 of the step variance after 2,000 L-BFGS
#: iterations on the built-in data, the objective still rising) and the MAP objective has no maximum.
NOISE_FLOOR = 1e-4


def model_defaults() -> dict:
    """{option: default} of :class:`GPHDM`'s constructor: the one definition of the model's defaults, which
    the command line's options read."""
    import inspect

    return {n: q.default for n, q in inspect.signature(GPHDM.__init__).parameters.items()
            if q.default is not inspect.Parameter.empty}


class GPHDM(nn.Module):
    """A Gaussian-process latent variable model with optional dynamics on a hyperbolic or flat latent space.

    Parameters
    ----------
    latent_dim : int
        D, the latent dimension (points have D + 1 Lorentz coordinates in the hyperbolic case).
    geometry : "hyperbolic" or "euclidean"
    dynamics : bool
        Use the (hyperbolic) dynamics prior (GPDM / GPHDM) instead of an i.i.d. latent prior.
    back_constraints : bool
        Latents as a kernel map of the data, x_t = Exp_mu0((0, sum_m w_m k(y_t, y_m))) (the back-constraint map of Sec. III-C).
    back_constraint_kernel : "data" or "taxonomy"
        The map's kernel: "data" (the default), an RBF of the joint angles; "taxonomy", that RBF times
        the graph Matérn kernel (nu 2.5, lengthscale 1.5) of the samples' taxonomy classes, the
        taxonomy-based back-constraints of the GPHLVM authors' code (:mod:`gphdm.models.latents`).
        Needs ``back_constraints=True``.
    likelihood_weight, dynamics_weight, stress_weight : float
        beta1, beta2, beta3 of Eq. (22), Sec. III-C. ``dynamics_weight="balanced"`` (the default) is Dy/D for a
        model with dynamics (the likelihood's Dy joint columns against the prior's D latent columns, as
        the balanced GPDM of Urtasun et al. 2006) and 1 without; it is resolved when data are attached
        (``model.resolved_dynamics_weight``). The paper's literal beta2 = 1 is ``dynamics_weight=1``. ``stress_weight=None`` means 60 N (the ratio 5500 / 94 of
        the authors' GPHLVM experiment, per sample).
    graph_radius : float or None
        Rescale the taxonomy distances so that the largest equals this (None keeps them). The default 5
        is the value of the GPHLVM authors' grasp experiments.
    gp : "exact" or "sparse"
        How the likelihood and the dynamics prior are computed (:mod:`gphdm.models.posterior`): the exact
        GP (the default, and the reference at the paper's scale), or Titsias' inducing-point bound
        (:mod:`gphdm.models.sparse`) for tens of thousands of samples, O(N M^2) per evaluation.
    inducing : int or None
        The sparse GP's number of inducing points per GP (default 256; at most the number of inputs).
        Only with ``gp="sparse"``.
    kernel : str
        The covariance of both GPs by name (:mod:`gphdm.kernels.registry`): "heat" (the default), the
        squared exponential of the geometry, the exact heat kernel of H^D (Sec. III-A) or the RBF on R^D;
        a kernel of your own after ``gphdm.kernels.register_kernel``.
    device : torch device for every tensor of the model (default cpu).
    """

    def __init__(self, latent_dim: int, geometry: str = "hyperbolic", dynamics: bool = True,
                 back_constraints: bool = False, likelihood_weight: float = 1.0, dynamics_weight="balanced",
                 stress_weight: float | None = None, graph_radius: float | None = 5.0,
                 back_constraint_lengthscale: float | None = None, back_constraint_kernel: str = "data",
                 gp: str = "exact", inducing: int | None = None, kernel: str = DEFAULT_KERNEL, device="cpu"):
        super().__init__()
        latent_dim = integer(latent_dim, "latent_dim", 1)
        self.config = {
            "latent_dim": int(latent_dim), "geometry": geometry_name(geometry), "dynamics": bool(dynamics),
            "back_constraints": bool(back_constraints),
            "likelihood_weight": number(likelihood_weight, "likelihood_weight"),
            "dynamics_weight": "balanced" if isinstance(dynamics_weight, str) and dynamics_weight.strip().lower() == "balanced"
            else number(dynamics_weight, "dynamics_weight (a number or 'balanced')", allow_zero=True),
            "stress_weight": None if stress_weight is None else number(stress_weight, "stress_weight", allow_zero=True),
            "graph_radius": None if graph_radius is None else number(graph_radius, "graph_radius", allow_zero=False),
            "back_constraint_lengthscale": None if back_constraint_lengthscale is None
            else number(back_constraint_lengthscale, "back_constraint_lengthscale", allow_zero=False),
            "back_constraint_kernel": choice(back_constraint_kernel, "back_constraint_kernel", BACK_CONSTRAINT_KERNELS),
            "gp": str(gp).strip().lower(),
            "inducing": None if inducing is None else integer(inducing, "inducing", 1),
            "kernel": choice(kernel, "kernel", kernel_names()),
        }
        if self.config["back_constraint_kernel"] != "data" and not self.config["back_constraints"]:
            raise GPHDMError(f"back_constraint_kernel={self.config['back_constraint_kernel']!r} needs "
                             "back_constraints=True (free latents have no kernel map)")
        self.manifold = make_manifold(geometry, int(latent_dim))
        self.device = torch.device(device)
        # the noises first: the optimizer's parameter order (and older checkpoints' L-BFGS state) is
        # the likelihood's noise, the dynamics noise, then the kernels, the GPs and the latents
        self.likelihood_noise = GaussianNoise()
        if dynamics:
            self.dynamics_noise = GaussianNoise(int(latent_dim))
        self.kernel_y = make_kernel(self.manifold, self.config["kernel"])
        if dynamics:
            self.kernel_x = make_kernel(self.manifold, self.config["kernel"])
        # the likelihood's GP and the dynamics prior's: modules of the model (a sparse GP's inducing points)
        self.gp_y = make_gaussian_process(self.config["gp"], self.config["inducing"])
        if dynamics:
            self.gp_x = make_gaussian_process(self.config["gp"], self.config["inducing"])
        self.dataset = None
        self.fitted_iterations = 0
        self.history: list[dict] = []
        self.prediction_jitter = 0.0
        self.fit_info: dict | None = None  # the training record of the last fit (gphdm.training.fit)
        self.optimizer_state: dict | None = None
        self._cache = None
        self.to(self.device)

    # -- identity ---------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        c = self.config
        kind = " (taxonomy back-constrained)" if c["back_constraint_kernel"] == "taxonomy" else " (back-constrained)"
        return MODEL_NAMES[(c["geometry"], c["dynamics"])] + (kind if c["back_constraints"] else "")

    @property
    def gp(self):
        """The likelihood's GP (:class:`gphdm.models.posterior.GaussianProcess`; ``gp_x`` is the dynamics prior's)."""
        return self.gp_y

    @property
    def geometry(self) -> str:
        return self.config["geometry"]

    @property
    def latent_dim(self) -> int:
        return self.config["latent_dim"]

    @property
    def dynamics(self) -> bool:
        return self.config["dynamics"]

    def __repr__(self) -> str:
        state = f"fitted {self.fitted_iterations} iterations on {self.n_points} points" if self.dataset is not None else "not fitted"
        return f"<{self.name} {self.geometry} D={self.latent_dim}: {state}>"

    # -- data -------------------------------------------------------------------------------------
    @property
    def n_points(self) -> int:
        return 0 if self.dataset is None else int(self.Y.shape[0])

    def setup(self, dataset, seed: int = 0) -> "GPHDM":
        """Attach the data and initialize latents and hyperparameters (paper Sec. V-A)."""
        from gphdm.models.init import embed_nodes, initial_latents

        gen = torch.Generator().manual_seed(int(seed))
        self.attach(dataset)
        lengths, nodes = self.lengths, self.anchor_nodes
        src, dst = self.step_src, self.step_dst
        N = self.Y.shape[0]
        # initialization: stress embedding of the anchored nodes, geodesics in between
        unique = sorted(set(nodes), key=nodes.index)
        Dg = graph_distance_matrix(dataset.taxonomy, unique, self.config["graph_radius"])
        root = unique.index(dataset.taxonomy.root) if dataset.taxonomy.root in unique else None
        pos = embed_nodes(self.manifold, Dg, root, generator=gen)
        X0 = initial_latents(self.manifold, {n: pos[i] for i, n in enumerate(unique)}, lengths,
                             self.start_nodes, self.end_nodes, generator=gen).to(self.device)
        self._init_latent_parameters(X0)
        self.gp_y.initialize(X0)
        if self.dynamics:
            self.gp_x.initialize(X0[src])
        # hyperparameters from the data scale
        var_y = float(self.Y.var(0).mean()) if N > 1 else 1.0
        self.kernel_y.outputscale = var_y
        self.kernel_y.lengthscale = 1.0
        self.kernel_y.outputscale_prior = priors.LogNormalPrior(math.log(var_y), priors.OUTPUTSCALE.scale)
        self.likelihood_noise.initialize(1e-2 * var_y, NOISE_FLOOR * var_y)
        if self.dynamics:
            with torch.no_grad():
                steps = local_steps(self.manifold, X0[src], X0[dst])
                var_x = float((steps * steps).mean()) + 1e-12
            self.kernel_x.outputscale = var_x
            self.kernel_x.lengthscale = 1.0
            self.kernel_x.outputscale_prior = priors.LogNormalPrior(math.log(var_x), priors.OUTPUTSCALE.scale)
            self.dynamics_noise.initialize(0.1 * var_x, NOISE_FLOOR * var_x)
        self.stress_weight = self.config["stress_weight"] if self.config["stress_weight"] is not None else 60.0 * N
        self._cache = None
        return self

    def attach(self, dataset) -> None:
        """Store the data and everything derived from it (no initialization)."""
        lengths = [int(t.shape[0]) for t in dataset.trajectories]
        if self.dynamics:
            short = [i for i, T in enumerate(lengths) if T < 2]
            if short:
                raise GPHDMError(
                    f"the dynamics prior needs trajectories of at least 2 samples; trajectory {short[0]} "
                    f"has {lengths[short[0]]} (use dynamics=False for static poses)"
                )
        dev, f64 = self.device, torch.float64
        self.dataset = dataset
        self.lengths = lengths
        beta2 = self.config["dynamics_weight"]
        if beta2 == "balanced":
            beta2 = float(dataset.dim) / self.latent_dim if self.dynamics else 1.0
        self.resolved_dynamics_weight = float(beta2)
        self.start_nodes, self.end_nodes = list(dataset.start_nodes), list(dataset.end_nodes)
        Yraw = torch.cat([torch.as_tensor(t, dtype=f64) for t in dataset.trajectories]).to(dev)
        self.register_buffer("y_mean", Yraw.mean(0))
        self.register_buffer("Y", Yraw - self.y_mean)
        idx, nodes = anchors(lengths, self.start_nodes, self.end_nodes)
        self.anchor_nodes = nodes
        self.register_buffer("anchor_index", torch.as_tensor(idx, device=dev))
        self.register_buffer("graph_dist", torch.as_tensor(
            graph_distance_matrix(dataset.taxonomy, nodes, self.config["graph_radius"]), dtype=f64, device=dev))
        src, dst, first = step_indices(lengths)
        self.register_buffer("step_src", src.to(dev))
        self.register_buffer("step_dst", dst.to(dev))
        self.register_buffer("step_first", first.to(dev))
        self.gp_y.prepare(self.manifold, Yraw.shape[0], dev)
        if self.dynamics:
            self.gp_x.prepare(self.manifold, int(src.shape[0]), dev)
        self._cache = None

    def _init_latent_parameters(self, X0: torch.Tensor, bc_lengthscale: float | None = None) -> None:
        """The latent parametrization (:mod:`gphdm.models.latents`), initialized at the points X0;
        ``bc_lengthscale`` replaces the configured back-constraint lengthscale (a loaded model's)."""
        if self.config["back_constraints"]:
            ls = bc_lengthscale if bc_lengthscale is not None else self.config["back_constraint_lengthscale"]
            self.latent_map = BackConstrainedLatents(self.manifold, self.Y, X0, ls, self._class_kernel())
        else:
            self.latent_map = FreeLatents(self.manifold, X0)

    def _class_kernel(self) -> torch.Tensor | None:
        """[N, N] graph Matérn kernel of the samples' taxonomy classes (taxonomy-based back-constraints), or None."""
        if self.config["back_constraint_kernel"] != "taxonomy":
            return None
        taxonomy = self.dataset.taxonomy
        K = graph_matern_kernel(taxonomy.laplacian())
        idx = torch.as_tensor([taxonomy.index(c) for c in sample_classes(
            self.lengths, self.start_nodes, self.end_nodes, taxonomy.root)])
        return K[idx][:, idx].to(self.device)

    @property
    def bc_lengthscale(self) -> float | None:
        """The back-constraint map's RBF lengthscale (None for free latents)."""
        return getattr(getattr(self, "latent_map", None), "lengthscale", None)

    def _require_fitted(self):
        if self.dataset is None:
            raise GPHDMError("the model has no data yet: call fit(dataset) (or gphdm.load a trained model) first")

    # -- latents ------------------------------------------------------------------------------------
    def latent_matrix(self) -> torch.Tensor:
        """The stacked latent points X [N, A] (a function of the weights when back-constrained)."""
        self._require_fitted()
        return self.latent_map()

    @property
    def latent(self) -> torch.Tensor:
        """The stacked latent points X [N, A], detached (see :meth:`latent_matrix`)."""
        return self.latent_matrix().detach()

    @property
    def latents(self) -> list[torch.Tensor]:
        """One [T_i, A] tensor of latent points per training trajectory (detached)."""
        X = self.latent_matrix().detach()
        return list(torch.split(X, self.lengths))

    @property
    def noise_y(self) -> torch.Tensor:
        """sigma_y^2 = floor + exp(raw) (see NOISE_FLOOR and :mod:`gphdm.models.noise`)."""
        return self.likelihood_noise.variance

    @property
    def noise_x(self) -> torch.Tensor:
        """sigma_{x,d}^2 = floor + exp(raw_d), one per latent dimension."""
        return self.dynamics_noise.variance

    # -- objective ----------------------------------------------------------------------------------
    def objective_terms(self, X: torch.Tensor | None = None) -> dict:
        """Every term of the MAP objective (unweighted) and 'objective', the weighted total / N
        (:func:`gphdm.models.objective.map_objective_terms`).

        ``X`` replaces the model's own latent points (an optimizer that works on the points directly).
        """
        return map_objective_terms(self, self.latent_matrix() if X is None else X)

    def loss(self) -> torch.Tensor:
        """The negated objective, to minimize."""
        return -self.objective_terms()["objective"]

    # -- prediction --------------------------------------------------------------------------------
    def invalidate(self) -> None:
        """Forget cached factorizations (call after changing parameters by hand)."""
        self._cache = None

    def _posteriors(self):
        """(likelihood posterior, dynamics posterior or None), computed once (no grad)."""
        self._require_fitted()
        if self._cache is None:
            with torch.no_grad(), record_jitter() as jitter:
                X = self.latent_matrix().detach().clone()
                post_y = self.gp_y.posterior(self.kernel_y, X, self.Y, self.noise_y, "likelihood kernel matrix")
                post_x = None
                if self.dynamics:
                    X_in = X[self.step_src]
                    steps = local_steps(self.manifold, X_in, X[self.step_dst])
                    post_x = self.gp_x.posterior(self.kernel_x, X_in, steps, self.noise_x, "dynamics kernel matrix")
            # jitter the prediction's factorizations needed (0 when none): the CLI reports it
            self.prediction_jitter = jitter.max
            self._cache = (post_y, post_x)
        return self._cache

    def posterior(self):
        """The likelihood GP's posterior (:class:`gphdm.models.posterior.Posterior`): training latents
        ``.inputs`` [N, A], centered data ``.targets``; mean and variance at new latent points."""
        return self._posteriors()[0]

    def dynamics_posterior(self):
        """The dynamics prior's posterior: inputs x_t [S, A], targets the local steps [S, D], one noise
        group per latent dimension (Eq. (24), Sec. IV-A)."""
        if not self.dynamics:
            raise GPHDMError(f"{self.name} has no dynamics prior: train with dynamics=True to predict steps")
        return self._posteriors()[1]

    def check_latent_points(self, X, name: str = "X") -> torch.Tensor:
        """Validate latent points given by a user (shape, finiteness, on the manifold)."""
        X = torch.as_tensor(X)
        X = self.manifold.check_points(X.to(dtype=torch.float64, device=self.device), name)
        return X

    def predict(self, X, include_noise: bool = False):
        """GP posterior mean [M, Dy] (data mean added back) and variance [M] of y at latent points X [M, A]
        (the GP posterior, Sec. II; docs/math.md Sec. 4)."""
        post = self.posterior()
        X = self.check_latent_points(X)
        squeeze = X.dim() == 1
        X = X.reshape(-1, X.shape[-1])
        with torch.no_grad():
            ks = post.cross(X)
            mean = post.mean(X, ks) + self.y_mean
            var = post.variance(X, ks)[:, 0]
            if include_noise:
                var = var + self.noise_y
        return (mean[0], var[0]) if squeeze else (mean, var)

    def predict_differentiable(self, X: torch.Tensor):
        """Posterior mean (centered) and variance of y at X, differentiable in X (for generation)."""
        post = self.posterior()
        ks = post.cross(X)
        return post.mean(X, ks), post.variance(X, ks)[:, 0]

    def dynamics_step(self, x, differentiable: bool = False):
        """Conditional mean m~* [M, D] and variance [M, D] (noise included) of the next local step at
        x [M, A] (as in Eq. (24), Sec. IV-A)."""
        post = self.dynamics_posterior()
        if not differentiable:
            x = self.check_latent_points(x, "x")
        x = x.reshape(-1, x.shape[-1])
        ctx = torch.enable_grad() if differentiable else torch.no_grad()
        with ctx:
            ks = post.cross(x)
            return post.mean(x, ks), post.variance(x, ks) + post.noise

    # -- files -----------------------------------------------------------------------------------------
    def save(self, path) -> None:
        """Write the model (configuration, parameters, data, taxonomy) to ``path`` atomically."""
        from gphdm.models.serialization import save

        save(self, path)
