"""``gphdm explore``: one self-contained HTML page to explore a trained model (the latent space, the pose
under the pointer, generated and embedded motions played as an animated hand)."""

from __future__ import annotations

import time
from pathlib import Path

from gphdm.cli.context import METHOD_TITLES, Log, load_model, model_label, output_file, parse_endpoint
from gphdm.errors import GPHDMError

#: Pairs when none are asked for: the classes farthest apart in the taxonomy, this many.
DEFAULT_PAIR_COUNT = 3


def parse_pairs(model, text: str | None, all_pairs: bool) -> list[tuple[str, str]]:
    """``A:B,C:D`` -> [(A, B), (C, D)] (classes with data); every ordered pair with ``all_pairs`` (the
    taxonomy's root left out, as ``generate --all-pairs``); the
    :data:`DEFAULT_PAIR_COUNT` farthest pairs when neither is given."""
    from gphdm.generation.endpoints import classes_with_data

    from gphdm.generation.library import library_pairs

    classes = classes_with_data(model)
    if all_pairs:
        if text is not None:
            raise GPHDMError("--pairs and --all-pairs: give one of them")
        return library_pairs(model)
    if text is None:
        tax = model.dataset.taxonomy
        ranked = sorted(((a, b) for i, a in enumerate(classes) for b in classes[i + 1:]),
                        key=lambda p: -tax.distance(*p))
        chosen, used = [], set()
        for a, b in ranked:  # far apart, and each class at most once
            if a not in used and b not in used:
                chosen.append((a, b))
                used |= {a, b}
            if len(chosen) == DEFAULT_PAIR_COUNT:
                break
        return chosen
    pairs = []
    for item in str(text).split(","):
        parts = item.strip().split(":")
        if len(parts) != 2 or not all(parts):
            raise GPHDMError(f"--pairs {text!r}: expected START:GOAL pairs separated by commas (e.g. La:St,Ri:PS), "
                             f"got {item.strip()!r}")
        a = parse_endpoint(model, parts[0].strip(), "--pairs")
        b = parse_endpoint(model, parts[1].strip(), "--pairs")
        if not (isinstance(a, str) and isinstance(b, str)):
            raise GPHDMError(f"--pairs {item.strip()!r}: give class names (latent points are for gphdm generate)")
        if a == b:
            raise GPHDMError(f"--pairs {item.strip()!r}: start and goal are the same class")
        pairs.append((a, b))
    return pairs


def parse_methods(model, text: str) -> list[str]:
    from gphdm.cli.parser import METHODS

    methods = [m.strip() for m in str(text).split(",") if m.strip()]
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise GPHDMError(f"--methods {text!r}: unknown method {bad[0] if bad else '(none)'!r} "
                         f"(choose from {', '.join(METHODS)})")
    if not model.dynamics:
        from gphdm.generation.methods import REGISTRY

        dyn = [m for m in methods if REGISTRY[m].needs_dynamics]
        if dyn:
            raise GPHDMError(f"--methods: {dyn[0]!r} needs a model with a dynamics prior; {model.name} has none")
    return methods


def read_embedded_motions(model, paths) -> dict:
    """{file name: [T, Dy] joint angles} of the ``--motion`` CSVs (read as ``gphdm embed`` reads them), each
    checked against the model's joints before anything is computed."""
    from gphdm.cli.recognize import read_motion
    from gphdm.recognition.motion_input import motion_matrix

    motions, given = {}, {}
    for path in paths:
        label = Path(path).name
        if label in motions:
            raise GPHDMError(f"--motion {path}: another --motion ({given[label]}) has the same file name, which "
                             "labels it on the page; rename one")
        motions[label], _ = motion_matrix(model, read_motion(path), what=f"--motion {path}")
        given[label] = path
    return motions


def cmd_explore(args, signals) -> int:
    from gphdm.explorer import render_page, explorer_data
    from gphdm._files import atomic_write_text
    from gphdm.cli.recognize import embedding_notes

    out = output_file(args.out, (".html",))
    log = Log("explore")
    model = load_model(args.model)
    pairs = parse_pairs(model, args.pairs, args.all_pairs)
    methods = parse_methods(model, args.methods)
    embedded = read_embedded_motions(model, args.motion)
    motions_dir = None
    if args.save_motions is not None:
        motions_dir = Path(args.save_motions)
        if motions_dir.exists() and not motions_dir.is_dir():
            raise GPHDMError(f"--save-motions {motions_dir}: exists and is not a folder")
        motions_dir.mkdir(parents=True, exist_ok=True)
    log(f"{model_label(model)}: {len(pairs)} pairs x {', '.join(METHOD_TITLES[m] for m in methods)}, "
        f"{args.steps} points each; std grid {args.grid} x {args.grid}"
        + (f"; embedding {', '.join(embedded)}" if embedded else ""))
    t0 = time.perf_counter()
    made = []

    def on_motion(motion, start, goal, method):
        made.append(motion)
        if motion.stopped_early:
            log(f"warning: {method} {start} -> {goal} stopped early: {motion.info_line()}")
        if motions_dir is not None:
            motion.save(motions_dir / f"{start}-{goal}-{method}.csv")

    def on_embedding(embedding, label):
        embedding_notes(log, embedding.info, f"embedding of {label}")

    data = explorer_data(model, pairs=pairs, methods=methods, steps=args.steps, grid=args.grid, std=args.std,
                         on_motion=on_motion, embedded=embedded, on_embedding=on_embedding)
    for f in data["failed"]:
        log(f"warning: no {f['method']} motion {f['start']} -> {f['goal']}: {f['error']}")
    text = render_page(data)
    atomic_write_text(out, text)
    log("done")
    size = len(text.encode("utf-8"))
    how = "exact" if data["std"] == "exact" else f"from the grid, error <= {data['grid']['std_error']:.2g}"
    embeddings = "".join(f", {e['label']} embedded: {e['info']}" for e in data["embedded"])
    print(f"wrote {out}: {size / 1e6:.2f} MB, {len(made)} motions{embeddings}, predictive std {how}, "
          f"built in {time.perf_counter() - t0:.1f} s" + (f"; motions in {motions_dir}" if motions_dir else ""))
    return 0
