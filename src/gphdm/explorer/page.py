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
  </div>
  <div id="side">
    <canvas id="hand" width="300" height="320"></canvas>
    <div id="pose-label"></div>
    <div>latent point (display coordinates): <span id="coords">-</span></div>
    <div>predictive std: <span id="std">-</span></div>
    <div class="controls">
      start <select id="start"></select> goal <select id="goal"></select> method <select id="method"></select>
      <button id="play">play</button><br>
      <input id="frame" type="range" min="0" max="0" value="0" step="1" style="width: 260px">
      <span id="frame-label"></span>
      <div id="motion-info" class="note"></div>
      <ul id="failed" class="note"></ul>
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
