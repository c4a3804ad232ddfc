"""Shared helpers of the ``gphdm`` subcommands; each subcommand lives in its own module
(:mod:`.train`, :mod:`.evaluate`, :mod:`.generate`, :mod:`.plot`, :mod:`.demo`, :mod:`.compare`).

Each ``cmd_<name>(args, signals)`` takes the parsed arguments and returns the exit status; bad input
raises :class:`~gphdm.errors.GPHDMError`, which :func:`gphdm.cli.main.main` turns into one line on stderr.
Progress goes to stderr (one line per stage, with the elapsed time); results go to stdout.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path

from gphdm._files import atomic_write_text  # noqa: F401  (re-exported for compare)
from gphdm.errors import GPHDMError
from gphdm.generation.methods import METHOD_TITLES, METHODS  # noqa: F401  (the registry, re-exported for the commands)
from gphdm.training.fit import COARSE_ITERATIONS, DEFAULT_MAX_ITERATIONS  # noqa: F401  (re-exported for main and demo)

#: Every command trains to convergence, capped by the one default of fit(); --quick caps lower.
DEMO_QUICK_ITERATIONS = 60

#: Set by :func:`gphdm.cli.main.main` when it chose one thread for a busy machine (shown in the log);
#: read it at call time as ``context.THREADS_NOTE`` (a ``from`` import would copy the old value).
THREADS_NOTE = ""
#: The --threads the user gave (None: fit() chooses), set by :func:`gphdm.cli.main.main`.
THREADS_GIVEN = None


# ---------------------------------------------------------------------------------- helpers
class Interrupted(Exception):
    """Raised by a command that handled an interrupt itself and already said what it did; carries the
    exit status (130 for SIGINT, 143 for SIGTERM). Defined here, not in ``main``, so that it is one class
    also when ``main`` runs as ``python -m gphdm.cli.main``."""

    def __init__(self, status: int):
        super().__init__(status)
        self.status = status


class Log:
    """One line per stage on stderr: ``gphdm <command>: [  12.3 s] <message>``."""

    def __init__(self, command: str, stream=None):
        self.command = command
        self.stream = stream if stream is not None else sys.stderr
        self.t0 = time.perf_counter()

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def __call__(self, message: str) -> None:
        say(f"gphdm {self.command}: [{self.elapsed:7.1f} s] {message}", self.stream)


def say(text: str, stream=None) -> None:
    """Print a line, replacing what the stream's encoding cannot show (e.g. a plain-ASCII terminal)."""
    stream = stream if stream is not None else sys.stdout
    enc = getattr(stream, "encoding", None) or "utf-8"
    try:
        text.encode(enc)
    except (UnicodeEncodeError, LookupError):
        text = text.encode(enc, errors="replace").decode(enc, errors="replace")
    print(text, file=stream, flush=True)


def json_clean(obj):
    """``obj`` with NaN/inf floats as None, tensors and numpy scalars as Python numbers (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): json_clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_clean(v) for v in obj]
    if hasattr(obj, "tolist") and not isinstance(obj, (str, bytes)):
        return json_clean(obj.tolist())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return obj


def write_json(path, obj) -> Path:
    """Write ``obj`` as indented strict JSON (atomically)."""
    return atomic_write_text(path, json.dumps(json_clean(obj), indent=2, allow_nan=False) + "\n")


def output_folder(path, option: str = "--out") -> Path:
    """Create the folder ``path`` (and parents); a clear error if it is a file or cannot be made."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise GPHDMError(f"{option} {p}: exists and is not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GPHDMError(f"{option} {p}: cannot create the folder ({exc.strerror})") from None
    if not os.access(p, os.W_OK):
        raise GPHDMError(f"{option} {p}: the folder is not writable")
    return p


def check_writable(path: Path, option: str = "--out") -> None:
    """Refuse an output whose folder does not exist or cannot be written, before any work is done."""
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.exists():
        raise GPHDMError(f"{option} {path}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise GPHDMError(f"{option} {path}: the folder {parent} is not writable")


def save_model_or_fallback(model, out: Path, log) -> Path:
    """Save the trained model to ``out``; if that fails, to ./<name> (then ./gphdm-model-<pid>.pt) and say where."""
    try:
        model.save(out)
        return out
    except OSError as exc:
        for alt in (Path.cwd() / out.name, Path.cwd() / f"gphdm-model-{os.getpid()}.pt"):
            if alt.resolve() == out.resolve():
                continue
            try:
                model.save(alt)
            except OSError:
                continue
            log(f"could not write {out} ({exc.strerror or exc}); the trained model was saved to {alt} instead")
            return alt
        raise GPHDMError(f"--out {out}: could not write the model ({exc.strerror or exc}), nor a fallback copy in "
                         f"{Path.cwd()}") from None


def output_file(path, suffixes, option: str = "--out") -> Path:
    """Check an output file name: an allowed suffix, not a folder; return it as a Path."""
    p = Path(path)
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise GPHDMError(f"{option} {p}: unsupported suffix {p.suffix or '(none)'!r} "
                         f"(use {' or '.join(suffixes)})")
    if p.exists() and p.is_dir():
        raise GPHDMError(f"{option} {p}: is a folder, not a file")
    parent = p.parent if str(p.parent) else Path(".")
    if parent.exists() and not parent.is_dir():
        raise GPHDMError(f"{option} {p}: {parent} is not a folder")
    return p


def load_model(path):
    """:func:`gphdm.load` with a message that names the argument."""
    import gphdm

    p = Path(path)
    if not p.exists():
        raise GPHDMError(f"MODEL {p}: no such model file")
    return gphdm.load(p)


def fit_model(model, dataset, iterations, seed, log, signals=None, checkpoint_path=None,
              checkpoint_every=None, resume=False, coarse=None):
    """``model.fit`` to convergence (capped by ``iterations``), with a tqdm bar when stderr is a terminal,
    else a log line every 25 iterations; then one line saying how training ended (and one per event
    that changed the course of the optimizer, if any).

    With ``signals`` (a :class:`gphdm.cli.main.Signals`), an interrupt is delivered between iterations.
    """
    tty = bool(getattr(sys.stderr, "isatty", lambda: False)())

    def callback(it, rec):
        if not tty and (it % 25 == 0 or it == iterations):
            log(f"  iteration {it}: objective {rec['objective']:.6g} (higher is better; log-likelihood "
                f"{rec['loglik']:.6g}, log p(X) {rec['log_prior_x']:.6g}, stress {rec['stress']:.4g}), "
                f"largest gradient entry {rec['gradient_max']:.2g}")
        if signals is not None:
            signals.poll()

    if coarse:
        log(f"coarse stage: every {coarse}-th frame first (at most {COARSE_ITERATIONS} iterations), then all points")
    model.fit(dataset, max_iterations=iterations, seed=seed, progress=tty, callback=callback, threads=THREADS_GIVEN,
              checkpoint_path=checkpoint_path, checkpoint_every=checkpoint_every, resume=resume, coarse=coarse)
    for line in training_report(model):
        log(line)
    return model


def training_report(model) -> list[str]:
    """How the last fit ended, in one line, then one 'note:' line per silent-looking event (none if none)."""
    info = model.fit_info or {}
    if not info:
        return ["no training record in this model (written by an older gphdm)"]
    head = "converged" if info.get("converged") else "NOT converged"
    import os

    threads = f", {info['threads']} thread(s), OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY', 'unset')}" \
        if info.get("threads") else ""
    lines = [f"{head} after {info.get('iterations')} iterations ({info.get('evaluations')} evaluations, "
             f"{info.get('seconds', 0.0):.1f} s{threads}), objective {info.get('final_objective', float('nan')):.6g}: "
             f"{info.get('stop_reason')}"]
    stages = info.get("stages") or []
    if len(stages) > 1:  # one stage is the line above
        for i, st in enumerate(stages, 1):
            lines.append(f"stage {i}/{len(stages)} ({st['stage']}, {st['points']} points): {st['iterations']} iterations, "
                         f"{st['seconds']:.1f} s, objective {st['objective']:.6g}, "
                         f"{'converged' if st['converged'] else 'NOT converged'}: {st['stop_reason']}")
    if info.get("restarts"):
        lines.append(f"note: the line search failed {info['restarts']} time(s); the optimizer discarded its curvature "
                     "memory and restarted along the gradient")
    if info.get("nondescent_restarts"):
        lines.append(f"note: {info['nondescent_restarts']} quasi-Newton direction(s) were not descent directions; the "
                     "optimizer discarded its curvature memory and stepped along the gradient instead")
    if info.get("wolfe_curvature_unmet"):
        lines.append(f"note: {info['wolfe_curvature_unmet']} accepted step(s) met the sufficient decrease but not the "
                     "line search's curvature condition within its budget")
    if info.get("pairs_skipped"):
        lines.append(f"note: {info['pairs_skipped']} step(s) had no positive curvature; their curvature pairs were not kept")
    if info.get("preconditioner_jitter_count"):
        lines.append(f"note: the dynamics preconditioner needed Cholesky jitter {info['preconditioner_jitter_count']} "
                     f"time(s) (largest {info['preconditioner_max_jitter']:.2g}); it changes the path, not the objective")
    if info.get("gram", "").startswith("torch reference"):
        lines.append(f"note: the Gram matrices were computed by the {info['gram']}: slower, the same values")
    if info.get("nonfinite_trials"):
        lines.append(f"note: {info['nonfinite_trials']} trial step(s) had a non-finite objective and were halved")
    if info.get("preconditioner_failures"):
        lines.append(f"note: the dynamics preconditioner could not be built {info['preconditioner_failures']} time(s); "
                     "the optimizer used its scalar scaling until the next rebuild")
    if info.get("jitter_count"):
        lines.append(f"note: Cholesky jitter was added {info['jitter_count']} time(s) during training "
                     f"(largest {info['max_jitter']:.2g})")
    return lines


def model_label(model) -> str:
    """``GPHDM L^2``: the paper's notation for the latent space (L^D Lorentz, R^D Euclidean), as in compare."""
    return f"{model.name} {model.manifold.symbol}^{model.latent_dim}"


def parse_endpoint(model, text, option: str):
    """A class name (with training data) or a latent point given as comma-separated coordinates."""
    import difflib

    import torch

    from gphdm.generation.endpoints import classes_with_data

    text = str(text).strip()
    classes = classes_with_data(model)
    if text in classes:
        return text
    if text.startswith("point(") and text.endswith(")"):  # as a motion file records a latent end point
        text = text[len("point("):-1]
    try:
        values = [float(v) for v in text.split(",")] if ("," in text or _is_number(text)) else None
    except ValueError:
        values = None
    if values is not None:
        t = torch.tensor(values, dtype=torch.float64)
        if not bool(torch.isfinite(t).all()):
            raise GPHDMError(f"{option} {text!r}: non-finite coordinates")
        return model.manifold.point_from_values(t, f"{option} {text!r} ({model.name})").to(device=model.device)
    shown = ", ".join(classes)
    if text in model.dataset.taxonomy:
        raise GPHDMError(f"{option} {text!r}: taxonomy node without training data in this model "
                         f"(classes with data: {shown})")
    close = difflib.get_close_matches(text, classes, n=3, cutoff=0.4)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise GPHDMError(f"{option} {text!r}: unknown class (classes with data: {shown}){hint}")


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False
