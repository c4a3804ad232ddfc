"""``gphdm explore``: the page's data against the model, its command line, and the page itself in a real
browser (headless Chromium through Selenium; slow)."""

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
from gphdm.explorer import explorer_data, render_page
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


# ---------------------------------------------------------------------------------------- the browser
def _browser():
    missing = [n for n, p in (("chromium", CHROMIUM), ("chromedriver", CHROMEDRIVER)) if p is None]
    try:
        from selenium import webdriver
    except ImportError:
        missing.append("selenium")
    if missing:
        if os.environ.get("CI"):
            pytest.fail(f"CI must install {', '.join(missing)} (.ci/run)")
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
        driver.get(page.as_uri())
        assert _errors(driver) == []
        data = driver.execute_script("return window.gphdmExplorer.data")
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
        driver.get(page.as_uri())
        assert _errors(driver) == []
        data = driver.execute_script("return window.gphdmExplorer.data")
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
