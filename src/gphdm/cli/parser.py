"""The ``gphdm`` command line's argument parser: argument types, options, help texts.

Errors in arguments raise :class:`UsageError` (one line, exit status 2), never argparse's usage dump.
"""

from __future__ import annotations

import argparse
import math

from gphdm import __version__
from gphdm.errors import GPHDMError

from gphdm.generation.methods import METHODS
from gphdm.models.gp_registry import GP_NAMES
from gphdm.models.gphdm import BACK_CONSTRAINT_KERNELS, model_defaults
from gphdm.recognition.recognize import RULES

PROG = "gphdm"

#: The model's defaults (GPHDM's constructor), which the model options show and use.
MODEL = model_defaults()
#: The command line's latent dimension when none is given (the model's constructor requires one).
LATENT_DIM = 2


class UsageError(GPHDMError):
    """A bad command line (argparse's complaint, reworded as one line)."""


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Wrap description paragraphs to the terminal, but keep indented lines (tables) as they are."""

    def _fill_text(self, text, width, indent):
        import textwrap

        out = []
        for block in text.split("\n\n"):
            lines = block.split("\n")
            if any(line.startswith(" ") for line in lines):
                kept, para = [], []
                for line in lines:
                    if line.startswith(" "):
                        if para:
                            kept.append(textwrap.fill(" ".join(para), width, initial_indent=indent,
                                                      subsequent_indent=indent))
                            para = []
                        kept.append(indent + line)
                    else:
                        para.append(line)
                if para:
                    kept.append(textwrap.fill(" ".join(para), width, initial_indent=indent, subsequent_indent=indent))
                out.append("\n".join(kept))
            else:
                out.append(textwrap.fill(" ".join(lines), width, initial_indent=indent, subsequent_indent=indent))
        return "\n\n".join(out)


class _Parser(argparse.ArgumentParser):
    """argparse, but errors raise :class:`UsageError` instead of printing usage and exiting."""

    def error(self, message):  # noqa: D401 (argparse API)
        prog = self.prog.split(" ", 1)[1] if " " in self.prog else ""
        where = f"{prog}: " if prog else ""
        raise UsageError(f"{where}{message} (see '{self.prog} --help')")


# ---------------------------------------------------------------------------------- argument types
def _int(text: str, low: int, what: str, why: str = "") -> int:
    """An integer >= ``low``; errors say it must be ``what`` (plus ``why`` when it is out of range)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
    if v < low:
        raise argparse.ArgumentTypeError(f"must be {what}{why}, got {text!r}")
    return v


def positive_int(text: str) -> int:
    return _int(text, 1, "a positive integer")


def nonnegative_int(text: str) -> int:
    return _int(text, 0, "a non-negative integer")


def coarse_int(text: str) -> int:
    return _int(text, 2, "an integer >= 2 (every K-th frame)")


def steps_int(text: str) -> int:
    return _int(text, 2, "an integer >= 2", " (a path has a start and a goal)")


def _float(text: str, what: str, allow_zero: bool) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a {what} number, got {text!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise argparse.ArgumentTypeError(f"must be a {what} finite number, got {text!r}")
    return v


def positive_float(text: str) -> float:
    return _float(text, "positive", allow_zero=False)


def fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number in (0, 1], got {text!r}") from None
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be a number in (0, 1], got {text!r}")
    return value


def nonnegative_float(text: str) -> float:
    return _float(text, "non-negative", allow_zero=True)


def weight_or_balanced(text: str):
    if text.strip().lower() == "balanced":
        return "balanced"
    return nonnegative_float(text)


def radius(text: str):
    """A positive number, or 'none' (kept as the string: None means 'not given' to train --resume)."""
    if text.strip().lower() in ("none", "off"):
        return "none"
    return positive_float(text)


# ---------------------------------------------------------------------------------- parser
_EPILOG = """\
SOURCE (--data) is 'builtin' (the built-in reach-to-grasp motions, 2 per grasp type of the hand
taxonomy), 'poses' (motions towards the 94 recorded grasp poses, downloaded once and cached),
'poses:NPZ,CSV' (the same from your copies of the pose NPZ and the taxonomy edges CSV), 'preshaped' or
'preshaped:NPZ,CSV' (motions to the same poses by a second generator: skewed speed profiles, a grip
preshape, other start poses, correlated noise), or a dataset folder (taxonomy.csv, labels.csv, one CSV per
trajectory) or .npz bundle. Wrong input: one line 'gphdm: error: ...' on stderr and exit status 2.
"""


def _gp_options(g, d=lambda v: v):
    """--gp and --inducing (train and compare)."""
    g.add_argument("--gp", choices=GP_NAMES, default=d(MODEL["gp"]),
                   help="exact GP (the default, the reference at the paper's scale) or sparse: Titsias' "
                        "inducing-point bound, O(N M^2) per evaluation, for tens of thousands of samples")
    g.add_argument("--inducing", type=positive_int, default=None, metavar="M",
                   help="inducing points per GP with --gp sparse (default 256)")


def _model_options(p, fresh_defaults: bool):
    """Options that define a model (train: defaults None so that --resume can tell what was given)."""
    g = p.add_argument_group("model")
    d = (lambda v: v) if fresh_defaults else (lambda v: None)
    g.add_argument("--geometry", choices=("hyperbolic", "euclidean"), default=d(MODEL["geometry"]),
                   help="latent geometry: hyperbolic (Lorentz model, GPHLVM/GPHDM) or euclidean (GPLVM/GPDM); "
                        f"default {MODEL['geometry']}")
    g.add_argument("--latent-dim", type=positive_int, default=d(LATENT_DIM), metavar="D",
                   help=f"latent dimension D (hyperbolic points have D+1 Lorentz coordinates); default {LATENT_DIM}")
    g.add_argument("--no-dynamics", action="store_true", default=d(False) if fresh_defaults else None,
                   help="no dynamics prior: a GPLVM/GPHLVM with an i.i.d. latent prior (default: dynamics on, "
                        "GPDM/GPHDM)")
    g.add_argument("--back-constraints", action="store_true", default=d(False) if fresh_defaults else None,
                   help="back-constrained latents: x = Exp_mu0(kernel map of the data); optimizes the map's "
                        "weights instead of the points (default off)")
    g.add_argument("--back-constraint-kernel", choices=BACK_CONSTRAINT_KERNELS, default=d(MODEL["back_constraint_kernel"]),
                   help="the back-constraint map's kernel: data (an RBF of the joint angles, the default) or "
                        "taxonomy (that RBF times a graph Matern kernel of each sample's taxonomy class, the "
                        "GPHLVM authors' taxonomy-based back-constraints); needs --back-constraints")
    g.add_argument("--stress-weight", type=nonnegative_float, default=None, metavar="W",
                   help="beta3, weight of the taxonomy stress loss (default 60 x number of samples: the ratio "
                        "5500 / 94 of the GPHLVM authors' experiment, per sample)")
    g.add_argument("--graph-radius", type=radius, default=d(MODEL["graph_radius"]), metavar="R",
                   help="rescale the taxonomy's graph distances so that the largest equals R; 'none' keeps "
                        f"them (default {MODEL['graph_radius']:g}, the latent radius of the GPHLVM authors' experiments)")
    g.add_argument("--likelihood-weight", type=nonnegative_float, default=d(MODEL["likelihood_weight"]), metavar="B1",
                   help=f"beta1, weight of the GP likelihood (default {MODEL['likelihood_weight']:g})")
    _gp_options(g, d)
    g.add_argument("--dynamics-weight", type=weight_or_balanced, default=d(MODEL["dynamics_weight"]), metavar="B2",
                   help="beta2, weight of the latent prior / dynamics prior: 'balanced' (the default) is Dy/D "
                        "(joint columns over latent dimensions) with dynamics and 1 without; 1 is the paper's "
                        "literal weight")


def _dynamics_noise(text: str):
    """--dynamics-noise: "model" or a positive number."""
    return text if text == "model" else _float(text, "positive", False)


def _debug_option(p, top: bool):
    p.add_argument("--debug", action="store_true", default=False if top else argparse.SUPPRESS,
                   help="show the full traceback of an error")
    p.add_argument("--threads", type=positive_int, default=None if top else argparse.SUPPRESS, metavar="T",
                   help="CPU threads for torch (default: one per core, or 1 when the machine is already busy, "
                        "i.e. its 1-minute load average is at least its number of cores)")


def build_parser() -> argparse.ArgumentParser:
    from gphdm.cli.context import DEFAULT_MAX_ITERATIONS, DEMO_QUICK_ITERATIONS

    parser = _Parser(
        prog=PROG, formatter_class=_Formatter, epilog=_EPILOG,
        description="Gaussian Process Hyperbolic Dynamical Models: taxonomy-aware motion embedding and "
                    "generation (train, evaluate, generate, plot, explore, compare, embed and recognize new motions, or run "
                    "the whole demo).")
    parser.add_argument("--version", action="version", version=f"gphdm {__version__}")
    _debug_option(parser, top=True)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    fmt = _Formatter

    # demo ----------------------------------------------------------------------------------------
    p = sub.add_parser(
        "demo", formatter_class=fmt, help="the whole job on the built-in data: train, evaluate, generate, plot, report",
        description="Train a 2-D hyperbolic GPHDM on the built-in hand-grasp motions, evaluate it (stress, MSJ, "
                    "MSE), generate motions by mean prediction, conditional optimization, a pullback-metric "
                    "geodesic and the plain hyperbolic geodesic, and write into DIR: model.pt, metrics.json, "
                    "latent.png/.pdf, path_<method>.png and joint_<method>.png per method, motion_<method>.csv, "
                    "filmstrip.png (hand poses along the pullback and hyperbolic geodesics), distance_error.png "
                    "and a self-contained report.html.",
        epilog="One line per stage with the elapsed time goes to stderr (and a progress bar while training "
               "when stderr is a terminal).")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created if needed; files in it are "
                                                                 "overwritten)")
    p.add_argument("--quick", action="store_true",
                   help=f"a small budget for a first look (one motion per grasp, {DEMO_QUICK_ITERATIONS} iterations; "
                        "well under 2 minutes)")
    p.add_argument("--iterations", type=positive_int, default=None, metavar="N",
                   help=f"cap on training iterations; training stops earlier when converged (default "
                        f"{DEFAULT_MAX_ITERATIONS}, or {DEMO_QUICK_ITERATIONS} with --quick)")
    p.add_argument("--seed", type=nonnegative_int, default=0, metavar="S",
                   help="seed of the built-in data and of the initialization (default 0)")
    p.add_argument("--start", default="La", metavar="CLASS",
                   help="grasp class the generated motions start from (default La, lateral)")
    p.add_argument("--goal", default="St", metavar="CLASS", help="grasp class they go to (default St, stick)")
    p.add_argument("--steps", type=steps_int, default=40, metavar="M",
                   help="points per generated motion (default 40)")
    p.add_argument("--dynamics-weight", type=weight_or_balanced, default="balanced", metavar="B2",
                   help="beta2, weight of the dynamics prior against the likelihood of the joints: 'balanced' "
                        "(the default, as everywhere) is Dy/D, joints over latent dimensions, which keeps the latent "
                        "trajectories smooth; 1 is the paper's literal weight")
    p.add_argument("--generation-iterations", type=positive_int, default=None, metavar="K",
                   help="optimizer steps of the conditional and pullback methods (default: the methods' own, "
                        "200 and 300; with --quick 80 and 100)")
    _debug_option(p, top=False)

    # train ---------------------------------------------------------------------------------------
    p = sub.add_parser(
        "train", formatter_class=fmt, help="train a model and save it",
        description="Train a GPLVM, GPDM, GPHLVM or GPHDM (by --geometry and --no-dynamics) on SOURCE and "
                    "write it to MODEL.\n\nCheckpoints: the training state (parameters, optimizer, iteration) "
                    "goes to MODEL.ckpt every --checkpoint-every iterations, at the end, and on Ctrl-C "
                    "(SIGINT) or SIGTERM, after which train prints where and exits with status 130 (SIGINT) "
                    "or 143 (SIGTERM). '--resume' continues from MODEL.ckpt to --iterations in total and "
                    "ends with the same parameters as an uninterrupted run with the same seed.",
        epilog=_EPILOG)
    p.add_argument("--data", default=None, metavar="SOURCE", help="training data (default builtin; see below)")
    p.add_argument("--out", required=True, metavar="MODEL", help="model file to write (.pt)")
    _model_options(p, fresh_defaults=False)
    t = p.add_argument_group("training")
    t.add_argument("--iterations", type=positive_int, default=DEFAULT_MAX_ITERATIONS, metavar="N",
                   help=f"cap on the L-BFGS iterations; training stops earlier when converged (default "
                        f"{DEFAULT_MAX_ITERATIONS}); with --resume, the total including those already done")
    t.add_argument("--seed", type=nonnegative_int, default=0, metavar="S",
                   help="seed of the initialization (default 0)")
    t.add_argument("--checkpoint-every", type=nonnegative_int, default=50, metavar="K",
                   help="write MODEL.ckpt every K iterations (default 50; 0: only at the end and on interrupt)")
    t.add_argument("--resume", action="store_true",
                   help="continue from MODEL.ckpt (its data and model options; options given here must agree)")
    t.add_argument("--coarse", type=coarse_int, default=None, metavar="K",
                   help="first fit on every K-th frame of each trajectory (K >= 2; at most 300 iterations), carry "
                        "it over to all frames, then fit all points (docs/training.md, 'Coarse to fine'); "
                        "default: all points from the start")
    _debug_option(p, top=False)

    # evaluate ------------------------------------------------------------------------------------
    p = sub.add_parser(
        "evaluate", formatter_class=fmt, help="print a model's stress, MSJ and MSE",
        description="Print the paper's Table I metrics of a trained model: stress of the anchored points against "
                    "the taxonomy distances, mean squared jerk (MSJ) of the latent trajectories and mean squared "
                    "error (MSE) of the decoded training trajectories, each as mean, std and count.")
    p.add_argument("model", metavar="MODEL", help="a model file written by 'gphdm train' (or a checkpoint)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    _debug_option(p, top=False)

    # generate ------------------------------------------------------------------------------------
    p = sub.add_parser(
        "generate", formatter_class=fmt, help="generate a motion between two classes",
        description="Generate a latent path with one of four methods and decode it into joint angles:\n"
                    "  mean         mean prediction of the dynamics prior from START (a GOAL only stops it early)\n"
                    "  conditional  conditional optimization from START to GOAL under the GP and dynamics\n"
                    "  pullback     geodesic of the decoder's expected pullback metric from START to GOAL\n"
                    "  geodesic     the plain hyperbolic (or straight Euclidean) geodesic from START to GOAL\n\n"
                    "START and GOAL are taxonomy classes with training data (their anchored points' mean\n"
                    "latent), or latent points as comma-separated coordinates: D Poincare-ball coordinates\n"
                    "(hyperbolic) or D coordinates (euclidean), or D+1 Lorentz coordinates. The file holds the decoded joint angles (.csv: a header of joint names and a row per "
                    "point; .npz: latent, mean, var, joint_names).")
    p.add_argument("model", metavar="MODEL", help="a trained model file")
    p.add_argument("--method", required=True, choices=METHODS, help="generation method (see above)")
    p.add_argument("--start", default=None, metavar="CLASS", help="start class (or latent point); needed unless --all-pairs")
    p.add_argument("--goal", default=None, metavar="CLASS",
                   help="goal class (or latent point); needed by conditional, pullback and geodesic")
    p.add_argument("--steps", type=steps_int, default=50, metavar="M", help="points of the motion (default 50)")
    p.add_argument("--out", required=True, metavar="FILE", help="output file, .csv or .npz (a folder with --all-pairs)")
    p.add_argument("--all-pairs", action="store_true",
                   help="a motion library: every ordered pair of classes (the root left out) into the folder --out, "
                        "one CSV per pair and summary.csv with the quality figures; resumable (pairs already there "
                        "are kept)")
    p.add_argument("--timing", choices=("data", "uniform", "raw"), default="data",
                   help="the motion's time axis: its points along the decoded joint-space arc length with the training "
                        "motions' speed profile (data, the default), at constant decoded speed (uniform), or the "
                        "method's own spacing (raw); times in frames of the training data (the file's time column)")
    p.add_argument("--dynamics-noise", default=None, type=_dynamics_noise, metavar="F",
                   help="conditional only: the dynamics prior's noise in the path's objective, 'model' (the default: "
                        "the fitted noise, as the paper) or a fraction of the training steps' variance (e.g. 1: as "
                        "embeddings of new motions take it; on a model whose fitted noise sits at its floor the path "
                        "then stays on the data)")
    p.add_argument("--animate", default=None, metavar="FILE",
                   help="also write the decoded motion as an animated hand beside its latent path (.gif; .mp4 "
                        "where ffmpeg is installed)")
    _debug_option(p, top=False)

    # explore -------------------------------------------------------------------------------------
    p = sub.add_parser(
        "explore", formatter_class=fmt, help="an interactive HTML page: the latent space, the pose under the pointer, motions",
        description="Write one self-contained HTML file (no server, no network) that shows the model's latent "
                    "space with its training trajectories by class; under the pointer, the decoded hand pose "
                    "(the GP posterior mean, computed exactly in the page) and its predictive std (exact, or "
                    "from a grid whose error the page states: see --std); and generated motions between class pairs, played as an "
                    "animated hand beside their path; recorded motions (--motion) embedded and drawn with their "
                    "uncertainty. 3-D models show the Poincare ball (or R^3) in a view rotated by dragging, beside "
                    "three linked slices through its origin that carry the std.")
    p.add_argument("model", metavar="MODEL", help="a trained model file")
    p.add_argument("--out", required=True, metavar="FILE", help="output page, .html")
    p.add_argument("--pairs", default=None, metavar="A:B,C:D",
                   help="class pairs to generate motions for (default: the 3 pairs farthest apart in the taxonomy)")
    p.add_argument("--all-pairs", action="store_true",
                   help="every ordered pair of classes with data, the taxonomy's root left out")
    p.add_argument("--methods", default="pullback,geodesic", metavar="M1,M2",
                   help=f"generation methods, comma-separated, from {', '.join(METHODS)} (default pullback,geodesic)")
    p.add_argument("--steps", type=steps_int, default=40, metavar="M", help="points per motion (default 40)")
    p.add_argument("--grid", type=positive_int, default=61, metavar="G",
                   help="points per side of the predictive-std grid of each panel (default 61)")
    p.add_argument("--std", choices=("auto", "exact", "grid"), default="auto",
                   help="the std under the pointer: exact (the Cholesky factor inlined, N^2/2 numbers), from the "
                        "grid (its error printed), or auto: exact up to 2,000 training points (default)")
    p.add_argument("--save-motions", default=None, metavar="DIR",
                   help="also write each motion as DIR/<start>-<goal>-<method>.csv")
    p.add_argument("--motion", action="append", default=[], metavar="FILE",
                   help="a recorded motion (a CSV as gphdm embed reads: a header of joint names, one row per frame), "
                        "embedded in the model and drawn, labelled by its file name, with its std band, and played as "
                        "the decoded posterior mean at its latents; repeat for several")
    _debug_option(p, top=False)

    # embed, recognize -------------------------------------------------------------------------------
    motion_help = ("a recorded motion: a CSV with a header of joint names (the model's, in any order; extra "
                   "columns are ignored) and one row per frame, as a dataset's trajectory files")
    p = sub.add_parser(
        "embed", formatter_class=fmt, help="the latent trajectory of a new motion, with its uncertainty",
        description="Embed a recorded motion in a trained model: the MAP latent trajectory under the model's "
                    "likelihood and dynamics prior (the training latents held fixed), its Laplace standard "
                    "deviations, and each frame's predictive log-likelihood. The CSV written has one row per "
                    "frame: frame, the latent coordinates x0.. (Lorentz for hyperbolic models), the standard "
                    "deviations std0.. in the point's local chart, and loglik.")
    p.add_argument("model", metavar="MODEL", help="a trained model file")
    p.add_argument("motion", metavar="FILE", help=motion_help)
    p.add_argument("--out", required=True, metavar="FILE", help="output CSV")
    p.add_argument("--observed", default=None, metavar="J1,J2",
                   help="condition on these joints only (comma-separated names; default all); the rest are predicted")
    _debug_option(p, top=False)

    p = sub.add_parser(
        "recognize", formatter_class=fmt, help="which class a motion (or its first frames) is heading for",
        description="Embed the first frames of a recorded motion and print the classes that end a training "
                    "motion, most probable first, with their probabilities: by default the class whose training "
                    "flow the embedded frames have joined, with --rule forecast where the dynamics prior takes "
                    "them (the rules: gphdm.recognition.recognize).")
    p.add_argument("model", metavar="MODEL", help="a trained model file")
    p.add_argument("motion", metavar="FILE", help=motion_help)
    p.add_argument("--fraction", type=fraction, default=1.0, metavar="F",
                   help="use the first F of the frames (0 < F <= 1; at least one frame; default 1, the whole motion)")
    p.add_argument("--observed", default=None, metavar="J1,J2",
                   help="condition on these joints only (comma-separated names; default all)")
    p.add_argument("--top", type=positive_int, default=5, metavar="K", help="classes printed (default 5)")
    p.add_argument("--rule", choices=RULES, default=RULES[0],
                   help="flow: the class whose training flow the embedded frames have joined (default); "
                        "forecast: where the dynamics mean takes them")
    p.add_argument("--json", action="store_true", help="print JSON (every class's probability) instead")
    _debug_option(p, top=False)

    # plot ----------------------------------------------------------------------------------------
    p = sub.add_parser(
        "plot", formatter_class=fmt, help="plot a model's latent space or distance errors",
        description="Draw a trained model: 'latent' (the default) shows its latent trajectories colored by "
                    "grasp class (Poincare disk/ball for hyperbolic models); 'distance-error' shows, per pair "
                    "of classes, |mean latent distance - taxonomy graph distance| of their anchored points.")
    p.add_argument("model", metavar="MODEL", help="a trained model file")
    p.add_argument("--out", required=True, metavar="FILE", help="output image, .png or .pdf")
    p.add_argument("--kind", choices=("latent", "distance-error"), default="latent",
                   help="what to draw (default latent)")
    _debug_option(p, top=False)

    # compare -------------------------------------------------------------------------------------
    p = sub.add_parser(
        "compare", formatter_class=fmt, help="the paper's Table I: 8 models on one dataset, by the paper's protocol",
        description="Train GPLVM, GPDM, GPHLVM and GPHDM for each latent dimension and seed on the same data, "
                    "back-constrained as in the paper's Table I (Sec. V-A) unless --free-latents, each to "
                    "convergence, and write into DIR: table.md (mean +- spread of stress, MSJ x100 and MSE x100, "
                    "the seeds that converged, the best value of each block in bold, and the paper's criteria), "
                    "table.json (every number, per seed, with the protocol), models.png/.pdf (the latent spaces "
                    "of the first seed side by side, the paper's Fig. 4) and the models (<model>_d<D>_s<seed>.pt).",
        epilog=_EPILOG)
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created if needed)")
    p.add_argument("--data", default="builtin", metavar="SOURCE", help="data (default builtin; see below)")
    p.add_argument("--latent-dims", type=positive_int, nargs="+", default=[2, 3], metavar="D",
                   help="latent dimensions (default 2 3)")
    p.add_argument("--iterations", type=positive_int, default=DEFAULT_MAX_ITERATIONS, metavar="N",
                   help=f"cap on the training iterations of every model, each trained to convergence (default "
                        f"{DEFAULT_MAX_ITERATIONS})")
    p.add_argument("--seeds", "--seed", dest="seeds", type=nonnegative_int, nargs="+", default=[0], metavar="S",
                   help="seeds of the initialization; with several, the table gives the mean and the standard "
                        "deviation over them (default 0)")
    _gp_options(p)
    latents = p.add_mutually_exclusive_group()
    latents.add_argument("--free-latents", action="store_true",
                         help="free latent points instead of the paper's back-constraints (then only the stress "
                              "and MSJ criteria apply)")
    latents.add_argument("--back-constraints", action="store_true",
                         help="back-constrained models: the default, the paper's protocol (kept for scripts)")
    p.add_argument("--back-constraint-kernel", choices=("data", "taxonomy"), default=None,
                   help="the back-constraint map's kernel: taxonomy (the default: an RBF of the joint angles times "
                        "a graph Matern kernel of each sample's taxonomy class, the GPHLVM authors' taxonomy-based "
                        "back-constraints, the closest reading of the paper's protocol) or data (the RBF alone); "
                        "not with --free-latents")
    p.add_argument("--dynamics-weight", type=weight_or_balanced, default="balanced", metavar="B2",
                   help="beta2: 'balanced' (the default) weights the dynamics prior of GPDM and GPHDM by Dy/D "
                        "(joints over latent dimensions) and the latent prior of GPLVM and GPHLVM by 1; a number "
                        "applies to all eight models")
    _debug_option(p, top=False)
    return parser
