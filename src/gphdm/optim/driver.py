"""One optimization driver: the iteration loop around :class:`gphdm.optim.LBFGS` and its stopping rule,
shared by training (:mod:`gphdm.training.fit`) and the path optimizers (:mod:`gphdm.generation._path_optimizer`).

The rule (:class:`StoppingRule`), checked before every iteration:

- converged: the largest gradient entry is at most ``gtol``; or the objective's change over the last
  ``window`` iterations, |f_k - f_{k-window}| / max(|f_k|, ``scale``), is at most ``ftol``;
- converged at the objective's precision floor: the line search found no decrease right after an
  iteration that changed the objective by at most ``floor`` x ``ftol`` (relative);
- not converged: ``max_iterations`` reached, or the line search found no decrease (also along the steepest
  descent) where the objective was still changing.

``scale`` is the objective's natural size below which a relative change means nothing: 1 for the training
objective (per sample, O(1) to O(100)), the smallest positive float for a path's energy, which may be
small in every unit.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class StoppingRule:
    ftol: float
    gtol: float
    window: int
    scale: float = 1.0
    floor: float = 1e-3

    def change(self, values) -> float | None:
        """|f_k - f_{k-window}| / max(|f_k|, scale) over ``values`` (None before ``window`` + 1 of them)."""
        if len(values) <= self.window:
            return None
        now, then = values[-1], values[-1 - self.window]
        return abs(now - then) / max(abs(now), self.scale)

    def converged(self, values, gmax: float) -> str | None:
        """The reason the rule says converged, or None."""
        if self.gtol > 0 and gmax <= self.gtol:
            return f"converged: largest gradient entry {gmax:.2g} <= gtol {self.gtol:g}"
        change = self.change(values)
        if self.ftol > 0 and change is not None and change <= self.ftol:
            return (f"converged: the objective changed by {change:.2g} (relative) in the last {self.window} "
                    f"iterations, <= ftol {self.ftol:g}")
        return None

    def distance(self, values) -> str:
        """How far from the ftol rule the objective still is, for a stop reason ('' before ``window`` iterations)."""
        change = self.change(values)
        if self.ftol <= 0 or change is None:
            return ""
        return (f" (the objective still changed by {change:.2g}, relative, in the last {self.window} iterations; "
                f"the rule needs <= {self.ftol:g})")

    def at_precision_floor(self, values) -> float | None:
        """The last iteration's relative change when it is at most ``floor`` x ``ftol`` (else None)."""
        if len(values) < 2:
            return None
        last = abs(values[-1] - values[-2]) / max(abs(values[-1]), self.scale, 1e-300)
        return last if last <= self.floor * self.ftol else None


@dataclass
class Outcome:
    stop_reason: str
    converged: bool
    iterations: int  # iterations done in all (``done`` given to :func:`minimize` included)


def minimize(optimizer, closure, rule: StoppingRule, max_iterations: int, values: list, done: int = 0,
             before_step=None, after_step=None) -> Outcome:
    """Run ``optimizer.step(closure)`` (an initialized :class:`gphdm.optim.LBFGS`) until the rule or the cap.

    ``values``: the objective after each iteration so far (appended to here, one per accepted iterate; the
    caller may start it with the initial value). ``done``: iterations already run (a resumed fit).
    ``before_step(done)`` is called before each step (e.g. to rebuild a preconditioner), ``after_step(done)``
    after each accepted one.
    """
    st = optimizer.state
    while True:
        gmax = float(st["g"].abs().max()) if st["g"].numel() else 0.0
        reason = rule.converged(values, gmax)
        if reason is not None:
            return Outcome(reason, True, done)
        if done >= max_iterations:
            return Outcome(f"max_iterations {max_iterations} reached before convergence{rule.distance(values)}", False,
                           done)
        if before_step is not None:
            before_step(done)
        result = optimizer.step(closure)
        if not result.ok:
            last = rule.at_precision_floor(values)
            if last is not None:
                return Outcome(f"converged: the objective's precision floor (the last iteration changed it by "
                               f"{last:.1e}, relative; then {result.message})", True, done)
            return Outcome(f"stopped: {result.message} (largest gradient entry {gmax:.2g})", False, done)
        done += 1
        values.append(float(st["f"]))
        if after_step is not None:
            after_step(done)
