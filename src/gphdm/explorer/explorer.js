// gphdm explorer: the latent space of a trained model, the pose decoded under the pointer, and the
// generated motions played as an animated hand. Reads the JSON block #gphdm-data (gphdm.explorer).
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

  // ---- the page -----------------------------------------------------------------------------------
  const $ = (id) => document.getElementById(id);
  const panelCanvases = [], state = { hover: null, motion: null, frame: 0, timer: null };
  const MOTIONS = DATA.motions.map((m) => Object.assign({}, m, { meanArr: f64(m.mean), stdArr: f64(m.std) }));

  function toPixel(canvas, u, v) {
    const s = canvas.width / 2;
    return [s + (u / RADIUS) * s, s - (v / RADIUS) * s];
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

  function drawPanel(k) {
    const canvas = panelCanvases[k], ctx = canvas.getContext("2d"), size = canvas.width, [a, b] = PANELS[k].axes;
    ctx.clearRect(0, 0, size, size);
    ctx.drawImage(shade(k, size), 0, 0);
    if (hyperbolic) {
      ctx.beginPath(); ctx.arc(size / 2, size / 2, size / 2 / RADIUS, 0, 2 * Math.PI);
      ctx.strokeStyle = "#999"; ctx.lineWidth = 1; ctx.stroke();
    }
    const line = (pts, color, width) => {
      ctx.beginPath();
      pts.forEach((p, i) => { const [x, y] = toPixel(canvas, p[a], p[b]); i ? ctx.lineTo(x, y) : ctx.moveTo(x, y); });
      ctx.strokeStyle = color; ctx.lineWidth = width; ctx.stroke();
    };
    DATA.trajectories.forEach((t) => { ctx.setLineDash(t.reversed ? [4, 3] : []); line(t.points, DATA.classes[t.class], 1.2); });
    ctx.setLineDash([]);
    if (state.motion) {
      line(state.motion.points, "#111", 2.5);
      const p = state.motion.points[state.frame], [x, y] = toPixel(canvas, p[a], p[b]);
      ctx.beginPath(); ctx.arc(x, y, 5, 0, 2 * Math.PI); ctx.fillStyle = "#111"; ctx.fill();
    }
    if (state.hover) {
      const [x, y] = toPixel(canvas, state.hover[a], state.hover[b]);
      ctx.beginPath(); ctx.arc(x, y, 6, 0, 2 * Math.PI); ctx.strokeStyle = "#d00"; ctx.lineWidth = 2; ctx.stroke();
    }
  }
  const redraw = () => panelCanvases.forEach((_, k) => drawPanel(k));

  function showPose(angles, std, label) {
    drawHand($("hand"), angles);
    angles.forEach((v, j) => { const td = $("joint-" + j); td.textContent = v.toFixed(4); td.dataset.value = String(v); });
    $("std").textContent = Number.isFinite(std) ? std.toFixed(4) : "outside the grid";
    $("std").dataset.value = String(std);
    $("pose-label").textContent = label;
  }

  function onHover(k, ev) {
    const canvas = panelCanvases[k], rect = canvas.getBoundingClientRect(), half = rect.width / 2;
    const u = (ev.clientX - rect.left - half) / half * RADIUS, v = -(ev.clientY - rect.top - rect.height / 2) / half * RADIUS;
    if (hyperbolic && u * u + v * v >= RADIUS * RADIUS) return;
    const p = new Array(D).fill(0), [a, b] = PANELS[k].axes;
    p[a] = u; p[b] = v;
    state.hover = p;
    $("coords").textContent = p.map((c) => c.toFixed(4)).join(", ");
    $("coords").dataset.value = JSON.stringify(p);
    showPose(meanAt(p), CHOL ? exactStd(p) : gridStd(PANELS[k], u, v), "decoded at the pointer");
    redraw();
  }

  function showFrame(i) {
    const m = state.motion;
    if (!m) return;
    state.frame = i;
    $("frame").value = String(i);
    $("frame-label").textContent = `frame ${i + 1} / ${m.frames}`;
    showPose(Array.from(m.meanArr.subarray(i * Dy, (i + 1) * Dy)), m.stdArr[i],
      `${m.method}: ${m.start} \u2192 ${m.goal}`);
    redraw();
  }

  function selectMotion() {
    const key = [$("start").value, $("goal").value, $("method").value].join("|");
    state.motion = MOTIONS.find((m) => [m.start, m.goal, m.method].join("|") === key) || null;
    $("motion-info").textContent = state.motion ? (state.motion.info || "") : "no motion precomputed for this choice";
    $("frame").max = state.motion ? String(state.motion.frames - 1) : "0";
    if (state.motion) showFrame(0); else redraw();
  }

  function play() {
    if (state.timer) { clearInterval(state.timer); state.timer = null; $("play").textContent = "play"; return; }
    if (!state.motion) return;
    $("play").textContent = "pause";
    state.timer = setInterval(() => showFrame((state.frame + 1) % state.motion.frames), 80);
  }

  function build() {
    const panels = $("panels");
    PANELS.forEach((p, k) => {
      const box = document.createElement("figure"), canvas = document.createElement("canvas");
      canvas.width = canvas.height = PANELS.length === 1 ? 520 : 300;
      canvas.id = "panel-" + k;
      canvas.addEventListener("mousemove", (ev) => onHover(k, ev));
      const cap = document.createElement("figcaption");
      cap.textContent = PANELS.length === 1 ? (hyperbolic ? "Poincar\u00e9 disk" : "latent plane")
        : `slice x${p.axes[0]}-x${p.axes[1]} through the origin` + (hyperbolic ? " (Poincar\u00e9 ball)" : "");
      box.append(canvas, cap); panels.append(box); panelCanvases.push(canvas);
    });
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
    const fill = (id, values) => [...new Set(values)].forEach((v) => { const o = document.createElement("option"); o.value = o.textContent = v; $(id).append(o); });
    fill("start", MOTIONS.map((m) => m.start)); fill("goal", MOTIONS.map((m) => m.goal)); fill("method", MOTIONS.map((m) => m.method));
    ["start", "goal", "method"].forEach((id) => $(id).addEventListener("change", selectMotion));
    $("frame").addEventListener("input", () => showFrame(Number($("frame").value)));
    $("play").addEventListener("click", play);
    $("std-method").textContent = CHOL ? "computed exactly in the page (the Cholesky factor is inlined)"
      : `interpolated from a ${G} x ${G} grid per panel; largest error at the cells' centres ${DATA.grid.std_error.toExponential(2)}`;
    $("title").textContent = `${DATA.model}, D = ${D}, ${DATA.n_points} training points`;
    PANELS.forEach((_, k) => shade(k, panelCanvases[k].width));
    $("shade-max").textContent = Math.max(...PANELS.map((p) => p.smax)).toFixed(3);
    DATA.failed.forEach((f) => { const li = document.createElement("li"); li.textContent = `${f.method} ${f.start} \u2192 ${f.goal}: ${f.error}`; $("failed").append(li); });
    if (MOTIONS.length) selectMotion(); else { showPose(meanAt(new Array(D).fill(0)), CHOL ? exactStd(new Array(D).fill(0)) : gridStd(PANELS[0], 0, 0), "decoded at the origin"); redraw(); }
  }

  window.gphdmExplorer = { meanAt, exactStd: CHOL ? exactStd : null, gridStd: (k, u, v) => gridStd(PANELS[k], u, v),
    handPoints, showFrame, data: DATA };
  build();
})();
