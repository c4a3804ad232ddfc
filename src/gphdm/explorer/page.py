"""The explorer as one self-contained HTML file: the page's script and style inlined, the data as one
JSON block; no server, no network."""

from __future__ import annotations

import json
from importlib import resources

_TEMPLATE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>gphdm explorer: {title}</title>
<style>
{css}
</style>
</head>
<body>
<h1>gphdm explorer</h1>
<div id="title"></div>
<div id="legend"></div>
<div id="layout">
  <div>
    <div id="panels"></div>
    <p class="note">Move the pointer over the latent space: the hand shows the pose the model decodes there
    (the GP posterior mean, computed exactly in the page) and its predictive standard deviation
    (<span id="std-method"></span>). Dashed: reversed motions. Shade: predictive std, white 0 to darkest
    <span id="shade-max"></span> (bilinear from a {grid} x {grid} grid).</p>
    <p class="note" id="help-ball">The ball: drag it to rotate it (an orthographic view; the solid circle is
    the outline of the Poincar&eacute; ball's boundary sphere, the light ones its coordinate planes' great
    circles). Under the pointer it reads the model at the point of the plane through the ball's centre that
    faces you (a hyperbolic model: inside the dashed circle, the region the slices show); that point is
    marked in the slices too. The slices are the coordinate planes through the origin: they carry the shade
    of the predictive std, which a grid gives on fixed planes only (with the std from the grid, the ball's
    readout leaves it to them).</p>
    <p class="note" id="help-embedded">Dotted, with a ring at each frame: recorded motions embedded in the model
    (<code>model.embed</code>), labelled by their file name; grey band: at each frame, the ball of geodesic radius
    equal to the largest of the frame's latent Laplace standard deviations (in its local chart), projected.
    Played, the hand shows the decoded posterior mean at the embedded latents (not the recorded frames);
    with the pointer near a frame, its latent std and log-likelihood are shown.</p>
  </div>
  <div id="side">
    <canvas id="hand" width="300" height="320"></canvas>
    <div id="pose-label"></div>
    <div>latent point (display coordinates): <span id="coords">-</span></div>
    <div>predictive std: <span id="std">-</span></div>
    <div id="embedded-readout">embedded frame near the pointer: <span id="embedded-near">-</span></div>
    <div class="controls">
      start <select id="start"></select> goal <select id="goal"></select> method <select id="method"></select>
      <button id="play">play</button><br>
      <div id="embedded-controls">embedded motion <select id="embedded"></select></div>
      <input id="frame" type="range" min="0" max="0" value="0" step="1" style="width: 260px">
      <span id="frame-label"></span>
      <div id="motion-info" class="note"></div>
      <ul id="failed" class="note"></ul>
      <ul id="embedded-list" class="note"></ul>
    </div>
    <table id="joints"></table>
  </div>
</div>
<script id="gphdm-data" type="application/json">{data}</script>
<script>
{js}
</script>
</body>
</html>
"""


def _asset(name: str) -> str:
    return resources.files("gphdm.explorer").joinpath(name).read_text(encoding="utf-8")


def render_page(data: dict) -> str:
    """The HTML text of the explorer for the data of :func:`gphdm.explorer.explorer_data`."""
    # the arrays travel as base64 (NaN included); any non-finite number elsewhere is an error
    text = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    return _TEMPLATE.format(title=data["model"], css=_asset("explorer.css"), js=_asset("explorer.js"),
                            data=text, grid=data["grid"]["size"])
