// gphdm explorer: the latent space of a trained model (a 3-D one as a ball rotated by dragging), the pose
// decoded under the pointer, and the generated and embedded motions played as an animated hand. Reads the
// JSON block #gphdm-data (gphdm.explorer).
"use strict";
(function () {
  const DATA = JSON.parse(document.getElementById("gphdm-data").textContent);

  function f64(b64) {
    const bin = atob(b64), bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return new Float64Array(bytes.buffer);
  }

  // ---- the decoder: the GP posterior mean k(x*, X) alpha + mean(Y), exactly --------------------------
  const hyperbolic = DATA.geometry === "hyperbolic";
  const D = DATA.latent_dim, Dy = DATA.joint_names.length;
  const dec = DATA.decoder, A = dec.ambient;
  const X = f64(dec.latent), W = f64(dec.weights), YMEAN = f64(dec.y_mean);
  const N = X.length / A;
  const K = dec.kernel, R = f64(K.r), DR = f64(K.dr);
  const S2 = K.outputscale, L2 = K.lengthscale * K.lengthscale;

  function residual(rho) {  // cubic Hermite interpolation of the tabulated residual r(rho)
    const h = K.step, u = rho / h;
    let i = Math.floor(u);
    if (i >= K.n - 1) return R[K.n - 1] + DR[K.n - 1] * (rho - (K.n - 1) * h);
    const t = u - i, t2 = t * t, t3 = t2 * t;
    return (2 * t3 - 3 * t2 + 1) * R[i] + (t3 - 2 * t2 + t) * h * DR[i]
      + (-2 * t3 + 3 * t2) * R[i + 1] + (t3 - t2) * h * DR[i + 1];
  }

  function toAmbient(p) {  // display coordinates (Poincare ball, or R^D) -> the model's points
    if (!hyperbolic) return p.slice();
    let n2 = 0;
    for (const v of p) n2 += v * v;
    const s = 1 / (1 - n2);
    return [(1 + n2) * s].concat(p.map((v) => 2 * v * s));
  }

  function distance(x, n) {
    const o = n * A;
    if (hyperbolic) {
      let inner = x[0] * X[o];
      for (let a = 1; a < A; a++) inner -= x[a] * X[o + a];
      return Math.acosh(Math.max(inner, 1));
    }
    let s = 0;
    for (let a = 0; a < A; a++) { const d = x[a] - X[o + a]; s += d * d; }
    return Math.sqrt(s);
  }

  function meanAt(p) {  // decoded joint angles [Dy] at display coordinates p [D]
    const x = toAmbient(p), out = Array.from(YMEAN);
    for (let n = 0; n < N; n++) {
      const rho = distance(x, n), k = S2 * Math.exp(residual(rho) - rho * rho / (2 * L2));
      if (k === 0) continue;
      const o = n * Dy;
      for (let j = 0; j < Dy; j++) out[j] += k * W[o + j];
    }
    return out;
  }

  // ---- the predictive std: exact from the Cholesky factor, or bilinear from the grid -------------------
  const G = DATA.grid.size, RADIUS = DATA.radius;
  const PANELS = DATA.grid.panels.map((p) => ({ axes: p.axes, std: f64(p.std) }));
  const CHOL = dec.cholesky ? f64(dec.cholesky) : null;  // rows of the lower factor, packed

  function exactStd(p) {  // sqrt(k** - |L^-1 k*|^2), forward substitution
    const x = toAmbient(p), v = new Float64Array(N);
    let reduction = 0, o = 0;
    for (let i = 0; i < N; i++) {
      const rho = distance(x, i);
      let s = S2 * Math.exp(residual(rho) - rho * rho / (2 * L2));
      for (let j = 0; j < i; j++) s -= CHOL[o + j] * v[j];
      v[i] = s / CHOL[o + i];
      reduction += v[i] * v[i];
      o += i + 1;
    }
    return Math.sqrt(Math.max(S2 - reduction, 0));
  }

  function gridStd(panel, u, v) {
    const fx = (u + RADIUS) / (2 * RADIUS) * (G - 1), fy = (v + RADIUS) / (2 * RADIUS) * (G - 1);
    const i = Math.min(Math.max(Math.floor(fx), 0), G - 2), j = Math.min(Math.max(Math.floor(fy), 0), G - 2);
    const tx = fx - i, ty = fy - j, s = panel.std;
    const a = s[j * G + i], b = s[j * G + i + 1], c = s[(j + 1) * G + i], d = s[(j + 1) * G + i + 1];
    return (1 - ty) * ((1 - tx) * a + tx * b) + ty * ((1 - tx) * c + tx * d);
  }

  // ---- the hand: the description shared with the Python drawing (gphdm.plotting.hand) ---------------
  const HAND = DATA.hand, ROLES = DATA.joint_roles;
  const add = (a, b) => a.map((v, i) => v + b[i]), scale = (a, s) => a.map((v) => v * s);
  const dot = (a, b) => a.reduce((s, v, i) => s + v * b[i], 0);
  const norm = (a) => Math.sqrt(dot(a, a));
  const bend = (f, b, phi) => add(scale(f, Math.cos(phi)), scale(b, Math.sin(phi)));
  const matvec = (M, v) => M.map((row) => dot(row, v));
  const matmul = (P, Q) => P.map((row) => Q[0].map((_, j) => row.reduce((s, v, k) => s + v * Q[k][j], 0)));

  function chain(base, f, b, lengths, phis) {
    const pts = [base];
    let phi = 0;
    lengths.forEach((L, s) => { phi += phis[s]; pts.push(add(pts[pts.length - 1], scale(bend(f, b, phi), L))); });
    return pts;
  }

  function handPoints(angles) {  // the same construction as gphdm.plotting.hand.hand_points
    const q = new Map();
    ROLES.forEach((role, i) => { if (role) q.set(role.join(":"), angles[i]); });
    const g = (f, j, ax) => q.get([f, j, ax].join(":")) || 0;
    const n = [0, 0, 1], out = {}, mcp = {};
    for (const [finger, spec] of Object.entries(HAND.fingers)) {
      const k = spec.number;
      let p = [spec.mcp[0], spec.mcp[1], 0];
      const arch = spec.arch_base ? g(k, 0, "y") : 0;
      if (spec.arch_base) {
        const base = [spec.arch_base[0], spec.arch_base[1], 0], v = add(p, scale(base, -1)), L = norm(v);
        p = add(base, scale(bend(scale(v, 1 / L), n, arch), L));
      }
      mcp[finger] = p;
      const a = spec.splay + g(k, 1, "x");
      out[finger] = chain(p, [Math.sin(a), Math.cos(a), 0], n, spec.lengths, [arch + g(k, 1, "y"), g(k, 2, "y"), g(k, 3, "y")]);
    }
    const th = HAND.thumb, rest = th.rest, tilt = th.tilt, t = th.number;
    const f0 = [Math.sin(rest), Math.cos(rest), 0], bIn = [-Math.cos(rest), Math.sin(rest), 0];
    let b0 = add(scale(bIn, Math.cos(tilt)), scale(n, Math.sin(tilt)));
    b0 = add(b0, scale(f0, -dot(f0, b0)));
    b0 = scale(b0, 1 / norm(b0));
    const o = g(t, 1, "z");
    const rot = [[Math.cos(o), 0, -Math.sin(o)], [0, 1, 0], [Math.sin(o), 0, Math.cos(o)]];
    out.thumb = chain(th.cmc.slice(), matvec(rot, f0), matvec(rot, b0), th.lengths, [g(t, 1, "y"), g(t, 2, "y"), g(t, 3, "y")]);
    const [[ux, uy], [rx, ry]] = HAND.wrist_corners, off = HAND.palm_offsets;
    out.palm = [[ux, uy, 0], add(mcp.little, [off.little[0], off.little[1], 0]), mcp.little, mcp.ring, mcp.middle,
      mcp.index, add(mcp.index, [off.index[0], off.index[1], 0]), [rx, ry, 0]];
    const wf = q.get("wrist:y") || 0, wd = q.get("wrist:x") || 0;
    const flex = [[1, 0, 0], [0, Math.cos(wf), -Math.sin(wf)], [0, Math.sin(wf), Math.cos(wf)]];
    const dev = [[Math.cos(wd), Math.sin(wd), 0], [-Math.sin(wd), Math.cos(wd), 0], [0, 0, 1]];
    const Rw = matmul(dev, flex);
    for (const key of Object.keys(out)) out[key] = out[key].map((p) => matvec(Rw, p));
    out.forearm = [[0, -HAND.forearm, 0], [0, 0, 0]];
    return out;
  }

  function camera(view) {  // gphdm.plotting.hand.camera
    const el = Math.max(Math.min(view[1], 80), -80) * Math.PI / 180, az = view[0] * Math.PI / 180;
    const c = [Math.sin(az) * Math.cos(el), Math.sin(el), Math.cos(az) * Math.cos(el)];
    let up = add([0, 1, 0], scale(c, -Math.sin(el)));
    up = scale(up, 1 / norm(up));
    const right = [up[1] * c[2] - up[2] * c[1], up[2] * c[0] - up[0] * c[2], up[0] * c[1] - up[1] * c[0]];
    return { right, up, c };
  }
  const CAM = camera(DATA.view);
  const FINGERS = ["thumb", "index", "middle", "ring", "little"];

  function drawHand(canvas, angles) {
    const ctx = canvas.getContext("2d"), w = canvas.width, h = canvas.height;
    ctx.clearRect(0, 0, w, h);
    const pts = handPoints(angles);
    const unit = Math.min(w / 2.5, h / 2.8), cx = w / 2, cy = h * 0.8;
    const proj = (p) => [cx + unit * dot(p, CAM.right), cy - unit * dot(p, CAM.up)];
    const depth = (ps) => ps.reduce((s, p) => s + dot(p, CAM.c), 0) / ps.length;
    const col = HAND.colors, lw = 0.085 * unit;
    const items = [[depth(pts.forearm) - 1, "forearm", pts.forearm], [depth(pts.palm), "palm", pts.palm]];
    FINGERS.forEach((f) => {
      const ch = pts[f], sc = f === "thumb" ? 1.15 : (f === "little" ? 0.85 : 1);
      for (let s = 0; s < ch.length - 1; s++) items.push([depth([ch[s], ch[s + 1]]) + 1e-3 * s, "seg", [ch[s], ch[s + 1], sc * (1 - 0.08 * s)]]);
    });
    items.sort((a, b) => a[0] - b[0]);
    ctx.lineCap = "round"; ctx.lineJoin = "round";
    for (const [, kind, d] of items) {
      if (kind === "palm") {
        ctx.beginPath();
        d.map(proj).forEach(([x, y], i) => (i ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
        ctx.closePath(); ctx.fillStyle = col.palm; ctx.fill(); ctx.strokeStyle = col.edge; ctx.lineWidth = 1; ctx.stroke();
      } else {
        const [a, b] = kind === "forearm" ? d : [d[0], d[1]], width = kind === "forearm" ? 2.6 * lw : lw * d[2];
        const [x0, y0] = proj(a), [x1, y1] = proj(b);
        ctx.lineCap = kind === "forearm" ? "butt" : "round";
        for (const [c, wd] of [[col.edge, width + 1.6], [kind === "forearm" ? col.palm : col.skin, width]]) {
          ctx.beginPath(); ctx.moveTo(x0, y0); ctx.lineTo(x1, y1); ctx.strokeStyle = c; ctx.lineWidth = wd; ctx.stroke();
        }
      }
    }
  }

  // ---- the views: the planes (the 2-D disk or plane; a 3-D model's slices) and a 3-D model's ball --------
  const $ = (id) => document.getElementById(id);
  const views = [], state = { hover: null, motion: null, frame: 0, timer: null, drag: null, drawn: {} };
  const withArrays = (m, kind) => Object.assign({ kind }, m, { meanArr: f64(m.mean), stdArr: f64(m.std) });
  const MOTIONS = DATA.motions.map((m) => withArrays(m, "generated"));
  const EMBEDDED = DATA.embedded.map((m) => Object.assign(withArrays(m, "embedded"), { loglikArr: f64(m.loglik) }));
  const BALL = DATA.ball;  // the rotatable view's projection (gphdm.explorer.data.ball_view), 3-D models only
  let ROTATION = BALL ? BALL.rotation.map((row) => row.slice()) : null;
  const rotationX = (a) => [[1, 0, 0], [0, Math.cos(a), -Math.sin(a)], [0, Math.sin(a), Math.cos(a)]];
  const rotationY = (a) => [[Math.cos(a), 0, Math.sin(a)], [0, 1, 0], [-Math.sin(a), 0, Math.cos(a)]];
  const transpose = (M) => M[0].map((_, j) => M.map((row) => row[j]));

  // each view: its canvas, its panel (the std grid; null for the ball), pixels per display unit, and
  // project(p): the canvas pixel [x, y] of display coordinates p
  function planeView(canvas, k) {
    const [a, b] = PANELS[k].axes, s = canvas.width / 2;
    return { canvas, panel: k, scale: s / RADIUS, project: (p) => [s + (p[a] / RADIUS) * s, s - (p[b] / RADIUS) * s] };
  }

  function ballView(canvas) {  // orthographic: the view coordinates q = R p, q2 (toward the viewer) dropped
    const s = canvas.width / 2, w = BALL.half_width;
    return { canvas, panel: null, scale: s / w,
      project: (p) => { const q = matvec(ROTATION, p); return [s + (q[0] / w) * s, s - (q[1] / w) * s]; } };
  }

  function pointer(canvas, ev) {  // the pointer's offset from the canvas's centre, in canvas pixels (y up)
    const rect = canvas.getBoundingClientRect(), k = canvas.width / canvas.clientWidth, half = canvas.width / 2;
    return [(ev.clientX - rect.left - canvas.clientLeft) * k - half, half - (ev.clientY - rect.top - canvas.clientTop) * k];
  }

  const shades = [];
  function shade(k, size) {  // the std as a shade (darker: more uncertain), per pixel from the grid, once
    if (shades[k]) return shades[k];
    const c = document.createElement("canvas");
    c.width = c.height = size;
    const g = c.getContext("2d"), img = g.createImageData(size, size), s = PANELS[k].std;
    let smax = 0;
    for (const v of s) if (v > smax) smax = v;
    for (let py = 0; py < size; py++) for (let px = 0; px < size; px++) {
      const u = ((px + 0.5) / size * 2 - 1) * RADIUS, v = (1 - (py + 0.5) / size * 2) * RADIUS;
      if (hyperbolic && u * u + v * v >= RADIUS * RADIUS) continue;
      const val = gridStd(PANELS[k], u, v);
      if (!(val >= 0)) continue;
      const t = smax > 0 ? val / smax : 0, o = (py * size + px) * 4;
      img.data[o] = 255 - 70 * t; img.data[o + 1] = 255 - 60 * t; img.data[o + 2] = 255 - 30 * t; img.data[o + 3] = 255;
    }
    g.putImageData(img, 0, 0);
    PANELS[k].smax = smax;
    return (shades[k] = c);
  }

  function ring(ctx, view, radius, color, dash) {  // a circle about the origin, radius in display units
    const c = view.canvas.width / 2;
    ctx.setLineDash(dash); ctx.beginPath(); ctx.arc(c, c, radius * view.scale, 0, 2 * Math.PI);
    ctx.strokeStyle = color; ctx.lineWidth = 1; ctx.stroke(); ctx.setLineDash([]);
  }

  function drawBallFrame(ctx, view) {  // the boundary sphere, the coordinate planes' great circles, the axes
    const r = hyperbolic ? 1 : RADIUS, origin = view.project([0, 0, 0]);
    if (hyperbolic) { ring(ctx, view, 1, "#666", []); ring(ctx, view, RADIUS, "#bbb", [3, 3]); }
    ctx.strokeStyle = "#ddd"; ctx.lineWidth = 1;
    for (const [a, b] of [[0, 1], [0, 2], [1, 2]]) {
      ctx.beginPath();
      for (let i = 0; i <= 96; i++) {
        const t = (i / 96) * 2 * Math.PI, p = [0, 0, 0];
        p[a] = r * Math.cos(t); p[b] = r * Math.sin(t);
        const [x, y] = view.project(p);
        i ? ctx.lineTo(x, y) : ctx.moveTo(x, y);
      }
      ctx.stroke();
    }
    ctx.fillStyle = "#888"; ctx.font = "11px system-ui, sans-serif";
    for (let a = 0; a < 3; a++) {
      const p = [0, 0, 0];
      p[a] = 0.25 * r;
      const [x, y] = view.project(p);
      ctx.beginPath(); ctx.moveTo(origin[0], origin[1]); ctx.lineTo(x, y); ctx.strokeStyle = "#888"; ctx.stroke();
      ctx.fillText("x" + a, x + 3, y - 3);
    }
  }

  function drawView(view) {  // what each view draws, its pixels kept in state.drawn[canvas id][item]
    const { canvas, project } = view, ctx = canvas.getContext("2d"), size = canvas.width;
    const drawn = (state.drawn[canvas.id] = {});
    ctx.clearRect(0, 0, size, size);
    if (view.panel === null) drawBallFrame(ctx, view);
    else {
      ctx.drawImage(shade(view.panel, size), 0, 0);
      if (hyperbolic) ring(ctx, view, 1, "#999", []);
    }
    const line = (item, pts, color, width, dash) => {
      const px = pts.map(project);
      ctx.setLineDash(dash); ctx.beginPath();
      px.forEach(([x, y], i) => (i ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
      ctx.strokeStyle = color; ctx.lineWidth = width; ctx.stroke(); ctx.setLineDash([]);
      return (drawn[item] = px);
    };
    DATA.trajectories.forEach((t, i) => line("trajectory " + i, t.points, DATA.classes[t.class], 1.2, t.reversed ? [4, 3] : []));
    EMBEDDED.forEach((m) => {
      // the std band: the projected balls' discs (a ball's orthographic projection is a disc of its radius),
      // filled as one path (non-zero winding: their union, one shade)
      const band = m.band.centres.map((c, t) => project(c).concat([m.band.radii[t] * view.scale]));
      ctx.beginPath();
      band.forEach(([x, y, r]) => { ctx.moveTo(x + r, y); ctx.arc(x, y, r, 0, 2 * Math.PI); });
      ctx.fillStyle = "rgba(60, 60, 60, 0.14)"; ctx.fill();
      drawn["band " + m.label] = band;
      const px = line("embedded " + m.label, m.points, "#000", state.motion === m ? 2.4 : 1.4, [2, 3]);
      ctx.strokeStyle = "#000"; ctx.lineWidth = 1;
      px.forEach(([x, y]) => { ctx.beginPath(); ctx.arc(x, y, 2.2, 0, 2 * Math.PI); ctx.stroke(); });
      const [x, y] = px[px.length - 1];
      ctx.fillStyle = "#000"; ctx.font = "11px system-ui, sans-serif"; ctx.fillText(m.label, x + 6, y - 6);
    });
    if (state.motion) {
      if (state.motion.kind === "generated") line("motion", state.motion.points, "#111", 2.5, []);
      const [x, y] = project(state.motion.points[state.frame]);
      ctx.beginPath(); ctx.arc(x, y, 5, 0, 2 * Math.PI); ctx.fillStyle = "#111"; ctx.fill();
    }
    if (state.hover) {
      const [x, y] = project(state.hover);
      ctx.beginPath(); ctx.arc(x, y, 6, 0, 2 * Math.PI); ctx.strokeStyle = "#d00"; ctx.lineWidth = 2; ctx.stroke();
    }
  }
  const redraw = () => views.forEach(drawView);

  // ---- the readouts -------------------------------------------------------------------------------
  const fixed = (values, digits) => values.map((v) => v.toFixed(digits)).join(", ");

  function showPose(angles, std, label, stdNote) {
    drawHand($("hand"), angles);
    angles.forEach((v, j) => { const td = $("joint-" + j); td.textContent = v.toFixed(4); td.dataset.value = String(v); });
    $("std").textContent = Number.isFinite(std) ? std.toFixed(4) : stdNote;
    $("std").dataset.value = String(std);
    $("pose-label").textContent = label;
  }

  function showNearestEmbeddedFrame(view, ev) {  // the embedded frame drawn within 8 pixels of the pointer
    const [dx, dy] = pointer(view.canvas, ev), half = view.canvas.width / 2, x = half + dx, y = half - dy;
    let best = null, bestD2 = 64;
    EMBEDDED.forEach((m) => state.drawn[view.canvas.id]["embedded " + m.label].forEach(([px, py], t) => {
      const d2 = (px - x) * (px - x) + (py - y) * (py - y);
      if (d2 < bestD2) { bestD2 = d2; best = [m, t]; }
    }));
    const [m, t] = best || [];
    $("embedded-near").textContent = best ? `${m.label} frame ${t + 1}: latent std ${fixed(m.latent_std[t], 4)}`
      + ` (Laplace, local chart), log-likelihood ${m.loglikArr[t].toFixed(2)}` : "-";
  }

  function hoverAt(view, ev, p, std, stdNote) {
    state.hover = p;
    $("coords").textContent = fixed(p, 4);
    $("coords").dataset.value = JSON.stringify(p);
    showPose(meanAt(p), std, "decoded at the pointer", stdNote);
    redraw();
    showNearestEmbeddedFrame(view, ev);
  }

  function onPlaneHover(view, ev) {  // the point of the panel's plane under the pointer
    const [dx, dy] = pointer(view.canvas, ev), u = dx / view.scale, v = dy / view.scale;
    if (hyperbolic && u * u + v * v >= RADIUS * RADIUS) return;
    const p = new Array(D).fill(0), [a, b] = PANELS[view.panel].axes;
    p[a] = u; p[b] = v;
    hoverAt(view, ev, p, CHOL ? exactStd(p) : gridStd(PANELS[view.panel], u, v), "outside the grid");
  }

  function onBallHover(view, ev) {  // the point under the pointer on the plane through the centre facing the viewer
    const [dx, dy] = pointer(view.canvas, ev), p = matvec(transpose(ROTATION), [dx / view.scale, dy / view.scale, 0]);
    if (hyperbolic && dot(p, p) >= RADIUS * RADIUS) return;
    hoverAt(view, ev, p, CHOL ? exactStd(p) : NaN, "from the grid: hover a slice");
  }

  function onBallDrag(view, ev) {  // R <- Rx(t dy) Ry(t dx) R (gphdm.explorer.data.ball_view)
    const t = BALL.turn / view.canvas.clientWidth, dx = ev.clientX - state.drag[0], dy = ev.clientY - state.drag[1];
    state.drag = [ev.clientX, ev.clientY];
    ROTATION = matmul(matmul(rotationX(t * dy), rotationY(t * dx)), ROTATION);
    redraw();
  }

  // ---- the motions --------------------------------------------------------------------------------
  function showFrame(i) {
    const m = state.motion;
    if (!m) return;
    state.frame = i;
    $("frame").value = String(i);
    $("frame-label").textContent = `frame ${i + 1} / ${m.frames}` + (m.kind === "embedded"
      ? `; latent std ${fixed(m.latent_std[i], 4)} (Laplace, local chart), log-likelihood ${m.loglikArr[i].toFixed(2)}` : "");
    showPose(Array.from(m.meanArr.subarray(i * Dy, (i + 1) * Dy)), m.stdArr[i],
      m.kind === "embedded" ? `${m.label} (embedded): the decoded posterior mean at its latents`
        : `${m.method}: ${m.start} \u2192 ${m.goal}`);
    redraw();
  }

  function useMotion(m, none) {
    state.motion = m;
    $("motion-info").textContent = m ? (m.kind === "embedded" ? `embedding ${m.info}` : (m.info || "")) : none;
    $("frame").max = m ? String(m.frames - 1) : "0";
    if (m) showFrame(0); else redraw();
  }

  function selectMotion() {
    const key = [$("start").value, $("goal").value, $("method").value].join("|");
    $("embedded").value = "";
    useMotion(MOTIONS.find((m) => [m.start, m.goal, m.method].join("|") === key) || null, "no motion precomputed for this choice");
  }

  function selectEmbedded() {
    if ($("embedded").value === "") { selectMotion(); return; }
    useMotion(EMBEDDED.find((m) => m.label === $("embedded").value), "");
  }

  function play() {
    if (state.timer) { clearInterval(state.timer); state.timer = null; $("play").textContent = "play"; return; }
    if (!state.motion) return;
    $("play").textContent = "pause";
    state.timer = setInterval(() => showFrame((state.frame + 1) % state.motion.frames), 80);
  }

  // ---- building the page --------------------------------------------------------------------------
  function figure(parent, id, size, caption) {
    const box = document.createElement("figure"), canvas = document.createElement("canvas");
    const cap = document.createElement("figcaption");
    canvas.width = canvas.height = size;
    canvas.id = id;
    cap.textContent = caption;
    box.append(canvas, cap); parent.append(box);
    return { canvas, cap };
  }

  function buildViews() {
    const panels = $("panels");
    if (BALL) {
      const { canvas, cap } = figure(panels, "ball", 480, (hyperbolic ? "Poincar\u00e9 ball" : "R^3") + ": drag to rotate ");
      canvas.className = "ball";
      const view = ballView(canvas), reset = document.createElement("button");
      reset.id = "reset-view"; reset.textContent = "reset view";
      reset.addEventListener("click", () => { ROTATION = BALL.rotation.map((row) => row.slice()); redraw(); });
      cap.append(reset);
      canvas.addEventListener("pointerdown", (ev) => {
        state.drag = [ev.clientX, ev.clientY];
        canvas.setPointerCapture(ev.pointerId);
      });
      canvas.addEventListener("pointermove", (ev) => (state.drag ? onBallDrag(view, ev) : onBallHover(view, ev)));
      const release = () => { state.drag = null; };
      canvas.addEventListener("pointerup", release); canvas.addEventListener("pointercancel", release);
      views.push(view);
    }
    const slices = document.createElement("div");
    slices.id = "slices"; panels.append(slices);
    PANELS.forEach((p, k) => {
      const { canvas } = figure(slices, "panel-" + k, PANELS.length === 1 ? 520 : 200, PANELS.length === 1
        ? (hyperbolic ? "Poincar\u00e9 disk" : "latent plane")
        : `slice x${p.axes[0]}-x${p.axes[1]} through the origin` + (hyperbolic ? " (Poincar\u00e9 ball)" : ""));
      const view = planeView(canvas, k);
      canvas.addEventListener("mousemove", (ev) => onPlaneHover(view, ev));
      views.push(view);
    });
  }

  function build() {
    buildViews();
    const legend = $("legend");
    Object.entries(DATA.classes).forEach(([name, color]) => {
      const s = document.createElement("span");
      s.innerHTML = `<i style="background:${color}"></i>`; s.append(name); legend.append(s);
    });
    const table = $("joints");
    DATA.joint_names.forEach((name, j) => {
      const tr = document.createElement("tr"), th = document.createElement("th"), td = document.createElement("td");
      th.textContent = name.replace(/_joint$/, ""); td.id = "joint-" + j; tr.append(th, td); table.append(tr);
    });
    const option = (id, value, text) => {
      const o = document.createElement("option");
      o.value = value; o.textContent = text; $(id).append(o);
    };
    const fill = (id, values) => [...new Set(values)].forEach((v) => option(id, v, v));
    fill("start", MOTIONS.map((m) => m.start)); fill("goal", MOTIONS.map((m) => m.goal)); fill("method", MOTIONS.map((m) => m.method));
    ["start", "goal", "method"].forEach((id) => $(id).addEventListener("change", selectMotion));
    option("embedded", "", "-");
    fill("embedded", EMBEDDED.map((m) => m.label));
    $("embedded").addEventListener("change", selectEmbedded);
    EMBEDDED.forEach((m) => {
      const li = document.createElement("li");
      li.textContent = `${m.label}: ${m.frames} frames, embedding ${m.info}`;
      if (!m.converged) li.className = "warning";
      $("embedded-list").append(li);
    });
    for (const id of ["embedded-controls", "embedded-readout", "help-embedded"]) $(id).hidden = !EMBEDDED.length;
    $("help-ball").hidden = !BALL;
    $("frame").addEventListener("input", () => showFrame(Number($("frame").value)));
    $("play").addEventListener("click", play);
    $("std-method").textContent = CHOL ? "computed exactly in the page (the Cholesky factor is inlined)"
      : `interpolated from a ${G} x ${G} grid per panel; largest error at the cells' centres ${DATA.grid.std_error.toExponential(2)}`;
    $("title").textContent = `${DATA.model}, D = ${D}, ${DATA.n_points} training points`;
    PANELS.forEach((_, k) => shade(k, $("panel-" + k).width));
    $("shade-max").textContent = Math.max(...PANELS.map((p) => p.smax)).toFixed(3);
    DATA.failed.forEach((f) => { const li = document.createElement("li"); li.textContent = `${f.method} ${f.start} \u2192 ${f.goal}: ${f.error}`; $("failed").append(li); });
    if (MOTIONS.length) selectMotion();
    else if (EMBEDDED.length) { $("embedded").value = EMBEDDED[0].label; selectEmbedded(); }
    else {
      const origin = new Array(D).fill(0);
      showPose(meanAt(origin), CHOL ? exactStd(origin) : gridStd(PANELS[0], 0, 0), "decoded at the origin", "outside the grid");
      redraw();
    }
  }

  window.gphdmExplorer = { meanAt, exactStd: CHOL ? exactStd : null, gridStd: (k, u, v) => gridStd(PANELS[k], u, v),
    handPoints, showFrame, data: DATA, rotation: () => ROTATION && ROTATION.map((row) => row.slice()),
    drawn: (id) => state.drawn[id] };
  build();
})();
