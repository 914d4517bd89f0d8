// mpcteleop cockpit: draws the frames the server sends and sends the cursor of the virtual
// handle. The server validates everything; this page only keeps the cursor in the workspace.
"use strict";
(() => {
  const $ = (id) => document.getElementById(id);
  const view = $("view"), pad = $("pad"), chart = $("chart"), rot = $("rot");
  const st = {
    role: null, world: null, frame: null, heavy: { sonar: [], points: [], segments: [], predicted: [] },
    cursor: [0, 0, 0], clutch: false, seq: 0, keys: new Set(), dragging: false,
    strip: [], errors: 0, lastError: "", feltArrowPx: 0, sent: 0, lastSend: 0, dirty: true,
  };
  window.cockpit = st; // for tests and the curious: the page's state

  const ws = new WebSocket(`ws://${location.host}/ws`);
  st.ws = ws;
  ws.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    if (m.type === "frame") onFrame(m);
    else if (m.type === "world") onWorld(m);
    else if (m.type === "hello") onHello(m);
    else if (m.type === "error") { st.errors++; st.lastError = m.error; say(`refused: ${m.error}`); }
    else if (m.type === "recorded") say(`recorded ${m.path}  replay: ${m.replay}`);
  };
  ws.onclose = () => banner("disconnected from the cockpit server");

  function say(text) { $("msg").textContent = text; }
  function banner(text) { const b = $("banner"); b.hidden = !text; b.textContent = text || ""; }

  function onHello(m) {
    st.role = m.role; st.gains = m.gains;
    $("role").textContent = m.role === "driver" ? "(driving)" : "(read-only viewer)";
    fill($("world"), m.worlds); fill($("assist"), m.assists);
    for (const el of document.querySelectorAll(".controls > *")) el.disabled = m.role !== "driver";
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
    for (const k of ["sonar", "points", "segments", "predicted"]) if (f[k]) st.heavy[k] = f[k];
    st.frame = f;
    const fm = Math.hypot(f.f_m[0], f.f_m[1]), fc = Math.hypot(f.f_c[0], f.f_c[1]);
    const dot = f.f_m[0] * f.f_c[0] + f.f_m[1] * f.f_c[1] + f.f_m[2] * f.f_c[2];
    const den = Math.hypot(...f.f_m) * Math.hypot(...f.f_c);
    st.strip.push([f.t, fm, fc, den > 0 ? dot / den : null]);
    while (st.strip.length && st.strip[0][0] < f.t - 10) st.strip.shift();
    $("t").textContent = `${f.t.toFixed(1)} s${f.paused ? " (paused)" : ""}${f.recording !== null ? ` REC ${f.recording.toFixed(1)} s` : ""}`;
    $("status").textContent = f.hold !== "none" ? `${f.status} (held: ${f.hold})` : f.status;
    $("solve").textContent = `${f.solve_ms.toFixed(1)} ms`;
    const rtf = $("rtf"); rtf.textContent = f.rtf === null ? "-" : f.rtf.toFixed(2);
    rtf.className = f.rtf !== null && f.rtf < 0.95 ? "bad" : "";
    const mon = $("monitor"), limiting = f.monitor < 1;
    mon.textContent = limiting ? `monitor limiting (${Math.round(100 * f.monitor)} % of the speed)` : "clear";
    mon.className = limiting ? "bad" : "";
    $("contacts").textContent = `${f.contacts}${f.contact ? " (touching)" : ""}`;
    $("forces").textContent = `${fm.toFixed(2)} / ${fc.toFixed(2)} N`;
    $("input").textContent = f.stale ? "stale: robot held" : f.clutch ? "clutch" : "live";
    $("pause").textContent = f.paused ? "Resume" : "Pause";
    $("record").textContent = f.recording !== null ? "Stop & save" : "Record";
    $("record").classList.toggle("on", f.recording !== null);
    banner(f.stale && st.role === "driver" ? "input stale: hand force zeroed, robot held"
      : f.rtf !== null && f.rtf < 0.95 ? `behind real time: ${f.rtf.toFixed(2)}x` : "");
  }

  // ---------------------------------------------------------------- input
  function ws3() { return st.world ? st.world.workspace : [0.1, 0.1, 1.0]; }
  function setCursor(x, y, th) {
    const w = ws3();
    const c = (v, b) => Math.max(-b, Math.min(b, v));
    st.cursor = [c(x, w[0]), c(y, w[1]), c(th, w[2])];
    rot.value = st.cursor[2]; st.dirty = true;
  }
  function send(obj) { if (ws.readyState === 1) { ws.send(JSON.stringify(obj)); st.sent++; } }
  function sendInput() {
    st.seq++;
    send({ type: "input", seq: st.seq, cursor: st.cursor, clutch: st.clutch, hidden: document.hidden });
    st.lastSend = performance.now(); st.dirty = false;
  }
  // 50 Hz heartbeat, sooner after a change: the server holds the robot after 0.25 s of silence.
  setInterval(() => {
    const now = performance.now();
    if (st.role === "driver" && (now - st.lastSend > 20 || (st.dirty && now - st.lastSend > 8))) sendInput();
  }, 4);
  document.addEventListener("visibilitychange", () => { if (st.role === "driver") sendInput(); });

  function padToHandle(ev) {
    const r = pad.getBoundingClientRect(), w = ws3();
    const u = (ev.clientX - r.left) / r.width * 2 - 1, v = 1 - (ev.clientY - r.top) / r.height * 2;
    return [u * w[0], v * w[1]];
  }
  pad.addEventListener("pointerdown", (ev) => { st.dragging = true; pad.setPointerCapture(ev.pointerId); const [x, y] = padToHandle(ev); setCursor(x, y, st.cursor[2]); });
  pad.addEventListener("pointermove", (ev) => { if (st.dragging) { const [x, y] = padToHandle(ev); setCursor(x, y, st.cursor[2]); } });
  pad.addEventListener("pointerup", () => { st.dragging = false; });
  pad.addEventListener("wheel", (ev) => { ev.preventDefault(); setCursor(st.cursor[0], st.cursor[1], st.cursor[2] - ev.deltaY * 0.002); }, { passive: false });
  rot.addEventListener("input", () => setCursor(st.cursor[0], st.cursor[1], parseFloat(rot.value)));

  const KEYS = new Set(["w", "a", "s", "d", "q", "e", " "]);
  window.addEventListener("keydown", (ev) => {
    const k = ev.key.toLowerCase();
    if (!KEYS.has(k) || ev.target.tagName === "SELECT") return;
    ev.preventDefault(); st.keys.add(k);
    if (k === " ") { st.clutch = true; st.dirty = true; }
  });
  window.addEventListener("keyup", (ev) => {
    const k = ev.key.toLowerCase(); st.keys.delete(k);
    if (k === " ") { st.clutch = false; st.dirty = true; }
  });
  window.addEventListener("blur", () => { st.keys.clear(); st.clutch = false; });

  // Keys and gamepad sticks move the cursor at a rate: the handle's half-range in a second.
  let lastT = performance.now();
  function integrateRates(now) {
    const dt = Math.min(0.05, (now - lastT) / 1000); lastT = now;
    const w = ws3();
    let vx = 0, vy = 0, vth = 0, padClutch = false;
    if (st.keys.has("d")) vx += 1; if (st.keys.has("a")) vx -= 1;
    if (st.keys.has("w")) vy += 1; if (st.keys.has("s")) vy -= 1;
    if (st.keys.has("q")) vth += 1; if (st.keys.has("e")) vth -= 1;
    for (const gp of (navigator.getGamepads ? navigator.getGamepads() : [])) {
      if (!gp) continue;
      const dz = (v) => (Math.abs(v) > 0.15 ? v : 0);
      vx += dz(gp.axes[0] || 0); vy -= dz(gp.axes[1] || 0); vth -= dz(gp.axes[2] || 0);
      padClutch = padClutch || (gp.buttons[0] && gp.buttons[0].pressed);
    }
    if (padClutch !== (st.padClutch || false)) { st.padClutch = padClutch; st.clutch = padClutch || st.keys.has(" "); st.dirty = true; }
    if (vx || vy || vth) setCursor(st.cursor[0] + vx * w[0] * dt, st.cursor[1] + vy * w[1] * dt, st.cursor[2] + vth * w[2] * dt);
  }
  // Controls give the focus back at once, so the keys keep driving (and Space never clicks).
  const control = (id, ev, make) => $(id).addEventListener(ev, () => { send(make()); $(id).blur(); });
  control("reset", "click", () => ({ type: "control", action: "reset" }));
  control("pause", "click", () => ({ type: "control", action: st.frame && st.frame.paused ? "resume" : "pause" }));
  control("record", "click", () => ({ type: "control", action: st.frame && st.frame.recording !== null ? "stop" : "record" }));
  control("world", "change", () => ({ type: "config", world: $("world").value }));
  control("assist", "change", () => ({ type: "config", assist: $("assist").value }));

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
    // sonar beams (faint wedges to full range) and echoes
    const half = (w.beam_deg * Math.PI) / 360, R = w.sonar_range_m * PX_PER_M;
    w.sonar_units.forEach(([ux, uy, hdeg], i) => {
      const sx = rx + ux * Math.cos(rth) - uy * Math.sin(rth), sy = ry + ux * Math.sin(rth) + uy * Math.cos(rth);
      const a = -(rth + (hdeg * Math.PI) / 180);
      g.fillStyle = "rgba(120,160,255,0.06)"; g.beginPath(); g.moveTo(X(sx), Y(sy)); g.arc(X(sx), Y(sy), R, a - half, a + half); g.fill();
      const e = st.heavy.sonar[i];
      if (e && e[0] !== null) { g.strokeStyle = "rgba(120,160,255,0.5)"; g.lineWidth = 1; g.beginPath(); g.moveTo(X(sx), Y(sy)); g.lineTo(X(e[0]), Y(e[1])); g.stroke(); g.fillStyle = "#7aa0ff"; g.fillRect(X(e[0]) - 2, Y(e[1]) - 2, 4, 4); }
    });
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
  function tick(now) { integrateRates(now); drawView(); drawPad(); drawChart(); requestAnimationFrame(tick); }
  requestAnimationFrame(tick);
})();
