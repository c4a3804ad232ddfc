"""``gphdm explore``: the page's data against the model, its command line, and the page itself in a real
browser (headless Chromium through Selenium; slow): the pose under the pointer, the motions, the embedded
motions (``--motion``) and the 3-D model's ball rotated by dragging."""

from __future__ import annotations

import csv
import math
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

import gphdm
from gphdm.cli.main import main
from gphdm.datasets import hand_grasps
from gphdm.explorer import explorer_data, render_page, write_explorer
from gphdm.explorer.data import BALL_AZIMUTH, BALL_DRAG_TURN, BALL_ELEVATION
from gphdm.plotting.hand import hand_points

CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    path = tmp_path_factory.mktemp("explore") / "tiny.pt"
    m = gphdm.GPHDM(2).fit(hand_grasps(per_grasp=1).subset([0, 1, 5, 6]), iterations=3, progress=False)
    m.save(path)
    return m, path


def test_grid_is_the_models_std_and_its_error_is_measured(tiny):
    m, _ = tiny
    data = explorer_data(m, grid=9, std="grid")
    assert data["std"] == "grid" and data["decoder"]["cholesky"] is None
    import base64

    std = np.frombuffer(base64.b64decode(data["grid"]["panels"][0]["std"]), "<f8").reshape(9, 9)
    ticks = np.linspace(-data["radius"], data["radius"], 9)
    j, i = 6, 3  # row = second coordinate, column = first
    p = torch.tensor([ticks[i], ticks[j]], dtype=torch.float64)
    _, var = m.predict(m.manifold.from_poincare(p))
    assert std[j, i] == pytest.approx(float(var.sqrt()), rel=1e-12)
    # the stated error, recomputed: the interpolant at every cell centre inside the disk against predict
    mids = 0.5 * (ticks[1:] + ticks[:-1])
    worst = 0.0
    for jj, v in enumerate(mids):
        for ii, u in enumerate(mids):
            corners = std[jj:jj + 2, ii:ii + 2]
            if not np.isfinite(corners).all() or u * u + v * v >= data["radius"] ** 2:
                continue
            _, var = m.predict(m.manifold.from_poincare(torch.tensor([u, v], dtype=torch.float64)))
            worst = max(worst, abs(corners.mean() - float(var.sqrt())))
    assert data["grid"]["std_error"] == pytest.approx(worst, rel=1e-9) and worst > 0
    # a much finer grid interpolates better
    assert explorer_data(m, grid=41, std="grid")["grid"]["std_error"] < worst
    exact = explorer_data(m, grid=5)
    assert exact["std"] == "exact" and exact["decoder"]["cholesky"]


def test_page_is_self_contained(tiny):
    m, _ = tiny
    page = render_page(explorer_data(m, grid=5, pairs=[("La", "St")], methods=["geodesic"]))
    assert not re.search(r"(src|href)=\"?https?:", page) and "<script src" not in page
    assert "gphdm-data" in page and "window.gphdmExplorer" in page


def test_explore_command_errors(tiny, tmp_path, capsys):
    _, path = tiny
    for argv, message in [
        (["--pairs", "La"], "expected START:GOAL"),
        (["--pairs", "La:Nope"], "unknown class"),
        (["--pairs", "La:La"], "same class"),
        (["--methods", "pullback,fast"], "unknown method 'fast'"),
        (["--grid", "0"], "grid"),
    ]:
        code = main(["explore", str(path), "--out", str(tmp_path / "e.html"), *argv])
        err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
        assert code == 2 and len(err) == 1 and message in err[0], (argv, err)
    assert main(["explore", str(path), "--out", str(tmp_path / "e.png")]) == 2
    assert "unsupported suffix" in capsys.readouterr().err
    gplvm = gphdm.GPHDM(2, dynamics=False).fit(hand_grasps(per_grasp=1).subset([0, 1]), iterations=2, progress=False)
    gplvm.save(tmp_path / "gplvm.pt")
    assert main(["explore", str(tmp_path / "gplvm.pt"), "--out", str(tmp_path / "e.html"), "--methods", "mean"]) == 2
    assert "needs a model with a dynamics prior" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------- embedded motions
def _new_motion(frames=6):
    """A motion no test model saw: ``frames`` frames of the first half of a reach of another draw of the built-in
    data, evenly spaced (its first frames alone hardly move from the rest pose, and the test model trained at
    fit()'s default cap embeds them all at one point: the ball test could not tell them apart on the screen)."""
    Y = hand_grasps(seed=1, per_grasp=1).trajectories[3]
    idx = torch.linspace(0, len(Y) // 2, frames).round().long()
    return Y[idx]


def _write_motion(path, names, Y):
    path.write_text(",".join(names) + "\n" + "\n".join(",".join(repr(float(v)) for v in row) for row in Y) + "\n")
    return path


def _page_data(page):
    return json.loads(re.search(r'<script id="gphdm-data" type="application/json">(.*?)</script>', page.read_text(),
                                re.S).group(1))


def test_embedded_motion_data_and_std_band(tiny):
    m, _ = tiny
    made = []
    data = explorer_data(m, grid=5, embedded={"new.csv": _new_motion()},
                         on_embedding=lambda emb, label: made.append((label, emb)))
    [(label, emb)], [entry] = made, data["embedded"]
    assert label == entry["label"] == "new.csv" and entry["frames"] == len(emb) == 6
    P = m.manifold.to_poincare(emb.latent).numpy()
    assert np.abs(np.array(entry["points"]) - P).max() < 1e-11
    # each disc of the band is the geodesic ball of radius max_d std about its frame's latent: points at that
    # geodesic distance in random directions of the latent's local chart lie on the disc's circle
    C, r = np.array(entry["band"]["centres"]), np.array(entry["band"]["radii"])
    radius = emb.std.max(1).values
    g = torch.Generator().manual_seed(1)
    for _ in range(3):
        u = torch.randn(len(emb), m.latent_dim, generator=g, dtype=torch.float64)
        u = radius[:, None] * u / u.norm(dim=1, keepdim=True)
        step = torch.einsum("tad,td->ta", m.manifold.basis(emb.latent), u)
        edge = m.manifold.to_poincare(m.manifold.exp(emb.latent, step))
        assert np.abs(np.linalg.norm(edge.numpy() - C, axis=1) - r).max() < 1e-9
    assert np.all(np.linalg.norm(P - C, axis=1) < r)
    assert np.array(entry["latent_std"]) == pytest.approx(emb.std.numpy(), abs=1e-12)
    assert entry["converged"] is emb.info["converged"]
    assert entry["info"].startswith("converged in" if emb.info["converged"] else "NOT converged")
    assert data["ball"] is None  # a 2-D model has no ball


def test_explore_embeds_a_motion_and_says_whether_it_converged(tiny, tmp_path, capsys, monkeypatch):
    m, path = tiny
    motion = _write_motion(tmp_path / "new.csv", m.dataset.joint_names, _new_motion().numpy())
    page = tmp_path / "e.html"
    # the page's embedding against the library's under the same thread count (the CLI takes one thread on a
    # busy machine, and an optimizer's end point moves with the reductions' order by ~1e-8)
    argv = ["explore", str(path), "--out", str(page), "--pairs", "La:St", "--methods", "geodesic", "--grid", "5",
            "--motion", str(motion), "--threads", str(torch.get_num_threads())]
    assert main(argv) == 0
    [entry] = _page_data(page)["embedded"]
    emb = m.embed(_new_motion())
    assert np.abs(np.array(entry["points"]) - m.manifold.to_poincare(emb.latent).numpy()).max() < 1e-9
    [line] = capsys.readouterr().out.splitlines()
    assert f"new.csv embedded: {entry['info']}," in line and entry["converged"] is emb.info["converged"]
    # an embedding stopped at its cap says so: in the page, in the line printed, and as a warning
    embed = gphdm.GPHDM.embed
    monkeypatch.setattr(gphdm.GPHDM, "embed",
                        lambda self, motion, observed=None: embed(self, motion, observed, iterations=1))
    assert main(argv) == 0
    [entry] = _page_data(page)["embedded"]
    out, err = capsys.readouterr()
    assert entry["converged"] is False and entry["info"].startswith("NOT converged: stopped after 1 iterations")
    assert f"new.csv embedded: {entry['info']}," in out
    assert "warning: the embedding of new.csv did not converge" in err


def test_explore_motion_errors(tiny, tmp_path, capsys):
    m, path = tiny
    names, Y = list(m.dataset.joint_names), _new_motion().numpy()
    good = _write_motion(tmp_path / "good.csv", names, Y)
    (tmp_path / "other").mkdir()
    for motion, message in [
        (_write_motion(tmp_path / "short.csv", names[2:], Y[:, 2:]), "short.csv lacks 2 of the model's joints: RWx_joint, RWy_joint"),
        (tmp_path / "missing.csv", "no such file"),
        (_write_motion(tmp_path / "other" / "good.csv", names, Y), "same file name"),
    ]:
        code = main(["explore", str(path), "--out", str(tmp_path / "e.html"), "--motion", str(good), "--motion", str(motion)])
        err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
        assert code == 2 and len(err) == 1 and str(motion) in err[0] and message in err[0], err  # what and where
        assert "Traceback" not in "".join(err)
    assert not (tmp_path / "e.html").exists()


# ---------------------------------------------------------------------------------------- the browser
def _opened(driver, page) -> dict:
    """Load ``page``, assert it raised no script error, and return the data the page holds."""
    driver.get(page.as_uri())
    assert _errors(driver) == []
    return driver.execute_script("return window.gphdmExplorer.data")


def _browser():
    missing = [n for n, p in (("chromium", CHROMIUM), ("chromedriver", CHROMEDRIVER)) if p is None]
    try:
        from selenium import webdriver
    except ImportError:
        missing.append("selenium")
    if missing:  # a skip naming what is missing (under CI a failure: conftest's rule; .ci/run installs them)
        pytest.skip(f"no {', '.join(missing)} on this machine")
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    opts = Options()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
              "--disable-background-networking", "--disable-component-update", "--disable-sync",
              "--disable-dev-shm-usage", "--window-size=1400,900"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)


def _errors(driver):
    return [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"]


def _value(driver, element_id):
    from selenium.webdriver.common.by import By

    return driver.find_element(By.ID, element_id).get_attribute("data-value")


def _hover(driver, panel, dx, dy):
    """Move the pointer dx, dy CSS pixels from the panel's centre; return the page's latent point."""
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    canvas = driver.find_element(By.ID, f"panel-{panel}")
    ActionChains(driver).move_to_element_with_offset(canvas, dx, dy).perform()
    return np.array(json.loads(_value(driver, "coords"))), canvas.size["width"] / 2


def _joints(driver, n):
    return np.array([float(_value(driver, f"joint-{j}")) for j in range(n)])


def _bilinear(data, panel, u, v):
    import base64

    G, R = data["grid"]["size"], data["radius"]
    S = np.frombuffer(base64.b64decode(data["grid"]["panels"][panel]["std"]), "<f8").reshape(G, G)
    ticks = np.linspace(-R, R, G)
    from scipy.interpolate import RegularGridInterpolator

    return float(RegularGridInterpolator((ticks, ticks), S)([[v, u]])[0])


def _shots_dir(tmp_path):
    """Screenshots go to the test's folder, and also to GPHDM_SCREENSHOTS when set (the README's images)."""
    out = os.environ.get("GPHDM_SCREENSHOTS")
    return [tmp_path] + ([Path(out)] if out else [])


@pytest.mark.slow
@pytest.mark.trained("gphdm-2d")
def test_explorer_in_chromium_2d(trained_paths, trained_models, tmp_path):
    model = trained_models["gphdm-2d"]
    page, motions = tmp_path / "explore.html", tmp_path / "motions"
    assert main(["explore", str(trained_paths["gphdm-2d"]), "--out", str(page), "--pairs", "La:St,Ri:PS",
                 "--methods", "geodesic,mean", "--save-motions", str(motions), "--grid", "31"]) == 0
    driver = _browser()
    try:
        data = _opened(driver, page)
        assert data["std"] == "exact"
        radius, Dy = data["radius"], len(model.dataset.joint_names)
        # the pose under the pointer at three latent points: where the pointer is, and what the model decodes
        for dx, dy in ((0, 0), (90, -60), (-140, 110)):
            p, half = _hover(driver, 0, dx, dy)
            assert np.allclose(p, [dx / half * radius, -dy / half * radius], atol=1.01 * radius / half)
            mean, var = model.predict(model.manifold.from_poincare(torch.as_tensor(p)))
            assert np.abs(_joints(driver, Dy) - mean.numpy()).max() < 1e-9
            assert abs(float(_value(driver, "std")) - float(var.sqrt())) < 1e-9
        # the page's hand is the Python drawing's hand, point by point
        rng = np.random.default_rng(0)
        for _ in range(3):
            angles = rng.normal(0.0, 0.6, Dy)  # in the model's joint order, which the page's roles follow
            ours = driver.execute_script("return window.gphdmExplorer.handPoints(arguments[0])", angles.tolist())
            ref = hand_points(angles, model.dataset.joint_names)
            assert set(ours) == set(ref)
            for k in ref:
                assert np.abs(np.array(ours[k]) - ref[k]).max() < 1e-12, k
        # pick a pair and a method, step through the frames with the keyboard: the motion's CSV rows
        from selenium.webdriver.common.by import By
        from selenium.webdriver.common.keys import Keys
        from selenium.webdriver.support.ui import Select

        Select(driver.find_element(By.ID, "start")).select_by_value("Ri")
        Select(driver.find_element(By.ID, "goal")).select_by_value("PS")
        Select(driver.find_element(By.ID, "method")).select_by_value("geodesic")
        with open(motions / "Ri-PS-geodesic.csv") as f:
            rows = [r for r in csv.reader(ln for ln in f if not ln.startswith("#"))]
        header, rows = rows[0], np.array(rows[1:], dtype=float)
        cols = [header.index(n) for n in model.dataset.joint_names]
        slider = driver.find_element(By.ID, "frame")
        for k in range(len(rows)):
            if k in (0, 7, len(rows) - 1):
                assert np.abs(_joints(driver, Dy) - rows[k, cols]).max() < 1e-9, k
            slider.send_keys(Keys.ARROW_RIGHT)
        for folder in _shots_dir(tmp_path):
            _hover(driver, 0, 90, -60)
            driver.save_screenshot(str(folder / "explorer-hover.png"))
        driver.find_element(By.ID, "play").click()
        driver.implicitly_wait(0)
        import time

        time.sleep(0.6)
        frame = int(driver.find_element(By.ID, "frame").get_attribute("value"))
        assert frame > 0  # playing
        for folder in _shots_dir(tmp_path):
            driver.save_screenshot(str(folder / "explorer-motion.png"))
        assert (tmp_path / "explorer-motion.png").stat().st_size > 10_000
        assert _errors(driver) == []
    finally:
        driver.quit()


@pytest.mark.slow
@pytest.mark.trained("gphdm-3d")
def test_explorer_in_chromium_3d_grid_std(trained_paths, trained_models, tmp_path):
    model = trained_models["gphdm-3d"]
    page = tmp_path / "explore3.html"
    assert main(["explore", str(trained_paths["gphdm-3d"]), "--out", str(page), "--pairs", "La:St",
                 "--methods", "geodesic", "--std", "grid", "--grid", "41"]) == 0
    driver = _browser()
    try:
        data = _opened(driver, page)
        assert data["std"] == "grid" and len(data["grid"]["panels"]) == 3
        bound = data["grid"]["std_error"]
        Dy = len(model.dataset.joint_names)
        for panel, (dx, dy) in ((0, (30, -20)), (1, (-50, 40)), (2, (60, 60))):
            p, _ = _hover(driver, panel, dx, dy)
            assert np.isfinite(p).all()
            a, b = data["grid"]["panels"][panel]["axes"]
            assert p[3 - a - b] == 0.0  # the slice through the origin
            mean, var = model.predict(model.manifold.from_poincare(torch.as_tensor(p)))
            assert np.abs(_joints(driver, Dy) - mean.numpy()).max() < 1e-9
            # the std is the grid's bilinear interpolant at the point (the grid itself is the model's std,
            # and its stated error is measured: test_grid_is_the_models_std_and_its_error_is_measured)
            shown = float(_value(driver, "std"))
            assert shown == pytest.approx(_bilinear(data, panel, p[a], p[b]), abs=1e-12)
            # and the stated error bound (the largest error at the cells' centres, where a bilinear
            # interpolant of a smooth function errs most) holds here against the model's exact std
            assert abs(shown - math.sqrt(float(var))) <= bound, (shown, math.sqrt(float(var)), bound)
        assert _errors(driver) == []
    finally:
        driver.quit()


def _rotation_x(a):
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def _rotation_y(a):
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def _ball_pixels(P, R, size, half_width):
    """Canvas pixels of display points P [n, 3] in the ball's orthographic view with rotation R."""
    Q, s = P @ R.T, size / 2
    return np.stack([s + Q[:, 0] / half_width * s, s - Q[:, 1] / half_width * s], 1)


@pytest.mark.slow
@pytest.mark.trained("gphdm-3d")
def test_explorer_in_chromium_3d_ball_and_embedded_motion(trained_models, tmp_path):
    """The ball: drawn where the documented projection puts the points (the embedded motion's latents from
    model.embed, a training trajectory), turned by drags as the rule predicts, read under the pointer on the
    plane through the centre facing the viewer; the embedded motion played as its decoded mean."""
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import Select

    model = trained_models["gphdm-3d"]
    page, made = tmp_path / "ball.html", []
    write_explorer(model, page, pairs=[("La", "St")], methods=["geodesic"], grid=11, embedded={"new.csv": _new_motion()},
                   on_embedding=lambda emb, label: made.append(emb))
    [emb] = made
    P = model.manifold.to_poincare(emb.latent).numpy()
    shown = _page_data(page)
    T0 = np.array(shown["trajectories"][0]["points"])
    band = shown["embedded"][0]["band"]  # its geometry: test_embedded_motion_data_and_std_band
    centres, radii = np.array(band["centres"]), np.array(band["radii"])
    driver = _browser()
    try:
        data = _opened(driver, page)
        assert data["std"] == "exact"
        ball = driver.find_element(By.ID, "ball")
        size, w = int(ball.get_attribute("width")), data["ball"]["half_width"]
        R = _rotation_x(math.radians(BALL_ELEVATION)) @ _rotation_y(math.radians(BALL_AZIMUTH))
        turn = BALL_DRAG_TURN / size  # per CSS pixel (the canvas is not scaled)

        def check_drawn(R):
            assert np.abs(np.array(driver.execute_script("return window.gphdmExplorer.rotation()")) - R).max() < 1e-12
            drawn = driver.execute_script("return window.gphdmExplorer.drawn('ball')")
            assert np.abs(np.array(drawn["embedded new.csv"]) - _ball_pixels(P, R, size, w)).max() < 1e-6
            assert np.abs(np.array(drawn["trajectory 0"]) - _ball_pixels(T0, R, size, w)).max() < 1e-6
            discs = np.array(drawn["band new.csv"])  # a ball's orthographic projection: a disc of its radius
            assert np.abs(discs[:, :2] - _ball_pixels(centres, R, size, w)).max() < 1e-6
            assert np.abs(discs[:, 2] - radii / w * size / 2).max() < 1e-9
            return np.array(drawn["embedded new.csv"])

        before = check_drawn(R)
        ActionChains(driver).move_to_element(ball).click_and_hold().move_by_offset(60, 0).release().perform()
        R = _rotation_y(turn * 60) @ R
        after = check_drawn(R)
        assert np.abs(after - before).max() > 1.0  # the drag moved the motion on the screen
        ActionChains(driver).move_to_element(ball).click_and_hold().move_by_offset(0, 40).release().perform()
        R = _rotation_x(turn * 40) @ R
        check_drawn(R)
        # the pointer reads the point of the view plane through the centre: R^T (u, v, 0)
        Dy, s = len(model.dataset.joint_names), size / 2
        for dx, dy in ((50, -30), (-90, 70)):
            ActionChains(driver).move_to_element_with_offset(ball, dx, dy).perform()
            p = np.array(json.loads(_value(driver, "coords")))
            assert np.allclose(p, R.T @ np.array([dx / s * w, -dy / s * w, 0.0]), atol=1.01 * w / s)
            assert abs(float(R[2] @ p)) < 1e-12  # on the plane facing the viewer
            mean, var = model.predict(model.manifold.from_poincare(torch.as_tensor(p)))
            assert np.abs(_joints(driver, Dy) - mean.numpy()).max() < 1e-9
            assert abs(float(_value(driver, "std")) - float(var.sqrt())) < 1e-9
        # the pointer on an embedded frame: its latent std
        pixels = _ball_pixels(P, R, size, w)
        # the frame drawn farthest from the others (frames a pixel apart would make the nearest one a tie)
        gaps = np.linalg.norm(pixels[:, None] - pixels[None], axis=-1) + np.eye(len(pixels)) * 1e9
        frame = int(np.argmax(gaps.min(1)))
        offset = np.round(pixels[frame] - s)  # from the canvas's centre
        ActionChains(driver).move_to_element_with_offset(ball, int(offset[0]), int(offset[1])).perform()
        assert gaps[frame].min() > 3, gaps[frame].min()  # the test's premise: the model spreads the frames
        nearest = frame
        shown = driver.find_element(By.ID, "embedded-near").text
        assert shown.startswith(f"new.csv frame {nearest + 1}: latent std "
                                + ", ".join(f"{v:.4f}" for v in emb.std[nearest].tolist())), shown
        # the slices draw the motion too, on their coordinate planes
        a, b = data["grid"]["panels"][0]["axes"]
        drawn = np.array(driver.execute_script("return window.gphdmExplorer.drawn('panel-0')")["embedded new.csv"])
        half, radius = int(driver.find_element(By.ID, "panel-0").get_attribute("width")) / 2, data["radius"]
        assert np.abs(drawn - np.stack([half + P[:, a] / radius * half, half - P[:, b] / radius * half], 1)).max() < 1e-6
        # play it: the decoded posterior mean at its latents, frame by frame; its convergence stated
        Select(driver.find_element(By.ID, "embedded")).select_by_value("new.csv")
        slider = driver.find_element(By.ID, "frame")
        for t in range(len(emb)):
            assert np.abs(_joints(driver, Dy) - emb.mean[t].numpy()).max() < 1e-9, t
            assert float(_value(driver, "std")) == pytest.approx(float(emb.var[t].sqrt()), abs=1e-12)
            slider.send_keys(Keys.ARROW_RIGHT)
        state = "converged in" if emb.info["converged"] else "NOT converged"
        assert driver.find_element(By.ID, "motion-info").text.startswith(f"embedding {state}")
        item = driver.find_element(By.CSS_SELECTOR, "#embedded-list li")
        assert state in item.text and (item.get_attribute("class") == "warning") != emb.info["converged"]
        for folder in _shots_dir(tmp_path):
            driver.save_screenshot(str(folder / "explorer-ball.png"))
        assert _errors(driver) == []
    finally:
        driver.quit()


# ---------------------------------------------------------------------------------------- animations
def test_generate_animate_writes_one_frame_per_point(tiny, tmp_path, capsys):
    from PIL import Image

    _, path = tiny
    gif = tmp_path / "m.gif"
    assert main(["generate", str(path), "--method", "geodesic", "--start", "La", "--goal", "St", "--steps", "6",
                 "--out", str(tmp_path / "m.csv"), "--animate", str(gif)]) == 0
    with Image.open(gif) as im:
        assert im.n_frames == 6 and im.size[0] > 300
        first = np.asarray(im.convert("RGB")).copy()
        im.seek(5)
        last = np.asarray(im.convert("RGB"))
    assert np.abs(first.astype(int) - last).sum() > 0  # the hand moves
    capsys.readouterr()
    assert main(["generate", str(path), "--method", "geodesic", "--start", "La", "--goal", "St",
                 "--out", str(tmp_path / "m.csv"), "--animate", str(tmp_path / "m.avi")]) == 2
    assert "--animate" in capsys.readouterr().err
    if shutil.which("ffmpeg") is None:
        assert main(["generate", str(path), "--method", "geodesic", "--start", "La", "--goal", "St",
                     "--out", str(tmp_path / "m.csv"), "--animate", str(tmp_path / "m.mp4")]) == 2
        assert "needs ffmpeg" in capsys.readouterr().err


def test_generate_all_pairs_command(tiny, tmp_path, capsys):
    _, path = tiny
    out = tmp_path / "lib"
    assert main(["generate", str(path), "--method", "geodesic", "--all-pairs", "--out", str(out), "--steps", "6"]) == 0
    printed = capsys.readouterr().out
    assert "wrote 12 motions" in printed and "worst pairs, highest mean variance:" in printed
    assert len(list(out.glob("*-*.csv"))) == 12 and (out / "summary.csv").exists()
    # again: every pair kept
    assert main(["generate", str(path), "--method", "geodesic", "--all-pairs", "--out", str(out), "--steps", "6"]) == 0
    assert "12 already in" in capsys.readouterr().err
    for argv, message in [(["--start", "La"], "leave out --start"), (["--method", "mean"], "aims at a goal")]:
        base = ["generate", str(path), "--method", "geodesic", "--all-pairs", "--out", str(tmp_path / "x")]
        if argv[0] == "--method":
            base[3] = "mean"
            argv = []
        assert main(base + argv) == 2
        assert message in capsys.readouterr().err
    assert main(["generate", str(path), "--method", "geodesic", "--all-pairs", "--out", str(tmp_path / "m.csv")]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert main(["generate", str(path), "--method", "geodesic", "--out", str(tmp_path / "m.csv")]) == 2
    assert "--start CLASS is needed" in capsys.readouterr().err


@pytest.mark.slow
def test_explorer_in_chromium_euclidean(tmp_path):
    """The flat latent plane (a GPDM): the page decodes as model.predict does there too."""
    model = gphdm.GPHDM(2, geometry="euclidean").fit(hand_grasps(per_grasp=1).subset(range(6)), iterations=5,
                                                      progress=False)
    page = tmp_path / "flat.html"
    page.write_text(render_page(explorer_data(model, pairs=[("La", "St")], methods=["geodesic"], grid=11)))
    driver = _browser()
    try:
        driver.get(page.as_uri())
        for dx, dy in ((50, 20), (-80, -60)):
            p, half = _hover(driver, 0, dx, dy)
            mean, var = model.predict(torch.as_tensor(p))
            assert np.abs(_joints(driver, len(model.dataset.joint_names)) - mean.numpy()).max() < 1e-9
            assert abs(float(_value(driver, "std")) - float(var.sqrt())) < 1e-9
        assert _errors(driver) == []
    finally:
        driver.quit()
