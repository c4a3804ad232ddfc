"""The ``gphdm`` command line: help, bad input (one line, exit 2), each command, and end to end (slow):
``demo --quick``, ``compare``, and train interrupted by SIGINT/SIGTERM then resumed."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

import gphdm
from gphdm.cli.main import build_parser, main
from gphdm.datasets import hand_grasps, save

COMMANDS = ("demo", "train", "evaluate", "generate", "explore", "plot", "compare", "embed", "recognize")


def run_main(argv, capsys):
    code = main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected exactly one stderr line, got {lines!r}"
    assert lines[0].startswith("gphdm: error: "), lines[0]
    assert "Traceback" not in err
    return lines[0]


def cli(*args, timeout=300, env=None, check=True):
    """Run ``python -m gphdm.cli.main ARGS`` in a subprocess."""
    e = dict(os.environ, **(env or {}))
    r = subprocess.run([sys.executable, "-m", "gphdm.cli.main", *map(str, args)], capture_output=True, text=True,
                       timeout=timeout, env=e)
    if check and r.returncode != 0:
        raise AssertionError(f"exit {r.returncode}\nstdout:\n{r.stdout}\nstderr:\n{r.stderr}")
    return r


# ------------------------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def small_data(tmp_path_factory) -> Path:
    """A 6-motion dataset folder (one motion per grasp for the first 6 grasps, about 220 samples)."""
    folder = tmp_path_factory.mktemp("data") / "small"
    save(hand_grasps(per_grasp=1).subset(range(6)), folder)
    return folder


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory) -> Path:
    """A 4-motion GPHDM trained for 2 iterations (enough for every command to run on it)."""
    path = tmp_path_factory.mktemp("model") / "tiny.pt"
    ds = hand_grasps(per_grasp=1).subset([0, 1, 5, 6])
    m = gphdm.GPHDM(2)
    m.fit(ds, iterations=2, progress=False)
    m.save(path)
    return path


# ------------------------------------------------------------------------------------ help, version
def test_version(capsys):
    code, out, err = run_main(["--version"], capsys)
    assert code == 0 and out.strip() == f"gphdm {gphdm.__version__}"


@pytest.mark.parametrize("command", COMMANDS)
def test_help_explains_every_option(command, capsys):
    code, out, _ = run_main([command, "--help"], capsys)
    assert code == 0
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction").choices[command]
    for action in sub._actions:
        assert action.help, f"{command}: option {action.option_strings or action.dest} has no help"
        for opt in action.option_strings:
            assert opt in out, f"{command} --help does not mention {opt}"
        if not action.option_strings:
            assert action.metavar in out


def test_top_help_lists_commands(capsys):
    code, out, _ = run_main(["--help"], capsys)
    assert code == 0
    for c in COMMANDS:
        assert c in out


def test_package_docstring_lists_every_command():
    import gphdm.cli

    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    assert set(sub.choices) == set(COMMANDS)  # a new command joins COMMANDS, and so the help tests
    for c in sub.choices:
        assert f"``{c}``" in gphdm.cli.__doc__, f"gphdm.cli's docstring does not list the command {c!r}"


def test_console_script_is_declared():
    text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    assert 'gphdm = "gphdm.cli.main:main"' in text


# ------------------------------------------------------------------------------------ bad input
def _corrupt(tmp_path) -> Path:
    p = tmp_path / "corrupt.pt"
    p.write_bytes(b"this is not a model file\x00\x01")
    return p


def _truncated(tmp_path, tiny_model) -> Path:
    p = tmp_path / "truncated.pt"
    data = tiny_model.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    return p


BAD = {
    # argparse
    "no command": [],
    "unknown command": ["frobnicate"],
    "unknown option": ["evaluate", "{model}", "--frob"],
    "train no --out": ["train"],
    "train zero iterations": ["train", "--out", "{tmp}/m.pt", "--iterations", "0"],
    "train negative iterations": ["train", "--out", "{tmp}/m.pt", "--iterations", "-5"],
    "train text iterations": ["train", "--out", "{tmp}/m.pt", "--iterations", "many"],
    "train bad latent dim": ["train", "--out", "{tmp}/m.pt", "--latent-dim", "0"],
    "train lr (no learning rate any more)": ["train", "--out", "{tmp}/m.pt", "--lr", "0.1"],
    "train bad geometry": ["train", "--out", "{tmp}/m.pt", "--geometry", "spherical"],
    "train bad gp": ["train", "--out", "{tmp}/m.pt", "--gp", "approximate"],
    "train zero inducing": ["train", "--out", "{tmp}/m.pt", "--gp", "sparse", "--inducing", "0"],
    "train inducing without sparse": ["train", "--out", "{tmp}/m.pt", "--inducing", "20"],
    "demo zero iterations": ["demo", "--out", "{tmp}/d", "--iterations", "0"],
    "compare zero dims": ["compare", "--out", "{tmp}/c", "--latent-dims", "0"],
    "compare zero iterations": ["compare", "--out", "{tmp}/c", "--iterations", "0"],
    "generate bad method": ["generate", "{model}", "--method", "teleport", "--start", "La", "--goal", "St",
                            "--out", "{tmp}/x.csv"],
    "generate bad steps": ["generate", "{model}", "--method", "geodesic", "--start", "La", "--goal", "St",
                           "--steps", "1", "--out", "{tmp}/x.csv"],
    "plot bad kind": ["plot", "{model}", "--out", "{tmp}/x.png", "--kind", "pie"],
    # files and data
    "train missing data": ["train", "--data", "{tmp}/nowhere", "--out", "{tmp}/m.pt"],
    "train empty data folder": ["train", "--data", "{empty}", "--out", "{tmp}/m.pt"],
    "train bad poses spec": ["train", "--data", "poses:only-one", "--out", "{tmp}/m.pt"],
    "train resume without checkpoint": ["train", "--out", "{tmp}/never.pt", "--resume"],
    "compare missing data": ["compare", "--out", "{tmp}/c", "--data", "{tmp}/nowhere"],
    "evaluate missing model": ["evaluate", "{tmp}/missing.pt"],
    "evaluate corrupt model": ["evaluate", "{corrupt}"],
    "evaluate truncated model": ["evaluate", "{truncated}"],
    "evaluate folder as model": ["evaluate", "{tmp}"],
    "plot missing model": ["plot", "{tmp}/missing.pt", "--out", "{tmp}/x.png"],
    "plot corrupt model": ["plot", "{corrupt}", "--out", "{tmp}/x.png"],
    "plot bad suffix": ["plot", "{model}", "--out", "{tmp}/x.jpg"],
    "generate missing model": ["generate", "{tmp}/missing.pt", "--method", "geodesic", "--start", "La",
                               "--goal", "St", "--out", "{tmp}/x.csv"],
    "generate corrupt model": ["generate", "{corrupt}", "--method", "geodesic", "--start", "La", "--goal", "St",
                               "--out", "{tmp}/x.csv"],
    "generate bad suffix": ["generate", "{model}", "--method", "geodesic", "--start", "La", "--goal", "St",
                            "--out", "{tmp}/x.txt"],
    "generate unknown class": ["generate", "{model}", "--method", "geodesic", "--start", "Xyz", "--goal", "St",
                               "--out", "{tmp}/x.csv"],
    "generate class without data": ["generate", "{model}", "--method", "geodesic", "--start", "La", "--goal",
                                    "pFG", "--out", "{tmp}/x.csv"],
    "generate missing goal": ["generate", "{model}", "--method", "pullback", "--start", "La",
                              "--out", "{tmp}/x.csv"],
    "generate bad point": ["generate", "{model}", "--method", "geodesic", "--start", "0.1,0.2,0.3,0.4",
                           "--goal", "St", "--out", "{tmp}/x.csv"],
    "generate point outside disk": ["generate", "{model}", "--method", "geodesic", "--start", "0.9,0.9",
                                    "--goal", "St", "--out", "{tmp}/x.csv"],
    "train taxonomy kernel without back-constraints": ["train", "--out", "{tmp}/m.pt", "--iterations", "1",
                                                        "--back-constraint-kernel", "taxonomy"],
    "compare taxonomy kernel with free latents": ["compare", "--out", "{tmp}/c", "--free-latents",
                                                  "--back-constraint-kernel", "taxonomy"],
    "demo unknown class": ["demo", "--out", "{tmp}/d", "--start", "Xyz"],
    "demo same classes": ["demo", "--out", "{tmp}/d", "--start", "St", "--goal", "St"],
    "demo out is a file": ["demo", "--out", "{corrupt}"],
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_is_one_line_and_status_2(case, tmp_path, tiny_model, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    subs = {"tmp": str(tmp_path), "model": str(tiny_model), "corrupt": str(_corrupt(tmp_path)),
            "truncated": str(_truncated(tmp_path, tiny_model)), "empty": str(empty)}
    argv = [a.format(**subs) for a in BAD[case]]
    code, out, err = run_main(argv, capsys)
    line = one_error_line(err)
    assert code == 2, (case, line)
    assert out == ""


def test_bad_input_messages_say_what_and_where(tmp_path, tiny_model, capsys):
    code, _, err = run_main(["evaluate", str(tmp_path / "missing.pt")], capsys)
    assert "missing.pt" in one_error_line(err)
    code, _, err = run_main(["train", "--out", str(tmp_path / "m.pt"), "--iterations", "0"], capsys)
    line = one_error_line(err)
    assert "--iterations" in line and "train" in line
    code, _, err = run_main(["generate", str(tiny_model), "--method", "geodesic", "--start", "Lq", "--goal", "St",
                             "--out", str(tmp_path / "x.csv")], capsys)
    line = one_error_line(err)
    assert "--start" in line and "'Lq'" in line and "La" in line
    code, _, err = run_main(["plot", str(tiny_model), "--out", str(tmp_path / "x.svg")], capsys)
    assert ".svg" in one_error_line(err)


def test_unexpected_error_is_one_line_status_1(monkeypatch, tiny_model, capsys):
    from gphdm.cli import evaluate

    def boom(args, signals):
        raise RuntimeError("kaboom\nsecond line")

    monkeypatch.setattr(evaluate, "cmd_evaluate", boom)
    code, _, err = run_main(["evaluate", str(tiny_model)], capsys)
    assert code == 1
    assert "kaboom second line" in one_error_line(err)
    code, _, err = run_main(["--debug", "evaluate", str(tiny_model)], capsys)
    assert code == 1 and "Traceback" in err and "kaboom" in err
    code, _, err = run_main(["evaluate", str(tiny_model), "--debug"], capsys)
    assert code == 1 and "Traceback" in err


def test_debug_shows_traceback_for_bad_input(tmp_path, capsys):
    code, _, err = run_main(["--debug", "evaluate", str(_corrupt(tmp_path))], capsys)
    assert code == 2 and "Traceback" in err and err.strip().splitlines()[-1].startswith("gphdm: error:")


# ------------------------------------------------------------------------------------ commands
def test_evaluate_table_and_json(tiny_model, capsys):
    code, out, err = run_main(["evaluate", str(tiny_model)], capsys)
    assert code == 0 and err == ""
    for word in ("stress", "MSJ (x100)", "MSE (x100)", "GPHDM"):
        assert word in out
    code, out, _ = run_main(["evaluate", str(tiny_model), "--json"], capsys)
    res = json.loads(out)
    assert code == 0 and res["model"] == "GPHDM" and res["latent_dim"] == 2
    for key in ("stress", "msj", "mse"):
        assert set(res[key]) >= {"mean", "std", "n"}
    assert res["stress"]["mean"] >= 0


def test_plot_both_kinds(tiny_model, tmp_path, capsys):
    import matplotlib.image as mpimg

    for kind, name in (("latent", "l.png"), ("distance-error", "d.png"), ("latent", "l.pdf")):
        code, out, err = run_main(["plot", str(tiny_model), "--out", str(tmp_path / name), "--kind", kind], capsys)
        assert code == 0, err
        assert (tmp_path / name).stat().st_size > 1000
    assert mpimg.imread(tmp_path / "l.png").ndim == 3
    assert (tmp_path / "l.pdf").read_bytes()[:4] == b"%PDF"


def test_generate_geodesic_csv_npz_and_point(tiny_model, tmp_path, capsys):
    from gphdm.generation import Motion

    code, out, err = run_main(["generate", str(tiny_model), "--method", "geodesic", "--start", "La", "--goal", "St",
                               "--steps", "12", "--out", str(tmp_path / "g.csv")], capsys)
    assert code == 0, err
    m = Motion.load(tmp_path / "g.csv")
    assert m.mean.shape == (12, 24) and m.latent.shape == (12, 3)
    # a latent point in Poincare coordinates, to npz
    code, out, err = run_main(["generate", str(tiny_model), "--method", "geodesic", "--start", "0.05,-0.1",
                               "--goal", "St", "--steps", "5", "--out", str(tmp_path / "g.npz")], capsys)
    assert code == 0, err
    m2 = Motion.load(tmp_path / "g.npz")
    assert m2.latent.shape == (5, 3)
    p = gphdm.load(tiny_model).manifold.to_poincare(m2.latent[0])
    assert torch.allclose(p, torch.tensor([0.05, -0.1], dtype=torch.float64), atol=1e-10)


def test_train_then_evaluate_in_process(small_data, tmp_path, capsys):
    out = tmp_path / "m.pt"
    code, o, err = run_main(["train", "--data", str(small_data), "--out", str(out), "--iterations", "2",
                             "--geometry", "euclidean", "--no-dynamics", "--latent-dim", "3"], capsys)
    assert code == 0, err
    m = gphdm.load(out)
    assert m.name == "GPLVM" and m.latent_dim == 3 and m.fitted_iterations == 2
    assert Path(str(out) + ".ckpt").exists()
    # a resume with a conflicting option is refused, naming it
    code, _, err = run_main(["train", "--out", str(out), "--resume", "--geometry", "hyperbolic",
                             "--iterations", "3"], capsys)
    assert code == 2 and "--geometry" in one_error_line(err)
    # resume to a larger total
    code, _, err = run_main(["train", "--out", str(out), "--resume", "--iterations", "3"], capsys)
    assert code == 0, err
    assert gphdm.load(out).fitted_iterations == 3


def test_keyboard_interrupt_in_process_is_130(monkeypatch, tiny_model, capsys):
    from gphdm.cli import evaluate

    def interrupted(args, signals):
        raise KeyboardInterrupt

    monkeypatch.setattr(evaluate, "cmd_evaluate", interrupted)
    code, _, err = run_main(["evaluate", str(tiny_model)], capsys)
    assert code == 130 and "interrupted" in err and "Traceback" not in err


def test_report_escapes_and_embeds(tmp_path):
    import matplotlib.figure

    from gphdm.cli.report import Report
    from gphdm.plotting import save_figure

    fig = matplotlib.figure.Figure()
    fig.add_subplot(1, 1, 1).plot([0, 1], [1, 0])
    save_figure(fig, tmp_path / "a.png")
    rep = Report("T <&>", subtitle="s")
    rep.paragraph("use `x < y` here & <b>not bold</b>")
    rep.table(["a", "b"], [["1", "<2>"]])
    rep.figure(tmp_path / "a.png", "cap", "text")
    html = rep.write(tmp_path / "r.html").read_text()
    assert "<code>x &lt; y</code>" in html and "&lt;b&gt;not bold" in html and "&lt;2&gt;" in html
    assert 'data-file="a.png"' in html and "data:image/png;base64," in html
    assert "http://" not in html and "https://" not in html and "<script" not in html


# ------------------------------------------------------------------------------------ end to end (slow)
DEMO_FILES = ["model.pt", "metrics.json", "latent.png", "latent.pdf", "distance_error.png", "filmstrip.png",
              "motion.gif", "report.html"] + [f"{kind}_{m}.{ext}" for m in ("mean", "conditional", "pullback", "geodesic")
                                for kind, ext in (("path", "png"), ("joint", "png"), ("motion", "csv"))]


@pytest.mark.slow
def test_demo_quick_end_to_end(tmp_path):
    import matplotlib.image as mpimg

    from gphdm.generation import Motion

    out = tmp_path / "demo"
    t = time.perf_counter()
    r = cli("demo", "--out", out, "--quick", "--iterations", "3", "--steps", "16", "--generation-iterations", "15",
            timeout=600)
    elapsed = time.perf_counter() - t
    stages = [ln for ln in r.stderr.splitlines() if re.match(r"gphdm demo: \[\s*[\d.]+ s\]", ln)]
    assert len(stages) >= 8, r.stderr
    assert "Traceback" not in r.stderr
    for name in DEMO_FILES:
        p = out / name
        assert p.is_file() and p.stat().st_size > 0, name
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("stress", "msj", "mse"):
        assert metrics[key]["mean"] is not None and metrics[key]["mean"] >= 0
    assert metrics["training"]["iterations"] == 3
    assert set(metrics["generation"]["motions"]) == {"mean", "conditional", "pullback", "geodesic"}
    for name in DEMO_FILES:
        if name.endswith(".png"):
            img = mpimg.imread(out / name)
            assert img.ndim == 3 and min(img.shape[:2]) > 100, name
        if name.endswith(".csv"):
            m = Motion.load(out / name)
            assert m.mean.shape[1] == 24 and bool(torch.isfinite(m.mean).all())
    html = (out / "report.html").read_text(encoding="utf-8")
    for name in DEMO_FILES:
        if name.endswith(".png"):
            assert f'data-file="{name}"' in html, name
    assert html.count("data:image/png;base64,") == sum(n.endswith(".png") for n in DEMO_FILES)
    assert html.count("data:image/gif;base64,") == 1 and 'data-file="motion.gif"' in html
    assert "stress" in html and "MSJ" in html and "<table>" in html
    assert gphdm.load(out / "model.pt").fitted_iterations == 3
    print(f"demo --quick --iterations 3: {elapsed:.1f} s")


@pytest.mark.slow
def test_compare_tiny(tmp_path, small_data):
    """The table's form, by the default protocol (the taxonomy-based back-constraints); two seeds give a
    spread over seeds."""
    import matplotlib.image as mpimg

    out = tmp_path / "cmp"
    r = cli("compare", "--out", out, "--data", small_data, "--latent-dims", "2", "--iterations", "3",
            "--seeds", "0", "1", timeout=600)
    table = (out / "table.md").read_text(encoding="utf-8")
    for name in ("GPLVM", "GPDM", "GPHLVM", "GPHDM"):
        assert f"| {name} " in table
        for seed in (0, 1):
            m = gphdm.load(out / f"{name.lower()}_d2_s{seed}.pt")
            assert m.fitted_iterations == 3 and m.config["back_constraints"]
            assert m.config["back_constraint_kernel"] == "taxonomy"
    rows = [ln for ln in table.splitlines() if ln.startswith("| GP")]
    assert len(rows) == 4 and all(ln.count("±") == 3 and "| 0/2 |" in ln for ln in rows)
    assert "**" in table and "taxonomy-based back-constraints (the paper's protocol" in table
    assert "standard deviation over the seeds" in table and "MSE GPHDM <= 3 x MSE GPHLVM, or RMS < 1 degree" in table
    data = json.loads((out / "table.json").read_text())
    assert [m["name"] for m in data["rows"]] == ["GPLVM", "GPDM", "GPHLVM", "GPHDM"]
    assert len(data["runs"]) == 8 and data["settings"]["seeds"] == [0, 1] and data["settings"]["back_constraints"]
    for row in data["rows"]:  # the spread is the standard deviation of the two seeds' means
        per = [run["stress"]["mean"] for run in data["runs"] if run["name"] == row["name"]]
        assert row["stress"]["mean"] == pytest.approx(sum(per) / 2, rel=1e-12)
        assert row["stress"]["std"] == pytest.approx(abs(per[0] - per[1]) / 2 ** 0.5, rel=1e-9)
    assert {c["criterion"] for c in data["criteria"]} >= {"stress GPHDM < GPDM", "MSE GPHDM <= 3 x MSE GPHLVM, or RMS < 1 degree"}
    assert mpimg.imread(out / "models.png").ndim == 3
    assert (out / "models.pdf").read_bytes()[:4] == b"%PDF"
    assert "GPHDM" in r.stdout and "reached the cap before converging" in r.stderr
    free = cli("compare", "--out", tmp_path / "free", "--data", small_data, "--latent-dims", "2", "--iterations", "2",
               "--free-latents", timeout=600)
    data = json.loads((tmp_path / "free" / "table.json").read_text())
    assert not data["settings"]["back_constraints"] and "free latents" in data["protocol"]
    assert not any("MSE" in c["criterion"] for c in data["criteria"])
    assert not gphdm.load(tmp_path / "free" / "gphdm_d2_s0.pt").config["back_constraints"]
    assert free.returncode == 0


def _wait_for_new(path: Path, proc, old=None, timeout=180.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"training ended (status {proc.returncode}) before it could be interrupted:\n{err}")
        try:
            st = path.stat()
            stamp = (st.st_ino, st.st_mtime_ns)
            if stamp != old and st.st_size > 0:
                return stamp
        except FileNotFoundError:
            pass
        time.sleep(0.02)
    proc.kill()
    raise AssertionError(f"no checkpoint {path} after {timeout} s")


@pytest.mark.slow
def test_train_interrupt_and_resume_equals_uninterrupted(tmp_path, small_data):
    total = 8
    base = ["train", "--data", str(small_data), "--iterations", str(total), "--seed", "3", "--checkpoint-every", "1"]
    model = tmp_path / "m.pt"
    ckpt = Path(str(model) + ".ckpt")
    cmd = [sys.executable, "-m", "gphdm.cli.main", *base, "--out", str(model)]

    # 1. SIGINT after the first checkpoint: status 130, one line naming the iteration and the checkpoint
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_new(ckpt, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    msg = [ln for ln in err.splitlines() if "interrupted at iteration" in ln]
    assert len(msg) == 1 and str(ckpt) in msg[0] and "resume with --resume" in msg[0], err
    assert "Traceback" not in err
    k = int(re.search(r"interrupted at iteration (\d+)", msg[0]).group(1))
    saved = gphdm.load(ckpt)
    assert saved.fitted_iterations == k and 1 <= k < total
    assert not model.exists()

    # 2. resume, then SIGTERM after its next checkpoint: status 143
    proc = subprocess.Popen(cmd + ["--resume"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_new(ckpt, proc, old=(ckpt.stat().st_ino, ckpt.stat().st_mtime_ns))
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:  # it finished first (a fast machine): nothing left to interrupt
        assert gphdm.load(model).fitted_iterations == total
    else:
        assert proc.returncode == 143, err
        assert "interrupted at iteration" in err and "Traceback" not in err
        k2 = gphdm.load(ckpt).fitted_iterations
        assert k <= k2 < total
        print(f"SIGINT at iteration {k}, SIGTERM at {k2} of {total}")
        # 3. resume to the end
        r = cli(*base, "--out", model, "--resume")
        assert "resuming" in r.stderr

    # 4. the same run without interruption
    other = tmp_path / "u.pt"
    cli(*base, "--out", other)
    a, b = gphdm.load(model), gphdm.load(other)
    assert a.fitted_iterations == b.fitted_iterations == total
    sa, sb = a.state_dict(), b.state_dict()
    assert sa.keys() == sb.keys()
    for key in sa:
        assert torch.allclose(sa[key], sb[key], rtol=0, atol=1e-8), key


# ------------------------------------------------------------------------------------ what a new user trips over
def test_train_reports_how_training_ended_and_accepts_graph_radius_none(small_data, tmp_path, capsys):
    out = tmp_path / "m.pt"
    code, _, err = run_main(["train", "--data", str(small_data), "--out", str(out), "--iterations", "3",
                             "--graph-radius", "none"], capsys)
    assert code == 0, err
    assert "NOT converged after 3 iterations" in err and "max_iterations 3 reached" in err
    m = gphdm.load(out)
    assert m.config["graph_radius"] is None and m.config["dynamics_weight"] == "balanced"
    assert m.resolved_dynamics_weight == pytest.approx(24 / 2)
    code, o, _ = run_main(["evaluate", str(out), "--json"], capsys)
    info = json.loads(o)["training"]
    assert info["converged"] is False and info["iterations"] == 3 and "max_iterations" in info["stop_reason"]
    # resuming says nothing about --data it was not given
    code, _, err = run_main(["train", "--out", str(out), "--resume", "--iterations", "4"], capsys)
    assert code == 0 and "--data" not in err


def test_train_a_sparse_model_and_resume_it(small_data, tmp_path, capsys):
    out = tmp_path / "sparse.pt"
    code, _, err = run_main(["train", "--data", str(small_data), "--out", str(out), "--iterations", "3",
                             "--gp", "sparse", "--inducing", "25"], capsys)
    assert code == 0, err
    m = gphdm.load(out)
    assert m.config["gp"] == "sparse" and m.gp_y.coords.shape == (25, 2)
    assert m.fit_info["gp"].startswith("sparse") and "sparse GP" in m.fit_info["preconditioner"]
    code, _, err = run_main(["train", "--out", str(out), "--resume", "--iterations", "5", "--gp", "exact"], capsys)
    assert code == 2 and "gp='sparse'" in err, err
    code, _, err = run_main(["train", "--out", str(out), "--resume", "--iterations", "5"], capsys)
    assert code == 0, err
    assert gphdm.load(out).fitted_iterations == 5


@pytest.mark.parametrize("name", ["m.txt", "noext"])
def test_train_refuses_a_model_path_without_pt(tmp_path, name, capsys):
    code, _, err = run_main(["train", "--out", str(tmp_path / name), "--iterations", "1"], capsys)
    assert code == 2 and "unsupported suffix" in one_error_line(err)
    assert not (tmp_path / name).exists()


def test_corrupt_model_message_gives_no_unsafe_advice(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    torch.save({"obj": Path("x")}, bad)  # a pickled object: torch's safe loader refuses it
    code, _, err = run_main(["evaluate", str(bad)], capsys)
    line = one_error_line(err)
    assert code == 2 and "not a readable gphdm model file" in line
    assert "weights_only" not in line and "torch.load" not in line


def test_api_train_and_cli_train_give_the_same_model(small_data, tmp_path, capsys):
    from gphdm.datasets import load

    out = tmp_path / "cli.pt"
    code, _, err = run_main(["train", "--data", str(small_data), "--out", str(out), "--iterations", "4"], capsys)
    assert code == 0, err
    api = gphdm.GPHDM(2).fit(load(small_data), max_iterations=4, seed=0, progress=False)
    cli_model = gphdm.load(out)
    assert cli_model.config == api.config
    for (n, p), (_, q) in zip(cli_model.named_parameters(), api.named_parameters()):
        assert torch.equal(p, q), n


def test_readme_python_example_runs_as_printed(tmp_path, monkeypatch):
    """The README's Python block, run as printed from `import gphdm` on, with a smaller budget only."""
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    block = readme.split("## Python API", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    assert "model.fit(data, seed=0)" in block
    code = block.replace("model.fit(data, seed=0)", "model.fit(data, seed=0, max_iterations=2)")
    code = code.replace("hand_grasps(seed=0)", "hand_grasps(seed=0, per_grasp=1)")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {})
    assert (tmp_path / "gphdm.pt").exists() and (tmp_path / "lateral_to_stick.csv").exists()


def test_train_checks_the_output_folder_before_training(tmp_path, capsys):
    code, _, err = run_main(["train", "--out", str(tmp_path / "missing" / "m.pt"), "--iterations", "1"], capsys)
    line = one_error_line(err)
    assert code == 2 and "does not exist" in line and "missing" in line
    assert "training" not in err  # refused before any training


def test_train_saves_to_a_fallback_when_the_final_write_fails(small_data, tmp_path, monkeypatch, capsys):
    import gphdm.models.serialization as ser

    out = tmp_path / "m.pt"
    real = ser.atomic_write_bytes

    def fail_on_target(path, data):
        if Path(path) == out:
            raise PermissionError(13, "Permission denied")
        return real(path, data)

    monkeypatch.setattr(ser, "atomic_write_bytes", fail_on_target)
    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    code, o, err = run_main(["train", "--data", str(small_data), "--out", str(out), "--iterations", "2"], capsys)
    assert code == 0, err
    assert "saved to" in err and (work / "m.pt").exists() and not out.exists()
    assert str(work / "m.pt") in o


def test_generate_refuses_the_same_start_and_goal(tiny_model, tmp_path, capsys):
    code, _, err = run_main(["generate", str(tiny_model), "--method", "geodesic", "--start", "La", "--goal", "La",
                             "--out", str(tmp_path / "g.csv")], capsys)
    assert code == 2 and "same" in one_error_line(err)


def test_a_motion_files_latent_row_is_accepted_as_start(tiny_model, tmp_path, capsys):
    code, _, err = run_main(["generate", str(tiny_model), "--method", "geodesic", "--start", "La", "--goal", "St",
                             "--steps", "5", "--out", str(tmp_path / "g.csv")], capsys)
    assert code == 0, err
    lines = (tmp_path / "g.csv").read_text().splitlines()
    header = next(line for line in lines if line.startswith("step,")).split(",")
    row = next(line for line in lines if line.startswith("2,")).split(",")
    lorentz = ",".join(row[header.index("x0"):])
    code, _, err = run_main(["generate", str(tiny_model), "--method", "geodesic", "--start", lorentz, "--goal", "St",
                             "--steps", "5", "--out", str(tmp_path / "h.csv")], capsys)
    assert code == 0, err
    from gphdm.generation.motion import Motion

    start = Motion.load(tmp_path / "h.csv").start
    assert start.startswith("point(")
    code, _, err = run_main(["generate", str(tiny_model), "--method", "geodesic", "--start", start, "--goal", "St",
                             "--steps", "5", "--out", str(tmp_path / "i.csv")], capsys)
    assert code == 0, err
    # two numbers are Poincare coordinates; outside the unit disk the message says what to give instead
    code, _, err = run_main(["generate", str(tiny_model), "--method", "geodesic", "--start", "5.0,3.0",
                             "--goal", "St", "--out", str(tmp_path / "j.csv")], capsys)
    assert code == 2 and "give all 3" in one_error_line(err)


def test_one_colour_per_class_across_the_demo_figures(tiny_model):
    """The latent plot, the path plot and the joint plot give a class the same colour (read from the figures)."""
    import matplotlib.colors as mcolors

    from gphdm.cli.plot import label_colors, latent_figure, model_colors
    from gphdm.plotting import plot_joint, plot_path

    model = gphdm.load(tiny_model)
    palette = model_colors(model)
    cls = model.end_nodes[0]
    want = mcolors.to_rgb(palette[cls])

    def colours_of(fig, label):
        out = set()
        legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
        for ax in fig.axes:
            for line in ax.get_lines():
                if line.get_label() == label:
                    out.add(mcolors.to_rgb(line.get_color()))
        for leg in legends:
            for text, handle in zip(leg.get_texts(), leg.legend_handles):
                if text.get_text() == label and hasattr(handle, "get_color"):
                    out.add(mcolors.to_rgb(handle.get_color()))
        return out

    lat = latent_figure(model)
    path = plot_path(model.latents, model.geometry, model.end_nodes, [model.latents[0]], start_nodes=model.start_nodes,
                     colors=palette)
    labels = [f"{cls} (reversed)"]
    joint = plot_joint(model.latents[0][:, :1].repeat(1, 24), None, 0, model.dataset.joint_names,
                       references=[model.dataset.trajectories[0]], labels=labels, colors=label_colors(labels, palette))
    assert colours_of(joint, labels[0]) == {want}
    seen_lat, seen_path = colours_of(lat, cls), colours_of(path, cls)
    assert seen_lat <= {want} and seen_path <= {want} and (seen_lat | seen_path), (seen_lat, seen_path)


@pytest.mark.slow
def test_demo_train_and_api_give_the_same_model(tmp_path, capsys):
    """One set of defaults: the demo's model, `gphdm train` on the built-in data and GPHDM(2).fit agree."""
    # one thread everywhere (the CLI would take one on a busy machine): bitwise equality needs the same
    # order of floating-point reductions
    code, _, err = run_main(["--threads", "1", "demo", "--out", str(tmp_path / "demo"), "--iterations", "3",
                             "--generation-iterations", "2"], capsys)
    assert code in (0, 1), err
    code, _, err = run_main(["--threads", "1", "train", "--out", str(tmp_path / "m.pt"), "--iterations", "3"], capsys)
    assert code == 0, err
    demo, train = gphdm.load(tmp_path / "demo" / "model.pt"), gphdm.load(tmp_path / "m.pt")
    api = gphdm.GPHDM(2).fit(hand_grasps(seed=0), max_iterations=3, seed=0, progress=False, threads=1)
    assert demo.fit_info["threads"] == train.fit_info["threads"] == api.fit_info["threads"] == 1
    assert demo.config == train.config == api.config
    for (n, p), (_, q), (_, r) in zip(demo.named_parameters(), train.named_parameters(), api.named_parameters()):
        assert torch.equal(p, q) and torch.equal(q, r), n


def test_threads_option_overrides_the_small_problem_choice(small_data, tmp_path, capsys):
    out = tmp_path / "m.pt"
    code, _, err = run_main(["--threads", "2", "train", "--data", str(small_data), "--out", str(out),
                             "--iterations", "1"], capsys)
    assert code == 0, err
    assert gphdm.load(out).fit_info["threads"] == 2 and "2 thread(s)" in err
    code, _, err = run_main(["train", "--data", str(small_data), "--out", str(out), "--iterations", "1"], capsys)
    assert code == 0 and gphdm.load(out).fit_info["threads"] == 1  # fit()'s own choice below 500 samples


def test_generate_says_in_one_line_where_a_mean_rollout_came_to_rest(tiny_model, tmp_path, capsys):
    """A start far from the data (Poincare radius 0.9993, hyperbolic distance 8 from the origin): the mean
    rollout stops after one step and generate warns once, naming the nearest class."""
    out = tmp_path / "rest.csv"
    code, _, err = run_main(["generate", str(tiny_model), "--method", "mean", "--start", "0.9993,0",
                             "--steps", "10", "--out", str(out)], capsys)
    assert code == 0
    lines = [ln for ln in err.splitlines() if "came to rest" in ln]
    assert len(lines) == 1 and "warning: mean prediction came to rest after 2 points" in lines[0]
    assert "from class " in lines[0]


def test_generate_says_in_one_line_that_a_conditional_path_ran_in_stages(tiny_model, tmp_path, capsys):
    """With the model's dynamics noise at its floor the conditional path runs through the noise continuation,
    and generate says so in one line, naming the stages' noises; the motion's info lists them."""
    import math

    from gphdm.generation import Motion

    m = gphdm.load(tiny_model)
    with torch.no_grad():
        m.dynamics_noise.raw.fill_(math.log(1e-14))
    floor = tmp_path / "floor.pt"
    m.save(floor)
    out = tmp_path / "c.npz"
    code, _, err = run_main(["generate", str(floor), "--method", "conditional", "--start", "La", "--goal", "St",
                             "--steps", "8", "--out", str(out)], capsys)
    assert code == 0, err
    lines = [ln for ln in err.splitlines() if "stages" in ln]
    stages = Motion.load(out).info["stages"]
    assert len(stages) >= 3 and len(lines) == 1, (stages, err)
    assert f"note: the path was optimized in {len(stages)} stages, the first {len(stages) - 1} with" in lines[0], lines


def test_generate_says_in_one_line_that_a_conditional_path_left_the_data(tiny_model, tmp_path, capsys):
    """A conditional path with points where the dynamics GP is near its prior (the tiny model's La -> St has them:
    its 4 motions leave most of the disk empty) gets one note naming how many and how far; the motion's info has
    the figures. A geodesic, which has no such report, gets none."""
    from gphdm.generation import Motion

    out = tmp_path / "c.npz"
    code, _, err = run_main(["generate", str(tiny_model), "--method", "conditional", "--start", "La", "--goal", "St",
                             "--steps", "8", "--out", str(out)], capsys)
    assert code == 0, err
    info = Motion.load(out).info
    lines = [ln for ln in err.splitlines() if "off the data" in ln]
    assert info["off_data_points"] >= 1 and len(lines) == 1, (info, err)
    assert f"note: {info['off_data_points']} of 8 path points lie off the data" in lines[0], lines
    assert f"up to {info['farthest_from_data']:.3g} from the nearest training latent" in lines[0], lines
    code, _, err = run_main(["generate", str(tiny_model), "--method", "geodesic", "--start", "La", "--goal", "St",
                             "--steps", "8", "--out", str(tmp_path / "g.npz")], capsys)
    assert code == 0 and "off the data" not in err, err


def test_generate_dynamics_noise_reaches_the_path_and_is_said(tiny_model, tmp_path, capsys):
    """--dynamics-noise 1 gives the conditional path the training steps' variance as its noise: the motion's info
    says so and generate prints one note; with another method, or a value that is not 'model' or a positive
    number, one error line and exit 2. --timing reaches every motion of --all-pairs."""
    from gphdm.generation import Motion

    out = tmp_path / "c.npz"
    code, _, err = run_main(["generate", str(tiny_model), "--method", "conditional", "--start", "La", "--goal", "St",
                             "--steps", "8", "--dynamics-noise", "1", "--out", str(out)], capsys)
    assert code == 0, err
    assert Motion.load(out).info["dynamics_noise_from"] == "the training steps' variance x 1"
    assert len([ln for ln in err.splitlines() if "--dynamics-noise" in ln]) == 1, err
    for argv in (["--method", "pullback", "--dynamics-noise", "1"], ["--method", "conditional", "--dynamics-noise", "0"],
                 ["--method", "conditional", "--dynamics-noise", "steps"]):
        code, _, err = run_main(["generate", str(tiny_model), "--start", "La", "--goal", "St", "--steps", "8", *argv,
                                 "--out", str(tmp_path / "x.npz")], capsys)
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert code == 2 and len(lines) == 1 and "dynamics-noise" in lines[0], (argv, err)
    lib = tmp_path / "lib"
    code, _, err = run_main(["generate", str(tiny_model), "--method", "geodesic", "--all-pairs", "--steps", "6",
                             "--timing", "raw", "--out", str(lib)], capsys)
    assert code == 0, err
    made = sorted(lib.glob("*-*.csv"))
    assert made and all(Motion.load(f).info["timing"].startswith("raw") for f in made), [Motion.load(f).info.get("timing") for f in made[:3]]


def test_train_with_a_coarse_stage_prints_one_line_per_stage(tmp_path, small_data):
    out = tmp_path / "m.pt"
    r = cli("train", "--data", small_data, "--iterations", "4", "--coarse", "3", "--out", out)
    lines = [ln for ln in r.stderr.splitlines() if "stage " in ln and " points): " in ln]
    assert len(lines) == 2 and "stage 1/2 (coarse: every 3rd frame" in lines[0] and "stage 2/2 (all points" in lines[1], r.stderr
    stages = gphdm.load(out).fit_info["stages"]
    assert [st["stage"] for st in stages] == ["coarse: every 3rd frame", "all points"] and stages[1]["iterations"] == 4
    bad = cli("train", "--data", small_data, "--coarse", "1", "--out", tmp_path / "b.pt", check=False)
    err = [ln for ln in bad.stderr.splitlines() if ln.strip()]
    assert bad.returncode == 2 and len(err) == 1 and "--coarse" in err[0], bad.stderr
