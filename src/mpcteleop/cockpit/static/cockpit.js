// mpcteleop cockpit: draws the frames the server sends and tells the link (link.js, a
// worker that owns the WebSocket) what the hand does. The server validates everything.
"use strict";
(() => {
  const $ = (id) => document.getElementById(id);
  const view = $("view"), pad = $("pad"), chart = $("chart"), rot = $("rot");
  const st = {
    role: null, world: null, frame: null, heavy: { sonar: [], points: [], segments: [], predicted: [] },
    cursor: [0, 0, 0], clutch: false, keys: new Set(), dragging: false,
    strip: [], errors: 0, lastError: "", feltArrowPx: 0, sent: 0, driven: true,
    latch: localStorage.getItem("mpcteleop.latch") === "1",
  };
  window.cockpit = st; // for tests and the curious: the page's state
  // Measured here, as the page gets each frame: an input's send (by the link) to the first
  // frame whose ack covers it [ms]; and the link's own view of it (before the page's queue).
  const stats = { sent: 0, frames: 0, draws: 0, latency_ms: [], link_ms: [], t0: performance.now(), sent0: 0 };
  stats.reset = () => {
    stats.sent0 = st.sent; stats.sent = stats.frames = stats.draws = 0;
    stats.latency_ms = []; stats.link_ms = []; stats.t0 = performance.now();
  };
  window.cockpitStats = stats;

  // The WebSocket and the handle live in a worker (link.js): input keeps 50 Hz however
  // slowly this thread draws.
  const link = new Worker("/static/link.js");
  const tell = (m) => link.postMessage(m);
  st.ws = { send: (text) => tell({ kind: "raw", text }) }; // raw texts, for tests
  link.onmessage = (ev) => {
    const d = ev.data;
    if (d.kind === "handle") { st.cursor = d.cursor; st.clutch = d.clutch; rot.value = d.cursor[2]; setSent(d.sent); }
    else if (d.kind === "count") setSent(d.sent);
    else if (d.kind === "closed") banner("disconnected from the cockpit server");
    else if (d.kind === "server") onServer(d.m);
  };
  function setSent(n) { st.sent = n; stats.sent = n - stats.sent0; }
  function onServer(m) {
    if (m.type === "frame") onFrame(m);
    else if (m.type === "world") onWorld(m);
    else if (m.type === "hello") onHello(m);
    else if (m.type === "role") onRole(m);
    else if (m.type === "error") { st.errors++; st.lastError = m.error; say(`refused: ${m.error}`); }
    else if (m.type === "recorded") say(`recorded ${m.path}  replay: ${m.replay}`);
  }

  function say(text) { $("msg").textContent = text; }
  function banner(value) {
    const b = $("banner");
    if (b.hidden !== !value) b.hidden = !value;
    if (b.textContent !== (value || "")) b.textContent = value || "";
  }

  function onHello(m) {
    st.gains = m.gains;
    fill($("world"), m.worlds); fill($("assist"), m.assists);
    onRole({ role: m.role, driven: true });
  }
  // A viewer may take control while no page drives; it starts from the handle's rest.
  function onRole(m) {
    st.role = m.role; st.driven = m.driven;
    $("role").textContent = m.role === "driver" ? "(driving)" : m.driven ? "(read-only viewer)" : "(viewer: no one drives)";
    for (const el of document.querySelectorAll(".controls > *")) el.disabled = m.role !== "driver";
    $("take").hidden = m.role === "driver"; $("take").disabled = m.role === "driver" || m.driven;
  }
  function fill(sel, names) {
    sel.innerHTML = "";
    for (const n of names) { const o = document.createElement("option"); o.value = o.textContent = n; sel.append(o); }
  }
  function onWorld(m) {
    st.world = m; st.strip = []; st.heavy = { sonar: [], points: [], segments: [], predicted: [] };
    $("world").value = m.world; $("assist").value = m.assist;
    rot.min = -m.workspace[2]; rot.max = m.workspace[2];
  }
  function onFrame(f) {
    const now = performance.timeOrigin + performance.now();
    stats.frames++;
    for (const t of f._covered) { stats.latency_ms.push(now - t); stats.link_ms.push(f._received - t); }
    if (stats.latency_ms.length > 20000) { stats.latency_ms.splice(0, 10000); stats.link_ms.splice(0, 10000); }
    for (const k of ["sonar", "points", "segments", "predicted"]) if (f[k]) st.heavy[k] = f[k];
    st.frame = f;
    const fm = Math.hypot(f.f_m[0], f.f_m[1]), fc = Math.hypot(f.f_c[0], f.f_c[1]);
    const dot = f.f_m[0] * f.f_c[0] + f.f_m[1] * f.f_c[1] + f.f_m[2] * f.f_c[2];
    const den = Math.hypot(...f.f_m) * Math.hypot(...f.f_c);
    st.strip.push([f.t, fm, fc, den > 0 ? dot / den : null]);
    while (st.strip.length && st.strip[0][0] < f.t - 10) st.strip.shift();
    st.fresh = true; // the panel and the canvases follow on the next animation frame
  }
  // Text only changes where it differs: the DOM is touched once an animation frame at most.
  function text(id, value, cls) {
    const el = $(id);
    if (el.textContent !== value) el.textContent = value;
    if (cls !== undefined && el.className !== cls) el.className = cls;
  }
  function showPanel(f) {
    const fm = Math.hypot(f.f_m[0], f.f_m[1]), fc = Math.hypot(f.f_c[0], f.f_c[1]);
    text("t", `${f.t.toFixed(1)} s${f.paused ? " (paused)" : ""}${f.recording !== null ? ` REC ${f.recording.toFixed(1)} s` : ""}`);
    text("status", f.hold !== "none" ? `${f.status} (held: ${f.hold})` : f.status);
    text("solve", `${f.solve_ms.toFixed(1)} ms`);
    text("rtf", f.rtf === null ? "-" : f.rtf.toFixed(2), f.rtf !== null && f.rtf < 0.95 ? "bad" : "");
    const limiting = f.monitor < 1;
    text("monitor", limiting ? `monitor limiting (${Math.round(100 * f.monitor)} % of the speed)` : "clear", limiting ? "bad" : "");
    text("contacts", `${f.contacts}${f.contact ? " (touching)" : ""}`);
    text("forces", `${fm.toFixed(2)} / ${fc.toFixed(2)} N`);
    text("input", f.stale ? "stale: robot held" : f.clutch ? "clutch" : "live");
    text("pause", f.paused ? "Resume" : "Pause");
    text("record", f.recording !== null ? "Stop & save" : "Record", f.recording !== null ? "on" : "");
    banner(f.stale && st.role === "driver" ? "input stale: hand force zeroed, robot held"
      : f.rtf !== null && f.rtf < 0.95 ? `behind real time: ${f.rtf.toFixed(2)}x` : "");
  }
  // ---------------------------------------------------------------- input
  // The page tells the link what the hand does; the link moves the cursor (link.js).
  function ws3() { return st.world ? st.world.workspace : [0.1, 0.1, 1.0]; }
  function send(obj) { tell({ kind: "send", obj }); }
  function setLatch(on) {
    st.latch = on; $("latch").checked = on; tell({ kind: "latch", on });
    localStorage.setItem("mpcteleop.latch", on ? "1" : "0");
  }
  setLatch(st.latch);
  $("latch").addEventListener("change", () => { setLatch($("latch").checked); $("latch").blur(); });
  document.addEventListener("visibilitychange", () => tell({ kind: "hidden", hidden: document.hidden }));

  function padToHandle(ev) {
    const r = pad.getBoundingClientRect(), w = ws3();
    const c = (v) => Math.max(-1, Math.min(1, v));
    const u = c((ev.clientX - r.left) / r.width * 2 - 1), v = c(1 - (ev.clientY - r.top) / r.height * 2);
    return [u * w[0], v * w[1]];
  }
  const letGo = () => { if (st.dragging) { st.dragging = false; tell({ kind: "pad", at: null }); } };
  pad.addEventListener("pointerdown", (ev) => { st.dragging = true; pad.setPointerCapture(ev.pointerId); tell({ kind: "pad", at: padToHandle(ev) }); });
  pad.addEventListener("pointermove", (ev) => { if (st.dragging) tell({ kind: "pad", at: padToHandle(ev) }); });
  pad.addEventListener("pointerup", letGo);
  pad.addEventListener("pointercancel", letGo);
  pad.addEventListener("wheel", (ev) => { ev.preventDefault(); tell({ kind: "rotate", by: -ev.deltaY * 0.002 }); }, { passive: false });
  rot.addEventListener("input", () => tell({ kind: "rotate", to: parseFloat(rot.value) }));
  rot.addEventListener("pointerdown", () => tell({ kind: "rotHeld", held: true }));
  window.addEventListener("pointerup", () => tell({ kind: "rotHeld", held: false }));

  const KEYS = new Set(["w", "a", "s", "d", "q", "e", " "]);
  const tellKeys = () => tell({ kind: "keys", keys: [...st.keys] });
  window.addEventListener("keydown", (ev) => {
    const k = ev.key.toLowerCase();
    if (ev.target.tagName === "SELECT") return;
    if (k === "l" && !ev.repeat) { setLatch(!st.latch); return; }
    if (!KEYS.has(k)) return;
    ev.preventDefault();
    if (!st.keys.has(k)) { st.keys.add(k); tellKeys(); }
  });
  window.addEventListener("keyup", (ev) => { if (st.keys.delete(ev.key.toLowerCase())) tellKeys(); });
  window.addEventListener("blur", () => { st.keys.clear(); tellKeys(); letGo(); });

  // Gamepads are read here (workers have no Gamepad API), on the animation frames.
  let stick = "";
  function pollGamepads() {
    const axes = [0, 0, 0]; let clutch = false;
    for (const gp of (navigator.getGamepads ? navigator.getGamepads() : [])) {
      if (!gp) continue;
      const dz = (v) => (Math.abs(v) > 0.15 ? v : 0);
      axes[0] += dz(gp.axes[0] || 0); axes[1] -= dz(gp.axes[1] || 0); axes[2] -= dz(gp.axes[2] || 0);
      clutch = clutch || Boolean(gp.buttons[0] && gp.buttons[0].pressed);
    }
    const now = JSON.stringify([axes, clutch]);
    if (now !== stick) { stick = now; tell({ kind: "stick", axes, clutch }); }
  }
  // Controls give the focus back at once, so the keys keep driving (and Space never clicks).
  const control = (id, ev, make) => $(id).addEventListener(ev, () => { send(make()); $(id).blur(); });
  control("reset", "click", () => ({ type: "control", action: "reset" }));
  control("pause", "click", () => ({ type: "control", action: st.frame && st.frame.paused ? "resume" : "pause" }));
  control("record", "click", () => ({ type: "control", action: st.frame && st.frame.recording !== null ? "stop" : "record" }));
  control("world", "change", () => ({ type: "config", world: $("world").value }));
  control("assist", "change", () => ({ type: "config", assist: $("assist").value }));
  $("take").addEventListener("click", () => { send({ type: "control", action: "take" }); $("take").blur(); });

  // ---------------------------------------------------------------- drawing
  const PX_PER_M = 110, N_TO_M = 0.08; // top-view scale; force arrows: 8 cm per newton
  function arrow(g, x0, y0, x1, y1, color, width) {
    const a = Math.atan2(y1 - y0, x1 - x0), h = 7;
    g.strokeStyle = g.fillStyle = color; g.lineWidth = width;
    g.beginPath(); g.moveTo(x0, y0); g.lineTo(x1, y1); g.stroke();
    g.beginPath(); g.moveTo(x1, y1);
    g.lineTo(x1 - h * Math.cos(a - 0.4), y1 - h * Math.sin(a - 0.4));
    g.lineTo(x1 - h * Math.cos(a + 0.4), y1 - h * Math.sin(a + 0.4)); g.fill();
  }
  function drawView() {
    const dpr = window.devicePixelRatio || 1, W = view.clientWidth, H = view.clientHeight;
    if (view.width !== W * dpr) { view.width = W * dpr; view.height = H * dpr; }
    const g = view.getContext("2d");
    g.setTransform(dpr, 0, 0, dpr, 0, 0); g.clearRect(0, 0, W, H);
    const f = st.frame, w = st.world;
    if (!f || !w) return;
    const [rx, ry, rth] = f.x_s;
    const X = (x) => W / 2 + (x - rx) * PX_PER_M, Y = (y) => H / 2 - (y - ry) * PX_PER_M;
    g.lineCap = "round";
    if (w.path) { g.strokeStyle = "#3b4048"; g.setLineDash([4, 6]); g.lineWidth = 1; g.beginPath(); w.path.forEach(([x, y], i) => (i ? g.lineTo(X(x), Y(y)) : g.moveTo(X(x), Y(y)))); g.stroke(); g.setLineDash([]); }
    g.strokeStyle = "#c8c8c8"; g.lineWidth = 3;
    for (const [x1, y1, x2, y2] of w.walls) { g.beginPath(); g.moveTo(X(x1), Y(y1)); g.lineTo(X(x2), Y(y2)); g.stroke(); }
    // sonar beams (faint wedges to full range) and echoes: one path each, filled or stroked once
    const half = (w.beam_deg * Math.PI) / 360, R = w.sonar_range_m * PX_PER_M;
    const wedges = new Path2D(), beams = new Path2D(), echoes = [];
    w.sonar_units.forEach(([ux, uy, hdeg], i) => {
      const sx = rx + ux * Math.cos(rth) - uy * Math.sin(rth), sy = ry + ux * Math.sin(rth) + uy * Math.cos(rth);
      const a = -(rth + (hdeg * Math.PI) / 180);
      wedges.moveTo(X(sx), Y(sy)); wedges.arc(X(sx), Y(sy), R, a - half, a + half); wedges.closePath();
      const e = st.heavy.sonar[i];
      if (e && e[0] !== null) { beams.moveTo(X(sx), Y(sy)); beams.lineTo(X(e[0]), Y(e[1])); echoes.push(e); }
    });
    g.fillStyle = "rgba(120,160,255,0.06)"; g.fill(wedges);
    g.strokeStyle = "rgba(120,160,255,0.5)"; g.lineWidth = 1; g.stroke(beams);
    g.fillStyle = "#7aa0ff"; for (const e of echoes) g.fillRect(X(e[0]) - 2, Y(e[1]) - 2, 4, 4);
    g.fillStyle = "#e0a030"; for (const [x, y] of st.heavy.points) g.fillRect(X(x) - 1.5, Y(y) - 1.5, 3, 3);
    g.strokeStyle = "#ff9a2e"; g.lineWidth = 4; for (const [x1, y1, x2, y2] of st.heavy.segments) { g.beginPath(); g.moveTo(X(x1), Y(y1)); g.lineTo(X(x2), Y(y2)); g.stroke(); }
    const pred = st.heavy.predicted.filter((p) => p[0] !== null);
    if (pred.length) { g.strokeStyle = "#b070ff"; g.lineWidth = 2; g.beginPath(); g.moveTo(X(rx), Y(ry)); for (const [x, y] of pred) g.lineTo(X(x), Y(y)); g.stroke(); g.fillStyle = "#b070ff"; for (const [x, y] of pred) g.fillRect(X(x) - 2.5, Y(y) - 2.5, 5, 5); }
    // footprint and heading
    g.strokeStyle = f.contact ? "#ff4040" : "#e8e8e8"; g.lineWidth = 2;
    g.beginPath(); g.arc(X(rx), Y(ry), w.radius_m * PX_PER_M, 0, 2 * Math.PI); g.stroke();
    g.beginPath(); g.moveTo(X(rx), Y(ry)); g.lineTo(X(rx + w.radius_m * Math.cos(rth)), Y(ry + w.radius_m * Math.sin(rth))); g.stroke();
    // forces: the hand's f_m (blue) and the felt f_c (red), from the robot centre
    const fmx = f.f_m[0] * N_TO_M, fmy = f.f_m[1] * N_TO_M, fcx = f.f_c[0] * N_TO_M, fcy = f.f_c[1] * N_TO_M;
    if (Math.hypot(fmx, fmy) * PX_PER_M > 2) arrow(g, X(rx), Y(ry), X(rx + fmx), Y(ry + fmy), "#4da3ff", 3);
    st.feltArrowPx = Math.hypot(fcx, fcy) * PX_PER_M;
    if (st.feltArrowPx > 2) arrow(g, X(rx), Y(ry), X(rx + fcx), Y(ry + fcy), "#ff5c5c", 3);
  }
  function drawPad() {
    const g = pad.getContext("2d"), S = pad.width, w = ws3();
    g.clearRect(0, 0, S, S);
    g.strokeStyle = "#333"; g.lineWidth = 1; g.strokeRect(0.5, 0.5, S - 1, S - 1);
    g.beginPath(); g.moveTo(S / 2, 0); g.lineTo(S / 2, S); g.moveTo(0, S / 2); g.lineTo(S, S / 2); g.stroke();
    const P = (x, y) => [S / 2 + (x / w[0]) * S / 2, S / 2 - (y / w[1]) * S / 2];
    const c = st.frame && st.role !== "driver" && st.frame.cursor ? st.frame.cursor : st.cursor;
    const h = st.frame ? st.frame.x_h : [0, 0, 0];
    const [cx, cy] = P(c[0], c[1]), [hx, hy] = P(h[0], h[1]);
    if (Math.hypot(cx - hx, cy - hy) > 3) arrow(g, hx, hy, cx, cy, "#ffd24d", 2); // the spring: handle -> cursor
    g.strokeStyle = st.clutch ? "#888" : "#e8e8e8"; g.lineWidth = 3;
    g.beginPath(); g.arc(hx, hy, 12, 0, 2 * Math.PI); g.stroke();
    g.beginPath(); g.moveTo(hx, hy); g.lineTo(hx + 16 * Math.cos(h[2]), hy - 16 * Math.sin(h[2])); g.stroke();
    g.strokeStyle = "#ffd24d"; g.lineWidth = 2;
    g.beginPath(); g.moveTo(cx - 8, cy); g.lineTo(cx + 8, cy); g.moveTo(cx, cy - 8); g.lineTo(cx, cy + 8); g.stroke();
    g.beginPath(); g.moveTo(cx, cy); g.lineTo(cx + 14 * Math.cos(c[2]), cy - 14 * Math.sin(c[2])); g.stroke();
  }
  function drawChart() {
    const g = chart.getContext("2d"), W = chart.width, H = chart.height;
    g.clearRect(0, 0, W, H);
    if (!st.strip.length) return;
    const t1 = st.strip[st.strip.length - 1][0], lim = st.gains ? Math.max(st.gains.limit[0], 1) : 5;
    const line = (i, color, lo, hi) => {
      g.strokeStyle = color; g.lineWidth = 1.5; g.beginPath(); let on = false;
      for (const s of st.strip) {
        if (s[i] === null) { on = false; continue; }
        const x = W - ((t1 - s[0]) / 10) * W, y = H - ((Math.min(s[i], hi) - lo) / (hi - lo)) * H;
        on ? g.lineTo(x, y) : g.moveTo(x, y); on = true;
      }
      g.stroke();
    };
    line(3, "#6bd36b", -1, 1); line(1, "#4da3ff", 0, lim); line(2, "#ff5c5c", 0, lim);
  }
  function tick() {
    const t0 = performance.now();
    pollGamepads();
    const fresh = st.fresh || st.cursor !== st.drawnCursor;
    if (!fresh) { requestAnimationFrame(tick); return; } // nothing new to draw
    st.fresh = false; st.drawnCursor = st.cursor;
    stats.draws++; if (st.frame) showPanel(st.frame);
    drawView(); const t1 = performance.now(); drawPad(); drawChart();
    const t2 = performance.now();
    stats.view_ms = 0.9 * (stats.view_ms || 0) + 0.1 * (t1 - t0); stats.draw_ms = 0.9 * (stats.draw_ms || 0) + 0.1 * (t2 - t0);
    requestAnimationFrame(tick);
  }
  requestAnimationFrame(tick);
})();
