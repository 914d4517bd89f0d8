// mpcteleop cockpit, the link (a Web Worker): owns the WebSocket and the virtual handle's
// cursor. It runs on its own thread, so the input keeps its rate however slowly the page
// draws: every 5 ms it integrates the keys, stick and spring; every 20 ms it sends the
// latest cursor (50 Hz, coalesced). The page tells it what the hand does (keys held, the
// pad pressed, the wheel, the latch) and is handed every message the server sends.
"use strict";
const INPUT_PERIOD_MS = 20; // 50 Hz: the server holds the robot after 0.25 s of silence
const STEP_MS = 5;
// Let go (latch off), an axis's cursor springs back onto the handle, critically damped, and
// then follows it: the coupling's force, the hand's, is then zero, and under the mixed
// controller (velocity follows the hand force) the robot stops. A spring to the workspace
// centre instead would pull the handle against the controller: 2 N still after 0.5 s.
const SPRING_RAD_S = 40; // (1 + w t) e^{-w t} < 2 % after 0.15 s
const WHEEL_HOLD_MS = 300; // the wheel holds the rotation this long after its last turn

const ws = new WebSocket(`ws://${self.location.host}/ws`);
const epoch = () => performance.timeOrigin + performance.now(); // comparable across threads
const h = {
  role: null, workspace: [0.1, 0.1, 1.0], cursor: [0, 0, 0], spring: [0, 0, 0],
  keys: new Set(), clutchKey: false, padClutch: false, stick: [0, 0, 0], pad: null,
  rotHeld: false, wheelAt: -1e9, latch: false, hidden: false, seq: 0, sent: 0, handle: [0, 0, 0],
  sentAt: new Map(), acked: 0,
};
let nextSend = performance.now(), last = performance.now(), posted = "";

ws.onmessage = (ev) => {
  const m = JSON.parse(ev.data);
  if (m.type === "frame") {
    // The send times of the inputs this frame's ack covers first: the page times them.
    const covered = [];
    for (let q = h.acked + 1; q <= m.ack; q++) {
      const t = h.sentAt.get(q);
      if (t !== undefined) { covered.push(t); h.sentAt.delete(q); }
    }
    if (m.ack > h.acked) h.acked = m.ack;
    h.handle = m.x_h; // where the handle rests when the hand lets go of it
    m._covered = covered; m._received = epoch();
  } else if (m.type === "world") {
    h.workspace = m.workspace;
  } else if (m.type === "hello" || m.type === "role") {
    if (m.role === "driver" && h.role !== "driver") { h.cursor = [0, 0, 0]; h.spring = [0, 0, 0]; h.acked = 0; sendInput(); }
    h.role = m.role;
  }
  postMessage({ kind: "server", m });
};
ws.onclose = () => postMessage({ kind: "closed" });

function clamp(c) {
  const w = h.workspace;
  return c.map((v, i) => Math.max(-w[i], Math.min(w[i], v)));
}
function sendInput() {
  if (h.role !== "driver" || ws.readyState !== 1) return;
  h.seq++;
  ws.send(JSON.stringify({ type: "input", seq: h.seq, cursor: h.cursor, clutch: h.clutchKey || h.padClutch, hidden: h.hidden }));
  h.sent++; h.sentAt.set(h.seq, epoch());
  if (h.sentAt.size > 500) h.sentAt.delete(h.sentAt.keys().next().value);
}

// The exact step of x'' = -w^2 x - 2 w x' over dt (stable for any dt, unlike Euler).
function springStep(x, v, dt) {
  const w = SPRING_RAD_S, e = Math.exp(-w * dt), b = v + w * x;
  return [(x + b * dt) * e, (v - w * b * dt) * e];
}

function step(dt) {
  const now = performance.now(), k = (a) => h.keys.has(a), w = h.workspace;
  const rate = [(k("d") - k("a")) + h.stick[0], (k("w") - k("s")) + h.stick[1], (k("q") - k("e")) + h.stick[2]];
  const held = [
    h.pad !== null || k("a") || k("d") || h.stick[0] !== 0,
    h.pad !== null || k("w") || k("s") || h.stick[1] !== 0,
    h.rotHeld || k("q") || k("e") || h.stick[2] !== 0 || now - h.wheelAt < WHEEL_HOLD_MS,
  ];
  const c = h.cursor.slice();
  if (h.pad !== null) { c[0] = h.pad[0]; c[1] = h.pad[1]; }
  for (let i = 0; i < 3; i++) {
    c[i] += rate[i] * w[i] * dt; // keys and sticks: the half-range in a second
    if (held[i] || h.latch) { h.spring[i] = 0; continue; }
    let x;
    [x, h.spring[i]] = springStep(c[i] - h.handle[i], h.spring[i], dt);
    c[i] = h.handle[i] + x; // then it follows the handle: the hand lets go
  }
  h.cursor = clamp(c);
}

setInterval(() => {
  const now = performance.now();
  step(Math.min(0.05, (now - last) / 1000)); last = now;
  if (now >= nextSend) {
    sendInput();
    nextSend = now - nextSend > INPUT_PERIOD_MS ? now + INPUT_PERIOD_MS : nextSend + INPUT_PERIOD_MS;
  }
  const state = JSON.stringify([h.cursor, h.clutchKey || h.padClutch, h.latch]);
  if (state !== posted) { posted = state; postMessage({ kind: "handle", cursor: h.cursor, clutch: h.clutchKey || h.padClutch, latch: h.latch, sent: h.sent }); }
}, STEP_MS);
setInterval(() => postMessage({ kind: "count", sent: h.sent }), 250);

// What the page tells: the hand's inputs, a control to send, or a raw text (tests).
onmessage = (ev) => {
  const m = ev.data;
  if (m.kind === "keys") { h.keys = new Set(m.keys); h.clutchKey = h.keys.has(" "); }
  else if (m.kind === "pad") h.pad = m.at; // [x, y] while pressed, null when let go
  else if (m.kind === "rotate") { // the slider sets the angle, the wheel turns it
    const th = m.to !== undefined ? m.to : h.cursor[2] + m.by;
    h.cursor = clamp([h.cursor[0], h.cursor[1], th]); h.spring[2] = 0;
    if (m.by !== undefined) h.wheelAt = performance.now();
  }
  else if (m.kind === "rotHeld") h.rotHeld = m.held;
  else if (m.kind === "stick") { h.stick = m.axes; h.padClutch = m.clutch; }
  else if (m.kind === "latch") h.latch = m.on;
  else if (m.kind === "hidden") { h.hidden = m.hidden; sendInput(); }
  else if (m.kind === "send" && ws.readyState === 1) ws.send(JSON.stringify(m.obj));
  else if (m.kind === "raw" && ws.readyState === 1) ws.send(m.text);
};
