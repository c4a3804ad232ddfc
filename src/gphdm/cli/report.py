"""A self-contained HTML report: headings, paragraphs, tables and figures with their images embedded.

Every PNG is embedded as a ``data:image/png;base64,...`` URI, so ``report.html`` can be mailed or moved
on its own; each figure also names its file (``data-file`` attribute and caption) and links the PDF
beside it when there is one. All text is HTML-escaped; there is no JavaScript and no external resource.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import math
from pathlib import Path

from gphdm._files import atomic_write_text

__all__ = ["Report", "data_uri", "demo_report"]

_CSS = """
body { font-family: -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif; max-width: 60em;
       margin: 2em auto; padding: 0 1em; color: #222; line-height: 1.45; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { font-size: 1.25em; margin-top: 1.8em; border-bottom: 1px solid #ddd; padding-bottom: 0.2em; }
p.meta { color: #666; font-size: 0.9em; margin-top: 0; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.3em 0.7em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
thead th { background: #f3f3f3; }
figure { margin: 1.2em 0 1.8em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-size: 0.93em; color: #333; margin-top: 0.4em; }
figcaption code, p code, td code { font-size: 0.95em; background: #f6f6f6; padding: 0 0.2em; }
.note { color: #666; font-size: 0.88em; }
"""


def data_uri(path) -> str:
    """The file at ``path`` as a base64 ``data:`` URI (PNG, SVG, JPEG or generic bytes)."""
    path = Path(path)
    mime = {".png": "image/png", ".svg": "image/svg+xml", ".jpg": "image/jpeg",
            ".jpeg": "image/jpeg", ".gif": "image/gif"}.get(path.suffix.lower(), "application/octet-stream")
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _esc(text) -> str:
    return html.escape(str(text), quote=True)


class Report:
    """Build an HTML page piece by piece, then :meth:`write` it (atomically).

    Text given to :meth:`paragraph` may contain ``code`` spans written as ```...``` (backticks); all
    other markup is escaped.
    """

    def __init__(self, title: str, subtitle: str | None = None):
        self.title = str(title)
        self.subtitle = subtitle
        self._parts: list[str] = []
        self.figures: list[str] = []  # file names of the embedded figures, in order

    # -- pieces ------------------------------------------------------------------------------------
    def heading(self, text: str, anchor: str | None = None) -> None:
        aid = f' id="{_esc(anchor)}"' if anchor else ""
        self._parts.append(f"<h2{aid}>{_esc(text)}</h2>")

    def paragraph(self, text: str, cls: str | None = None) -> None:
        c = f' class="{_esc(cls)}"' if cls else ""
        self._parts.append(f"<p{c}>{_inline(text)}</p>")

    def table(self, header, rows, caption: str | None = None) -> None:
        out = ["<table>"]
        if caption:
            out.append(f"<caption class=\"note\">{_inline(caption)}</caption>")
        out.append("<thead><tr>" + "".join(f"<th>{_inline(h)}</th>" for h in header) + "</tr></thead><tbody>")
        for row in rows:
            out.append("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in row) + "</tr>")
        out.append("</tbody></table>")
        self._parts.append("\n".join(out))

    def figure(self, image, caption: str, text: str | None = None, pdf=None, anchor: str | None = None) -> None:
        """Embed the PNG ``image``; ``caption`` names it, ``text`` (a paragraph) explains what it shows."""
        image = Path(image)
        name = image.name
        aid = f' id="{_esc(anchor)}"' if anchor else ""
        link = ""
        if pdf is not None and Path(pdf).exists():
            link = f' (<a href="{_esc(Path(pdf).name)}">PDF</a>)'
        body = f" {_inline(text)}" if text else ""
        caption = str(caption).rstrip(". ")
        part = [f'<figure{aid} data-file="{_esc(name)}">',
                f'<img src="{data_uri(image)}" alt="{_esc(caption)} ({_esc(name)})">',
                f"<figcaption><b>{_inline(caption)}</b> <code>{_esc(name)}</code>{link}.{body}</figcaption>",
                "</figure>"]
        self._parts.append("\n".join(part))
        self.figures.append(name)

    def raw(self, fragment: str) -> None:
        """Append an HTML fragment as it is (the caller escapes)."""
        self._parts.append(fragment)

    # -- output ------------------------------------------------------------------------------------
    def html(self) -> str:
        stamp = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
        sub = f'<p class="meta">{_inline(self.subtitle)} &middot; {stamp}</p>' if self.subtitle else \
            f'<p class="meta">{stamp}</p>'
        body = "\n".join(self._parts)
        return (f"<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
                f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
                f"<title>{_esc(self.title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
                f"<h1>{_esc(self.title)}</h1>\n{sub}\n{body}\n</body>\n</html>\n")

    def write(self, path) -> Path:
        """Write the page to ``path`` atomically."""
        return atomic_write_text(path, self.html())


def _inline(text) -> str:
    """Escape ``text``; turn `code` spans into <code> elements."""
    parts = str(text).split("`")
    out = []
    for i, p in enumerate(parts):
        out.append(f"<code>{_esc(p)}</code>" if i % 2 else _esc(p))
    if len(parts) % 2 == 0:  # unbalanced backtick: keep it literal
        out = [_esc(str(text))]
    return "".join(out)


_PAPER_GPHDM_L2 = {"stress": "0.10 ± 0.26", "msj": "0.03 ± 0.02", "mse": "2.03 ± 4.40"}


def demo_report(out, model, dataset, metrics, info, summaries, failures, args, joint_name, off, iterations):
    """Write ``out/report.html`` of ``gphdm demo``: what was trained, the metrics next to the paper's, the
    figures in ``out`` with what each shows, the generated motions (``summaries`` per method, ``failures``
    with why) and the command that reproduces the run."""
    from gphdm.cli.context import METHOD_TITLES
    from gphdm.generation.methods import METHODS, REGISTRY
    from gphdm.metrics import format_mean_spread as fmt_pm

    rep = Report("gphdm demo: a taxonomy-aware hyperbolic latent space of hand grasps",
                 subtitle=f"gphdm {__import__('gphdm').__version__} · {model.name} on {dataset.name}, "
                          f"{iterations} iterations, seed {args.seed}{' (--quick)' if args.quick else ''}")
    rep.paragraph(
        f"A 2-dimensional GPHDM (Gaussian process hyperbolic dynamical model) was trained by MAP with L-BFGS "
        f"({'converged' if info.get('converged') else 'not converged'} after {info.get('iterations', iterations)} "
        f"iterations: {info.get('stop_reason', '')}) on the built-in reach-to-grasp motions: {len(dataset)} motions of {len(set(dataset.end_nodes))} grasp "
        f"types of the Stival et al. hand-grasp taxonomy, {dataset.n_points} samples of the {dataset.dim} wrist and "
        f"finger joints. Every motion starts at the resting pose (the taxonomy root) and ends at its grasp; the "
        f"stress loss pulls these anchored start and end points to the taxonomy's graph distances, the hyperbolic "
        f"dynamics prior makes each latent trajectory a smooth curve, and the GP likelihood maps the latent points "
        f"back to joint angles. The dynamics prior is weighted by beta2 = {info['dynamics_weight']:g}"
        + (" (Dy/D, the 'balanced' weighting: the likelihood of the joint columns would otherwise outweigh the "
           "prior of the latent columns and the trajectories would become jagged)" if args.dynamics_weight == "balanced"
           else "") +
        f". Training took {info['train_s']:.0f} s; the whole demo {info['total_s']:.0f} s. "
        f"Files: `model.pt` (load with `gphdm.load`), `metrics.json`, one `motion_<method>.csv` per generated "
        f"motion (a row per point, a column per joint, radians).")
    rep.heading("Metrics", "metrics")
    rep.paragraph(
        "The paper's Table I measures: stress is the mean squared difference between the latent distance and the "
        "(rescaled) taxonomy distance over all pairs of anchored points (lower: the latent space keeps the tree); "
        "MSJ is the mean squared jerk of the latent trajectories, from second differences of the geodesic step "
        "lengths (lower: smoother trajectories); MSE is the reconstruction error of the decoded training "
        "trajectories in squared radians (lower: better fit). The paper's GPHDM on its recorded KIT data is shown "
        "for scale only: the built-in data are synthetic and differ from it.")
    rows = []
    for key, label, scale in (("stress", "stress", 1.0), ("msj", "MSJ (×100)", 100.0), ("mse", "MSE (×100)", 100.0)):
        rows.append([label, fmt_pm(metrics[key], scale, 3), str(metrics[key].get("n", "")), _PAPER_GPHDM_L2[key]])
    rep.table(["metric", "mean ± std", "n", "paper, GPHDM on L² (real data)"], rows)

    rep.heading("Latent space", "latent")
    rep.figure(out / "latent.png", "The learned latent space in the Poincaré disk.",
               "Each line is one training motion, drawn from its start (small circle, the resting pose near the "
               "origin) to its grasp (large circle), colored by grasp class. The stress term arranges the grasps "
               "like the taxonomy: classes under the same internal node lie next to each other, and the tree's "
               "branches fan out towards the rim of the disk, where hyperbolic space has room for exponentially "
               "many leaves. The dynamics prior keeps each trajectory a smooth curve from the center outwards.",
               pdf=out / "latent.pdf", anchor="fig-latent")
    mean_off = sum(off) / max(1, len(off))
    rep.figure(out / "distance_error.png", "Latent distance versus taxonomy distance, per pair of classes.",
               f"Entry (a, b) is |mean latent distance − graph distance| over the anchored points of classes a and "
               f"b (graph distances rescaled so that the largest is {model.config['graph_radius']}); classes are in "
               f"depth-first taxonomy order, so siblings are adjacent. Dark means the latent geometry reproduces the "
               f"tree; the diagonal shows the spread of a class's own points. Mean off-diagonal error "
               f"{mean_off:.3f}, largest {max(off) if off else 0:.3f}.", anchor="fig-distance-error")

    rep.heading("Generated motions", "motions")
    rep.paragraph(
        f"Four latent paths, each decoded by the GP into a joint trajectory with its predictive variance. Three of "
        f"them go from the {args.start} grasp to the {args.goal} grasp (two classes far apart in the taxonomy, as "
        f"in the paper's Fig. 3), each endpoint being the mean latent point of that class's anchored points; the "
        f"mean prediction cannot aim, so it starts in the middle of a training motion towards {args.goal}. The joint "
        f"plots show {joint_name}, the joint that differs most between the two grasps, with the mean ± 2σ band and "
        f"the training motions of both classes ({args.start} reversed, so that all curves run from {args.start} to "
        f"{args.goal}). 'Start/goal error' is the RMS difference (rad) between the decoded first/last pose and the "
        f"class's mean training pose.")
    rows = []
    fin = lambda v, f: f.format(v) if v is not None and math.isfinite(v) else "–"  # noqa: E731
    for m in METHODS:
        if m in summaries:
            s = summaries[m]
            rows.append([METHOD_TITLES[m], str(s["points"]), fin(s["latent_length"], "{:.3f}"),
                         fin(100 * s["latent_msj"], "{:.4f}"), fin(s["energy"], "{:.4g}"),
                         fin(s["std_mean"], "{:.4f}"), fin(s["std_max"], "{:.4f}"), fin(s["start_rms"], "{:.3f}"),
                         fin(s["goal_rms"], "{:.3f}"), fin(s["seconds"], "{:.1f}")])
        else:
            rows.append([METHOD_TITLES[m], "failed"] + ["–"] * 8)
    rep.table(["method", "points", "latent length", "latent MSJ ×100", "pullback energy", "mean σ", "max σ",
               "start error", "goal error", "time [s]"], rows)
    rep.paragraph("'Pullback energy' is the discrete curve energy under the decoder's expected pullback metric "
                  "(what the pullback geodesic minimizes; computed for it and the plain geodesic); σ is the "
                  "predictive standard deviation of the decoded joints along the path.", cls="note")
    qrows = []
    for m in METHODS:
        q = summaries.get(m, {}).get("quality")
        if q:
            qrows.append([METHOD_TITLES[m], fin(q["decoded_msj"], "{:.4g}"), fin(q["var_mean"], "{:.3g}"),
                          fin(q["data_distance"], "{:.3f}"), fin(100 * q["outside_range"], "{:.1f}"),
                          fin(q["start_pose_ratio"], "{:.2f}"), fin(q["goal_pose_ratio"], "{:.2f}"),
                          fin(q["dynamics_logpdf"], "{:.2f}")])
    if qrows:
        rep.table(["method", "decoded MSJ", "mean variance", "distance to data", "outside range [%]",
                   "start pose / spread", "goal pose / spread", "dynamics log-density per step"], qrows,
                  caption="Quality of the motions (`gphdm.metrics.motion_quality`): the jerk of the decoded joint "
                          "trajectory, the mean predictive variance, the mean latent distance to the nearest "
                          "training latent, the share of decoded values outside the joints' training ranges "
                          "(5 % margin), the end poses' distance to their class's mean training pose over the "
                          "class's spread, and the dynamics prior's log-density of the path's steps.")
    for m, why in failures.items():
        rep.paragraph(f"{METHOD_TITLES[m].capitalize()} failed: {why}", cls="note")
    texts = {name: m.description for name, m in REGISTRY.items()}
    for m in METHODS:
        if m not in summaries:
            continue
        s = summaries[m]
        rep.figure(out / f"path_{m}.png", f"{METHOD_TITLES[m].capitalize()}: latent path.",
                   texts[m] + f" Latent length {s['latent_length']:.3f}, mean predictive σ {s['std_mean']:.4f}.",
                   anchor=f"fig-path-{m}")
        rep.figure(out / f"joint_{m}.png", f"{METHOD_TITLES[m].capitalize()}: decoded {joint_name}.",
                   f"The decoded {joint_name} over normalized time: generated mean (black) with ±2σ band (gray) next to "
                   f"the training motions. A narrow band that stays between the training curves means the path "
                   f"stayed where the model has data. Trajectory file: motion_{m}.csv.", anchor=f"fig-joint-{m}")
    if (out / "filmstrip.png").exists() and any(m in summaries for m in ("pullback", "geodesic")):
        rep.figure(out / "filmstrip.png", f"Hand poses along the motion from {args.start} to {args.goal}.",
                   "Seven evenly spaced poses of the decoded motions, drawn on a schematic KIT/MMM hand (wrist and "
                   "five fingers); the top row is the pullback geodesic, the bottom row the plain hyperbolic "
                   "geodesic. The pullback motion should pass through plausible poses from the start grasp to the "
                   "goal grasp; the hyperbolic geodesic's middle frames show the poses of the data-free region it "
                   "crosses.", anchor="fig-filmstrip")
    if (out / "motion.gif").exists():
        rep.figure(out / "motion.gif", f"The pullback motion from {args.start} to {args.goal}, animated.",
                   "The decoded hand frame by frame (right) and where the path is in the latent space (left, red "
                   "dot). Also: `gphdm generate MODEL ... --animate motion.gif`, and `gphdm explore MODEL` for an "
                   "interactive page.", anchor="fig-animation")
    rep.heading("Reproduce", "reproduce")
    cmd = f"gphdm demo --out {out}" + (" --quick" if args.quick else "")
    for opt, value, default in (("--iterations", args.iterations, None), ("--seed", args.seed, 0),
                                ("--start", args.start, "La"), ("--goal", args.goal, "St"), ("--steps", args.steps, 40),
                                ("--dynamics-weight", args.dynamics_weight, "balanced"),
                                ("--generation-iterations", args.generation_iterations, None)):
        if value != default:
            cmd += f" {opt} {value}"
    text = f"`{cmd}`."
    if not args.quick and args.seed == 0:
        text += (f" The same model alone: `gphdm train --data builtin --out model.pt --iterations {iterations} "
                 f"--dynamics-weight {info['dynamics_weight']:g}`, then `gphdm generate model.pt --method pullback "
                 f"--start {args.start} --goal {args.goal} --out m.csv`.")
    rep.paragraph(text)
    rep.write(out / "report.html")
