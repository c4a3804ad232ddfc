"""Limited-memory BFGS with a strong-Wolfe line search, on a flat parameter vector.

The model's parameters are all unconstrained (hyperbolic latents in the chart x = Exp_mu0(v), the
back-constraints' weights, log-hyperparameters), so the plain quasi-Newton method applies, as in
GPy and the classic GPLVM codes. Written here rather than taken from torch.optim.LBFGS so that
its whole state (the point, its value and gradient, the curvature pairs) is a small dictionary
of tensors and numbers, saved in checkpoints: a resumed fit takes exactly the steps an
uninterrupted one takes.

Each :meth:`LBFGS.step` is one iteration: a search direction from the two-loop recursion
(Nocedal and Wright, Numerical Optimization, Alg. 7.4) with an initial inverse Hessian H0 that is either
the scalar (s'y / y'y) I or a caller's preconditioner (:class:`BlockPreconditioner`), a line search that satisfies the strong
Wolfe conditions (Alg. 3.5 and 3.6, cubic interpolation), and the curvature pair of the step.
Trial points where the objective is not finite are treated as too long a step and halved
(counted in ``nonfinite_trials``). A pair without positive curvature is not kept (counted in
``pairs_skipped``). A failed line search discards the curvature pairs once and retries along the
steepest descent (counted in ``restarts``); a second failure ends the iteration with ``ok=False``. A
direction that is not a descent direction (the curvature pairs no longer describe the objective) is
replaced by the steepest descent the same way, counted apart in ``nondescent_restarts``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

#: Sufficient decrease and curvature constants of the strong Wolfe conditions.
C1, C2 = 1e-4, 0.9


@dataclass
class StepResult:
    ok: bool  # a point with sufficient decrease was accepted
    evaluations: int
    message: str = ""


def _cubic_min(t1, f1, g1, t2, f2, g2, lo, hi):
    """Minimizer of the cubic through (t1, f1, g1), (t2, f2, g2), clipped to [lo, hi] (bisection if none)."""
    d1 = g1 + g2 - 3.0 * (f1 - f2) / (t1 - t2)
    sq = d1 * d1 - g1 * g2
    if sq >= 0.0 and math.isfinite(sq):
        d2 = math.copysign(math.sqrt(sq), t2 - t1)
        den = g2 - g1 + 2.0 * d2
        if den != 0.0:
            t = t2 - (t2 - t1) * (g2 + d2 - d1) / den
            if math.isfinite(t):
                return min(max(t, lo), hi)
    return 0.5 * (lo + hi)


class CoarseSplit:
    """A block's H0 operator M = P^-1 split into a coarse part and the rest, for separate scaling.

    ``solve(Q)`` applies P^-1 and ``multiply(Q)`` applies P to the columns of a [n, k] matrix (P SPD);
    ``basis`` [n, k] spans the coarse subspace. The coarse part is the P-orthogonal projection onto that
    span, M_c = V (V'PV)^-1 V', and the rest M - M_c; both are positive semi-definite and they add up
    to M. :class:`BlockPreconditioner` scales each part by its own secant (a two-level preconditioner
    whose two levels need not share one step scale).
    """

    def __init__(self, solve, multiply, basis: torch.Tensor):
        self.solve, self.multiply, self.basis = solve, multiply, basis
        C = basis.T @ multiply(basis)
        C = 0.5 * (C + C.T)
        C.diagonal().add_(1e-12 * float(C.diagonal().abs().mean()) + 1e-300)
        self.factor = torch.linalg.cholesky(C)

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        return self.solve(q[:, None])[:, 0]

    def coarse(self, q: torch.Tensor) -> torch.Tensor:
        """M_c q = V (V'PV)^-1 V'q."""
        return self.basis @ torch.cholesky_solve((self.basis.T @ q)[:, None], self.factor)[:, 0]

    def coarse_pair(self, s: torch.Tensor, y: torch.Tensor) -> float:
        """s'P M_c y: the curvature pair's product restricted to the coarse subspace (P-orthogonally)."""
        Ps = self.multiply(s[:, None])[:, 0]
        return float((self.basis.T @ Ps) @ torch.cholesky_solve((self.basis.T @ y)[:, None], self.factor)[:, 0])


class BlockPreconditioner:
    """H0 = blockdiag(gamma_b M_b) for consecutive blocks of the parameter vector.

    ``blocks`` is a list of (size, solve) pairs in the vector's order; ``solve(q) -> M_b q`` applies an
    SPD operator (an approximate inverse Hessian of that block up to scale), or None for the identity.
    Each block's scale gamma_b = s_b'y_b / y_b'M_b y_b comes from the newest curvature pair (the
    scalar L-BFGS scaling, per block); a block whose pair has no positive curvature takes the scale of
    the whole vector. A block whose solve is a :class:`CoarseSplit` is two: its coarse part M_c and the
    rest M - M_c, scaled by s'P M_c y / y'M_c y and (s_b'y_b - s'P M_c y) / (y_b'M_b y_b - y'M_c y).
    """

    def __init__(self, blocks):
        self.blocks = [(int(n), solve) for n, solve in blocks]

    def _parts(self, v):
        i = 0
        for n, solve in self.blocks:
            yield v[i : i + n], solve
            i += n

    def apply(self, q: torch.Tensor, s: torch.Tensor | None, y: torch.Tensor | None) -> torch.Tensor:
        if sum(n for n, _ in self.blocks) != q.numel():
            raise ValueError(f"the preconditioner's blocks cover {sum(n for n, _ in self.blocks)} entries, not {q.numel()}")
        mq = [(solve(part) if solve is not None else part.clone()) for part, solve in self._parts(q)]
        if s is None:
            return torch.cat(mq)
        my = [(solve(part) if solve is not None else part) for part, solve in self._parts(y)]
        sy = [float(a.dot(b)) for (a, _), (b, _) in zip(self._parts(s), self._parts(y))]
        ymy = [float(a.dot(b)) for (a, _), b in zip(self._parts(y), my)]
        whole = sum(sy) / sum(ymy) if sum(ymy) > 0 else 1.0
        scale = lambda a, b: a / b if a > 0 and b > 0 else whole
        out = []
        for (qb, solve), (sb, _), (yb, _), m, a, b in zip(self._parts(q), self._parts(s), self._parts(y), mq, sy, ymy):
            if isinstance(solve, CoarseSplit):
                mc = solve.coarse(qb)
                ac, bc = solve.coarse_pair(sb, yb), float(yb.dot(solve.coarse(yb)))
                out.append(scale(a - ac, b - bc) * (m - mc) + scale(ac, bc) * mc)
            else:
                out.append(scale(a, b) * m)
        return torch.cat(out)


class LBFGS:
    """L-BFGS minimizer of ``closure(x) -> (f, g, extra)`` over a flat float64 vector x.

    ``extra`` is whatever the closure wants kept for the accepted point (e.g. the objective's terms).
    ``preconditioner`` (a :class:`BlockPreconditioner`, settable between steps) replaces the scalar H0;
    it changes the path to the minimum, not the minimum. ``state["aux"]`` is kept for the caller (saved
    and restored with the state).
    """

    def __init__(self, history: int = 20, max_evaluations_per_step: int = 25):
        self.history = int(history)
        self.max_ls = int(max_evaluations_per_step)
        self.state: dict = {}
        self.preconditioner: BlockPreconditioner | None = None

    # -- state --------------------------------------------------------------------------------
    def initialize(self, x: torch.Tensor, f: float, g: torch.Tensor) -> None:
        self.state = {"x": x.clone(), "f": float(f), "g": g.clone(), "S": [], "Y": [], "iteration": 0,
                      "evaluations": 1, "restarts": 0, "nonfinite_trials": 0, "last_step": 0.0, "aux": {}}

    def state_dict(self) -> dict:
        st = dict(self.state)
        st["S"] = list(st.get("S", []))
        st["Y"] = list(st.get("Y", []))
        return {"history": self.history, "max_ls": self.max_ls, "state": st}

    def load_state_dict(self, sd: dict) -> None:
        self.history = int(sd["history"])
        self.max_ls = int(sd["max_ls"])
        st = dict(sd["state"])
        st["S"] = list(st["S"])
        st["Y"] = list(st["Y"])
        for key in ("iteration", "evaluations", "restarts", "nonfinite_trials"):
            st[key] = int(st[key])
        st["f"] = float(st["f"])
        st["last_step"] = float(st["last_step"])
        st["aux"] = dict(st.get("aux", {}))
        self.state = st

    # -- the iteration ------------------------------------------------------------------------
    def direction(self) -> torch.Tensor:
        """-H g by the two-loop recursion, H0 = (s'y / y'y) I from the newest pair, or the preconditioner's."""
        st = self.state
        q = -st["g"].clone()
        S, Y = st["S"], st["Y"]
        pre = self.preconditioner
        if not S:
            return q if pre is None else pre.apply(q, None, None)
        rho = [1.0 / float(y.dot(s)) for s, y in zip(S, Y)]
        alpha = [0.0] * len(S)
        for i in range(len(S) - 1, -1, -1):
            alpha[i] = rho[i] * float(S[i].dot(q))
            q.add_(Y[i], alpha=-alpha[i])
        if pre is None:
            q.mul_(float(S[-1].dot(Y[-1])) / float(Y[-1].dot(Y[-1])))
        else:
            q = pre.apply(q, S[-1], Y[-1])
        for i in range(len(S)):
            beta = rho[i] * float(Y[i].dot(q))
            q.add_(S[i], alpha=alpha[i] - beta)
        return q

    def step(self, closure) -> StepResult:
        """One iteration from the current point; on success the state moves to the accepted point."""
        st = self.state
        d = self.direction()
        gtd = float(st["g"].dot(d))
        if not (gtd < 0.0):  # not a descent direction (lost curvature information): steepest descent
            self._restart("nondescent_restarts")
            d = -st["g"].clone()
            gtd = float(st["g"].dot(d))
            if not (gtd < 0.0):
                return StepResult(False, 0, "the gradient is zero")
        t0 = 1.0 if st["S"] else min(1.0, 1.0 / max(float(st["g"].abs().sum()), 1e-300))
        found = self._line_search(closure, d, gtd, t0)
        if found is None and st["S"]:
            self._restart()
            d = -st["g"].clone()
            gtd = float(st["g"].dot(d))
            t0 = min(1.0, 1.0 / max(float(st["g"].abs().sum()), 1e-300))
            found = self._line_search(closure, d, gtd, t0)
        if found is None:
            return StepResult(False, self._ls_evals, "the line search found no point with sufficient decrease")
        t, f, g, extra = found
        if abs(float(g.dot(d))) > -C2 * gtd:  # sufficient decrease only (a budget-limited search): counted
            st["wolfe_curvature_unmet"] = st.get("wolfe_curvature_unmet", 0) + 1
        s = d * t
        y = g - st["g"]
        ys = float(y.dot(s))
        if ys > 1e-10 * float(y.dot(y)) and ys > 0.0:
            st["S"].append(s)
            st["Y"].append(y)
            if len(st["S"]) > self.history:
                st["S"].pop(0)
                st["Y"].pop(0)
        else:  # no positive curvature along the step: the pair is not kept (counted)
            st["pairs_skipped"] = st.get("pairs_skipped", 0) + 1
        st["x"] = st["x"] + s
        st["f"], st["g"] = float(f), g
        st["iteration"] += 1
        st["last_step"] = t
        self.extra = extra
        return StepResult(True, self._ls_evals)

    def _restart(self, counter: str = "restarts") -> None:
        """Discard the curvature memory, counted in ``counter`` (failed line searches: ``restarts``)."""
        self.state["S"], self.state["Y"] = [], []
        self.state[counter] = self.state.get(counter, 0) + 1

    def _evaluate(self, closure, d, t):
        self._ls_evals += 1
        self.state["evaluations"] += 1
        x = self.state["x"] + t * d
        f, g, extra = closure(x)
        f = float(f)
        if not math.isfinite(f) or g is None or not bool(torch.isfinite(g).all()):
            self.state["nonfinite_trials"] += 1
            return None
        return f, g, float(g.dot(d)), extra

    def _line_search(self, closure, d, gtd0, t):
        """Strong Wolfe line search along d from the current point; (t, f, g, extra) or None."""
        self._ls_evals = 0
        f0 = self.state["f"]
        t_prev, f_prev, gtd_prev, prev_point = 0.0, f0, gtd0, None
        while self._ls_evals < self.max_ls:
            ev = self._evaluate(closure, d, t)
            if ev is None:  # non-finite: step back towards the last finite trial
                t = t_prev + 0.5 * (t - t_prev)
                if t - t_prev <= 1e-16 * max(1.0, t):
                    return prev_point
                continue
            f, g, gtd, extra = ev
            point = (t, f, g, extra)
            if f > f0 + C1 * t * gtd0 or (prev_point is not None and f >= f_prev):
                return self._zoom(closure, d, f0, gtd0, t_prev, f_prev, gtd_prev, t, f, gtd, best=prev_point)
            if abs(gtd) <= -C2 * gtd0:
                return point
            if gtd >= 0.0:
                return self._zoom(closure, d, f0, gtd0, t, f, gtd, t_prev, f_prev, gtd_prev, best=point)
            t_new = _cubic_min(t_prev, f_prev, gtd_prev, t, f, gtd, t + 0.01 * (t - t_prev) + 1e-12, 10.0 * t)
            t_prev, f_prev, gtd_prev, prev_point = t, f, gtd, point
            t = t_new
        return prev_point

    def _zoom(self, closure, d, f0, gtd0, t_lo, f_lo, g_lo, t_hi, f_hi, g_hi, best=None):
        """Shrink [t_lo, t_hi] (t_lo: the lowest sufficient-decrease trial so far) to a strong Wolfe point."""
        lo_point = best
        while self._ls_evals < self.max_ls:
            a, b = min(t_lo, t_hi), max(t_lo, t_hi)
            if b - a <= 1e-12 * max(1.0, b):
                break
            margin = 0.1 * (b - a)
            t = _cubic_min(t_lo, f_lo, g_lo, t_hi, f_hi, g_hi, a + margin, b - margin)
            ev = self._evaluate(closure, d, t)
            if ev is None:
                t_hi, f_hi, g_hi = t, math.inf, 0.0
                continue
            f, g, gtd, extra = ev
            if f > f0 + C1 * t * gtd0 or f >= f_lo:
                t_hi, f_hi, g_hi = t, f, gtd
            else:
                if abs(gtd) <= -C2 * gtd0:
                    return t, f, g, extra
                if gtd * (t_hi - t_lo) >= 0.0:
                    t_hi, f_hi, g_hi = t_lo, f_lo, g_lo
                t_lo, f_lo, g_lo = t, f, gtd
                lo_point = (t, f, g, extra)
        # no strong Wolfe point within the budget: accept the best sufficient-decrease trial, if any
        if lo_point is not None and lo_point[0] > 0.0 and lo_point[1] < f0:
            return lo_point
        return None
