// lgrhp web UI: talks to the server over REST (/api) and the WebSocket protocol v1 (/ws,
// docs/protocol/ws-protocol.schema.json). Plain JS, no build step, nothing fetched from elsewhere.
"use strict";

const PROTOCOL = 1;
const token = new URLSearchParams(location.search).get("token");
const $ = (id) => document.getElementById(id);

const ui = {
  ws: null,
  session: null,      // session id
  terrain: null,      // the session's terrain file
  terrainId: null,
  config: null,
  state: null,        // RobotState
  cycles: [],         // Cycle payloads
  selected: null,     // selected patch index
  lastSeq: 0,
  running: false,
  reqNo: 0,
  rejoin: null,       // the session to join again after a reconnect
};

// ---------- errors and log ----------
function showError(msg) {
  const box = document.createElement("div");
  box.textContent = msg;
  const x = document.createElement("button");
  x.textContent = "×";
  x.onclick = () => box.remove();
  box.prepend(x);
  $("errors").prepend(box);
  while ($("errors").children.length > 4) $("errors").lastChild.remove();
  log("error: " + msg);
}
// steps of the terrain no plan can take (the server's double-support certificate)
function warnImpossible(steps) {
  if (!steps || !steps.length) return;
  for (const s of steps) {
    const where = s.step === null ? "the start" : `step ${s.step}`;
    log(`warning: ${where} (left on ${s.left_patch}, right on ${s.right_patch}): ${s.why}`);
  }
  const list = steps.map((s) => (s.step === null ? "the start" : `step ${s.step}`)).join(", ");
  showError(`no plan can take ${list} of this terrain: no double support exists there (lgrhp terrain stances)`);
}
function log(line) {
  const el = $("log");
  el.textContent = new Date().toLocaleTimeString() + "  " + line + "\n" + el.textContent.slice(0, 20000);
}

// ---------- REST ----------
async function api(method, path, body) {
  const headers = { "Content-Type": "application/json" };
  if (token) headers["Authorization"] = "Bearer " + token;
  let resp;
  try {
    resp = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  } catch (e) {
    showError(`${method} ${path}: the server cannot be reached (${e})`);
    throw e;
  }
  const text = await resp.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch (_) { data = text; }
  if (!resp.ok) {
    const msg = data && data.error ? data.error : `${resp.status} ${resp.statusText}`;
    showError(`${method} ${path}: ${msg}`);
    throw new Error(msg);
  }
  return data;
}

async function loadTerrains(selectId) {
  const data = await api("GET", "/api/terrains");
  const sel = $("terrainSel");
  const prev = selectId ?? sel.value;
  sel.innerHTML = "";
  for (const t of data.terrains) {
    const o = document.createElement("option");
    o.value = t.id;
    o.textContent = `${t.id}: ${t.name} (${t.patches} patches)`;
    sel.appendChild(o);
  }
  if (prev && [...sel.options].some((o) => o.value == prev)) sel.value = prev;
}

async function loadHealth() {
  const h = await api("GET", "/api/health");
  const sel = $("oracle");
  sel.innerHTML = "";
  for (const n of h.oracles) {
    const o = document.createElement("option");
    o.textContent = n;
    sel.appendChild(o);
  }
  $("lookahead").max = h.limits.max_lookahead;
  $("cycles").max = h.limits.max_cycles;
}

// ---------- WebSocket ----------
function connect() {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  const url = `${proto}//${location.host}/ws` + (token ? `?token=${encodeURIComponent(token)}` : "");
  const ws = new WebSocket(url);
  ui.ws = ws;
  ws.onopen = () => { setConn("connected", "ok"); };
  ws.onclose = () => {
    setConn("disconnected: reconnecting…", "bad");
    if (ui.session) ui.rejoin = ui.session;
    ui.session = null;
    updateSessionInfo();
    setTimeout(connect, 2000);
  };
  ws.onmessage = (ev) => {
    let m;
    try { m = JSON.parse(ev.data); } catch (_) { showError("the server sent a message that is not JSON"); return; }
    if (m.v !== PROTOCOL) { showError(`protocol version ${m.v} is not ${PROTOCOL}`); return; }
    onMessage(m);
  };
}
function setConn(text, cls) {
  const el = $("conn");
  el.textContent = text;
  el.className = "pill " + (cls || "");
}
function send(type, fields) {
  if (!ui.ws || ui.ws.readyState !== WebSocket.OPEN) { showError("not connected to the server"); return; }
  const msg = Object.assign({ v: PROTOCOL, type, req: ++ui.reqNo }, fields || {});
  ui.ws.send(JSON.stringify(msg));
}

function onMessage(m) {
  if (m.seq !== undefined && m.type !== "session" && m.session === ui.session) {
    if (ui.lastSeq && m.seq !== ui.lastSeq + 1) log(`warning: message ${ui.lastSeq + 1}..${m.seq - 1} missed`);
    ui.lastSeq = m.seq;
  }
  switch (m.type) {
    case "hello": {
      log(`connected to lgrhp ${m.version} (protocol ${m.protocol})`);
      // ?session=ID joins that session (a link to share a session with other viewers)
      const want = ui.rejoin || new URLSearchParams(location.search).get("session");
      if (want) send("join", { session: want });
      break;
    }
    case "session":
      ui.session = m.session;
      ui.terrain = m.terrain;
      ui.terrainId = m.terrain_id;
      ui.config = m.config;
      ui.state = m.state;
      ui.cycles = m.cycles;
      ui.lastSeq = m.seq;
      ui.running = m.state.running;
      if (ui.selected !== null && ui.selected >= ui.terrain.patches.length) ui.selected = null;
      log(`session ${m.session}: ${m.reason} (${m.terrain.name}, ${methodName(m.config)}, ${m.clients} client(s))`);
      $("joinId").value = m.session;
      if (m.terrain_id) $("terrainSel").value = m.terrain_id;
      showSettings(m.config);
      refreshAll();
      warnImpossible(m.impossible_steps);
      break;
    case "clients":
      log(`${m.clients} client(s) in the session`);
      break;
    case "terrain":
      ui.terrain = m.terrain;
      log(`terrain edited (${m.edit.op} ${m.edit.patch ?? m.edit.index}), revision ${m.revision}`);
      if (ui.selected !== null && ui.selected >= ui.terrain.patches.length) ui.selected = null;
      refreshAll();
      warnImpossible(m.impossible_steps);
      break;
    case "cycle": {
      const c = m.cycle;
      ui.cycles.push(c);
      ui.state = m.state;
      const b = c.budget_s == null ? "not scored" : `budget ${c.budget_s.toFixed(3)} s, ${c.online ? "online" : "OVER BUDGET"}`;
      log(`cycle ${c.index}: ${c.status} in ${c.iterations} it, ${c.compute_s.toFixed(3)} s, ${b}`);
      if (!c.converged) showError(`cycle ${c.index} did not converge (${c.status}): the episode ends; reset to start again`);
      if (m.done) log("the episode is over");
      refreshAll();
      break;
    }
    case "run_started":
      ui.running = true;
      log(`run of ${m.cycles} cycles started`);
      updateButtons();
      break;
    case "run_end":
      ui.running = false;
      if (m.state) ui.state = m.state;
      log(`run ended: ${m.reason}, ${m.cycles_run} cycles` + (m.message ? ` (${m.message})` : ""));
      if (m.reason === "error" && m.message) showError("run: " + m.message);
      updateButtons();
      updateStatus();
      break;
    case "error":
      showError((m.request ? m.request + ": " : "") + m.message);
      break;
    case "ack":
    case "pong":
      break;
    default:
      log("unknown message " + m.type);
  }
}

function methodName(cfg) {
  if (!cfg) return "";
  const m = cfg.method;
  if (m.kind === "long") return `long, n = ${m.lookahead}`;
  return `lg-rhp (${m.oracle}${cfg.viability != null ? `, viability ${cfg.viability} s` : ""}${cfg.rescue != null ? `, rescue n = ${cfg.rescue}` : cfg.rescue_auto ? ", rescue" : ""})`;
}

// ---------- settings and actions ----------
function settings() {
  const s = {
    method: $("method").value,
    cycles: Number($("cycles").value),
    budget_scale: Number($("budgetScale").value),
    preset: $("preset").value,
  };
  if (s.method === "long") s.lookahead = Number($("lookahead").value);
  else {
    s.oracle = $("oracle").value;
    // lgrhp's LG-RHP has both on (the server's defaults); unchecked sends them off. The
    // rescue's horizon is the server's choice by terrain: 3 steps on a large slope (the cycle
    // after a rescue then follows its second step), 2 elsewhere (docs/oracle.md)
    if (!$("viability").checked) { s.viability = 0; s.phase_limits = false; }
    if (!$("rescue").checked) s.rescue = 0;
  }
  if ($("deadline").checked) s.deadline = true;
  return s;
}

// the controls show the session's settings (for a client that joined it)
function showSettings(cfg) {
  const m = cfg.method;
  $("method").value = m.kind;
  if (m.kind === "long") $("lookahead").value = m.lookahead;
  else if ([...$("oracle").options].some((o) => o.value === m.oracle)) $("oracle").value = m.oracle;
  $("viability").checked = cfg.viability != null;
  $("rescue").checked = cfg.rescue != null || !!cfg.rescue_auto;
  $("deadline").checked = !!cfg.deadline;
  $("method").onchange();
  $("cycles").value = cfg.cycles;
  $("budgetScale").value = cfg.budget_scale;
  $("preset").value = cfg.preset;
}

function openSession() {
  const id = Number($("terrainSel").value);
  if (!id) { showError("pick a saved terrain first"); return; }
  ui.selected = null;
  send("create", Object.assign({ terrain_id: id }, settings()));
}

function edit(e) {
  if (!ui.session) { showError("open a session first: edits go through it"); return; }
  send("edit", { edit: e });
}

function selectedOrError() {
  if (ui.selected === null) { showError("select a patch in the top view first"); return null; }
  return ui.selected;
}

function bind() {
  $("method").onchange = () => {
    const lg = $("method").value === "lg-rhp";
    $("laWrap").hidden = lg;
    $("orWrap").hidden = !lg;
    $("viaWrap").hidden = !lg;
    $("rescueWrap").hidden = !lg;
  };
  $("btnOpen").onclick = openSession;
  $("btnRefresh").onclick = () => loadTerrains();
  $("btnDelTerrain").onclick = async () => {
    const id = $("terrainSel").value;
    if (!id || !confirm(`delete saved terrain ${id}?`)) return;
    await api("DELETE", `/api/terrains/${id}`);
    await loadTerrains();
  };
  $("genKind").onchange = () => { $("genSteps").value = $("genKind").value === "large-slope" ? 12 : 40; };
  $("btnGenerate").onclick = async () => {
    const t = await api("POST", "/api/terrains/generate", {
      kind: $("genKind").value, seed: Number($("genSeed").value), steps: Number($("genSteps").value),
    });
    log(`generated ${t.name} (id ${t.id})`);
    await loadTerrains(t.id);
  };
  $("btnSave").onclick = async () => {
    if (!ui.terrain) { showError("no session terrain to save"); return; }
    if (!ui.terrainId) { showError("this terrain is not saved yet: use Save as new"); return; }
    await api("PUT", `/api/terrains/${ui.terrainId}`, ui.terrain);
    log(`saved terrain ${ui.terrainId}`);
    await loadTerrains(ui.terrainId);
  };
  $("btnSaveAs").onclick = async () => {
    if (!ui.terrain) { showError("no session terrain to save"); return; }
    const name = prompt("name of the new terrain", ui.terrain.name + "-edited");
    if (!name) return;
    const r = await api("POST", "/api/terrains", Object.assign({}, ui.terrain, { name }));
    log(`saved as terrain ${r.id}`);
    await loadTerrains(r.id);
  };
  $("btnStep").onclick = () => {
    if (!ui.session) { openSession(); setTimeout(() => send("step"), 300); return; }
    send("step");
  };
  $("btnRun").onclick = () => send("run", { cycles: Number($("runN").value) });
  $("btnStop").onclick = () => send("stop");
  $("btnReset").onclick = () => send("reset", settings());
  $("btnJoin").onclick = () => {
    const id = $("joinId").value.trim();
    if (id) send("join", { session: id });
  };
  $("btnTilt").onclick = () => {
    const k = selectedOrError();
    if (k === null) return;
    edit({ op: "tilt", patch: k, kind: $("tiltKind").value, angle: Number($("tiltDeg").value) * Math.PI / 180 });
  };
  $("btnMove").onclick = () => {
    const k = selectedOrError();
    if (k === null) return;
    edit({ op: "move", patch: k, offset: [Number($("dx").value), Number($("dy").value), Number($("dz").value)] });
  };
  $("btnVerts").onclick = () => {
    const k = selectedOrError();
    if (k === null) return;
    let v;
    try { v = JSON.parse($("verts").value); } catch (e) { showError("vertices: not JSON: " + e.message); return; }
    edit({ op: "set_vertices", patch: k, vertices: v });
  };
  $("btnInsert").onclick = () => {
    const k = selectedOrError();
    if (k === null) return;
    edit({ op: "insert", index: k + 1 });
  };
  $("btnDelete").onclick = () => {
    const k = selectedOrError();
    if (k === null) return;
    edit({ op: "delete", patch: k });
  };
  for (const id of ["win", "follow", "x0"]) $(id).oninput = draw;
  $("top").onclick = onTopClick;
  window.onresize = draw;
}

// ---------- geometry ----------
function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
function normal(p) {
  const n = cross(sub(p[0], p[1]), sub(p[1], p[2]));
  const l = Math.hypot(n[0], n[1], n[2]) || 1;
  return [n[0] / l, n[1] / l, n[2] / l];
}
function slope(p) { return Math.acos(Math.min(1, Math.abs(normal(p)[2]))); }
// a patch steeper than 15 degrees: the planner's rule for large-slope terrain
function tiltOf(p) {
  const n = normal(p), e = 1e-9, a = slope(p);
  if (Math.abs(n[0]) < e && Math.abs(n[1]) < e) return ["flat", 0];
  if (Math.abs(n[0]) < e) return [n[1] < 0 ? "X_positive" : "X_negative", a];
  if (Math.abs(n[1]) < e) return [n[0] > 0 ? "Y_positive" : "Y_negative", a];
  return [null, a];
}
function slopeColour(p, alpha) {
  const deg = slope(p) * 180 / Math.PI;
  const t = Math.min(1, deg / 25);
  const hue = 120 - 120 * t;
  return `hsla(${hue}, 65%, ${55 - 5 * t}%, ${alpha})`;
}

// ---------- drawing ----------
function fitCanvas(c) {
  const w = c.clientWidth;
  if (w && c.width !== Math.round(w * devicePixelRatio)) {
    const h = Number(c.getAttribute("height-css") || c.height);
    c.setAttribute("height-css", h);
    c.width = Math.round(w * devicePixelRatio);
    c.height = Math.round(h * devicePixelRatio);
  }
  const g = c.getContext("2d");
  g.setTransform(1, 0, 0, 1, 0, 0);
  g.clearRect(0, 0, c.width, c.height);
  return g;
}

function xWindow() {
  const t = ui.terrain;
  let xmin = -0.4, xmax = 1;
  if (t) for (const p of t.patches) for (const v of p) { xmax = Math.max(xmax, v[0]); }
  const width = Number($("win").value);
  if (!width) return [xmin, xmax];
  let x0 = Number($("x0").value);
  if ($("follow").checked && ui.state && ui.state.com) {
    x0 = ui.state.com[0] - 0.25 * width;
    $("x0").value = x0;
  }
  $("x0").max = Math.max(1, xmax);
  return [x0, x0 + width];
}

function executedCom() {
  // the executed part of each cycle: knots 0..24 of its plan
  const pts = [];
  for (const c of ui.cycles) {
    if (!c.converged) continue;
    for (let k = 0; k <= 24 && k < c.plan.knots.length; k++) pts.push(c.plan.knots[k].com);
  }
  return pts;
}

function lastPlan() {
  for (let i = ui.cycles.length - 1; i >= 0; i--) if (ui.cycles[i].converged) return ui.cycles[i];
  return null;
}

let topXf = null;

function drawTop() {
  const c = $("top"), g = fitCanvas(c);
  const W = c.width, H = c.height;
  const [x0, x1] = xWindow();
  const ymin = -1.05, ymax = 1.05;
  const s = Math.min(W / (x1 - x0), H / (ymax - ymin));
  const ox = (W - s * (x1 - x0)) / 2, oy = H / 2;
  const X = (x) => ox + (x - x0) * s, Y = (y) => oy - y * s;
  topXf = { X, Y, s, x0, ox, oy };
  g.lineWidth = 1 * devicePixelRatio;
  const t = ui.terrain;
  if (!t) { g.fillStyle = "#888"; g.font = `${14 * devicePixelRatio}px sans-serif`; g.fillText("open a session on a terrain (left)", 20, 30); return; }
  const poly = (p) => { g.beginPath(); p.forEach((v, i) => i ? g.lineTo(X(v[0]), Y(v[1])) : g.moveTo(X(v[0]), Y(v[1]))); g.closePath(); };
  for (const p of [t.start.left_patch, t.start.right_patch]) { poly(p); g.fillStyle = "#ddd"; g.fill(); g.strokeStyle = "#aaa"; g.stroke(); }
  const locked = ui.state ? ui.state.locked : 0;
  g.font = `${10 * devicePixelRatio}px sans-serif`;
  t.patches.forEach((p, k) => {
    poly(p);
    g.fillStyle = slopeColour(p, k < locked ? 0.45 : 0.85);
    g.fill();
    g.strokeStyle = k < locked ? "#777" : "#fff";
    g.stroke();
    const cx = (p[0][0] + p[2][0]) / 2, cy = (p[0][1] + p[2][1]) / 2;
    g.fillStyle = "#234";
    g.fillText(String(k), X(cx) - 4, Y(cy) + 4);
  });
  if (ui.selected !== null && t.patches[ui.selected]) {
    poly(t.patches[ui.selected]);
    g.lineWidth = 3 * devicePixelRatio;
    g.strokeStyle = "#111";
    g.stroke();
    g.lineWidth = 1 * devicePixelRatio;
  }
  // the latest plan (all its steps), dashed
  const lp = lastPlan();
  if (lp) {
    g.setLineDash([4 * devicePixelRatio, 4 * devicePixelRatio]);
    g.strokeStyle = "#888";
    g.beginPath();
    lp.plan.knots.forEach((k, i) => i ? g.lineTo(X(k.com[0]), Y(k.com[1])) : g.moveTo(X(k.com[0]), Y(k.com[1])));
    g.stroke();
    g.setLineDash([]);
    lp.plan.landings.forEach((l, i) => {
      const left = (lp.swing === "left") === (i % 2 === 0);
      g.strokeStyle = left ? "#1f5fbf" : "#d9731a";
      g.beginPath(); g.arc(X(l[0]), Y(l[1]), 5 * devicePixelRatio, 0, 2 * Math.PI); g.stroke();
    });
  }
  // executed CoM path
  const pts = executedCom();
  if (pts.length) {
    g.strokeStyle = "#2a6fdb";
    g.lineWidth = 2.5 * devicePixelRatio;
    g.beginPath();
    pts.forEach((p, i) => i ? g.lineTo(X(p[0]), Y(p[1])) : g.moveTo(X(p[0]), Y(p[1])));
    g.stroke();
    g.lineWidth = 1 * devicePixelRatio;
  }
  // executed landings (the first landing of each converged cycle)
  for (const c of ui.cycles) {
    if (!c.converged) continue;
    const l = c.plan.landings[0];
    g.fillStyle = c.swing === "left" ? "#1f5fbf" : "#d9731a";
    g.beginPath(); g.arc(X(l[0]), Y(l[1]), 4.5 * devicePixelRatio, 0, 2 * Math.PI); g.fill();
  }
  // the feet now (0.22 m x 0.12 m soles) and the CoM
  if (ui.state && ui.state.feet) {
    for (const [side, col] of [["left", "#1f5fbf"], ["right", "#d9731a"]]) {
      const f = ui.state.feet[side];
      g.strokeStyle = col;
      g.lineWidth = 2 * devicePixelRatio;
      g.strokeRect(X(f[0] - 0.11), Y(f[1] + 0.06), 0.22 * s, 0.12 * s);
      g.lineWidth = 1 * devicePixelRatio;
    }
    const cm = ui.state.com;
    g.fillStyle = "#111";
    g.beginPath(); g.arc(X(cm[0]), Y(cm[1]), 5 * devicePixelRatio, 0, 2 * Math.PI); g.fill();
  }
}

function drawSide() {
  const c = $("side"), g = fitCanvas(c);
  const W = c.width, H = c.height;
  const t = ui.terrain;
  if (!t) return;
  // the same x as the top view; z scaled to the height (exaggerated)
  const X = topXf.X;
  const zmin = -0.25, zmax = 1.0;
  const sz = H / (zmax - zmin);
  const Z = (z) => H - (z - zmin) * sz;
  g.strokeStyle = "#eee";
  g.beginPath(); g.moveTo(0, Z(0)); g.lineTo(W, Z(0)); g.stroke();
  const locked = ui.state ? ui.state.locked : 0;
  const draw = (p, col) => {
    // the patch seen from the side: its vertices (x, z), as a filled outline
    const q = [p[0], p[1], p[2], p[3]].map((v) => [X(v[0]), Z(v[2])]);
    g.beginPath(); q.forEach((v, i) => i ? g.lineTo(v[0], v[1]) : g.moveTo(v[0], v[1])); g.closePath();
    g.strokeStyle = col; g.lineWidth = 3 * devicePixelRatio; g.stroke(); g.lineWidth = 1 * devicePixelRatio;
  };
  draw(t.start.left_patch, "#bbb");
  t.patches.forEach((p, k) => draw(p, slopeColour(p, k < locked ? 0.5 : 0.95)));
  const lp = lastPlan();
  if (lp) {
    g.setLineDash([4 * devicePixelRatio, 4 * devicePixelRatio]);
    g.strokeStyle = "#888";
    g.beginPath();
    lp.plan.knots.forEach((k, i) => i ? g.lineTo(X(k.com[0]), Z(k.com[2])) : g.moveTo(X(k.com[0]), Z(k.com[2])));
    g.stroke();
    g.setLineDash([]);
  }
  const pts = executedCom();
  if (pts.length) {
    g.strokeStyle = "#2a6fdb"; g.lineWidth = 2.5 * devicePixelRatio;
    g.beginPath(); pts.forEach((p, i) => i ? g.lineTo(X(p[0]), Z(p[2])) : g.moveTo(X(p[0]), Z(p[2]))); g.stroke();
    g.lineWidth = 1 * devicePixelRatio;
  }
  for (const c of ui.cycles) {
    if (!c.converged) continue;
    const l = c.plan.landings[0];
    g.fillStyle = c.swing === "left" ? "#1f5fbf" : "#d9731a";
    g.beginPath(); g.arc(X(l[0]), Z(l[2]), 4 * devicePixelRatio, 0, 2 * Math.PI); g.fill();
  }
}

function drawBars() {
  const c = $("bars"), g = fitCanvas(c);
  const W = c.width, H = c.height, d = devicePixelRatio;
  const cs = ui.cycles;
  g.font = `${10 * d}px sans-serif`;
  if (!cs.length) { g.fillStyle = "#888"; g.fillText("no cycle planned yet", 10 * d, 20 * d); return; }
  let tmax = 0.05;
  for (const cy of cs) tmax = Math.max(tmax, cy.compute_s, cy.budget_s || 0);
  tmax *= 1.1;
  const left = 40 * d, bottom = 18 * d, top = 8 * d;
  const ph = H - bottom - top, pw = W - left - 10 * d;
  const bw = Math.min(40 * d, pw / cs.length);
  const Yt = (v) => top + ph - (v / tmax) * ph;
  g.strokeStyle = "#ccc"; g.fillStyle = "#555";
  for (let i = 0; i <= 4; i++) {
    const v = (tmax * i) / 4;
    g.beginPath(); g.moveTo(left, Yt(v)); g.lineTo(W, Yt(v)); g.stroke();
    g.fillText(v.toFixed(2) + " s", 2 * d, Yt(v) + 3 * d);
  }
  cs.forEach((cy, i) => {
    const x = left + i * bw;
    const over = cy.online === false;
    g.fillStyle = !cy.converged ? "#999" : cy.online == null ? "#9db7d9" : over ? "#e53935" : "#43a047";
    g.fillRect(x + bw * 0.15, Yt(cy.compute_s), bw * 0.7, top + ph - Yt(cy.compute_s));
    if (cy.budget_s != null) {
      g.strokeStyle = "#111"; g.lineWidth = 2 * d;
      g.beginPath(); g.moveTo(x + bw * 0.05, Yt(cy.budget_s)); g.lineTo(x + bw * 0.95, Yt(cy.budget_s)); g.stroke();
      g.lineWidth = 1 * d;
    }
    if (over) { g.fillStyle = "#e53935"; g.fillText("!", x + bw * 0.45, Yt(cy.compute_s) - 3 * d); }
    if (cs.length <= 40 || i % 5 === 0) { g.fillStyle = "#555"; g.fillText(String(cy.index), x + bw * 0.35, H - 5 * d); }
  });
  g.fillStyle = "#555";
  g.fillText("bars: computation time (green online, red over budget, blue unscored, grey failed); black line: budget", left + 6 * d, top + 10 * d);
}

function updateTable() {
  const tb = $("cycleTable").tBodies[0];
  tb.innerHTML = "";
  for (const c of ui.cycles.slice().reverse()) {
    const tr = document.createElement("tr");
    const l = c.plan.landings[0];
    const cells = [c.index, c.status, c.iterations, c.compute_s.toFixed(3), c.budget_s == null ? "—" : c.budget_s.toFixed(3),
      c.online == null ? "—" : c.online ? "yes" : "NO", c.motion_s.toFixed(2), c.converged ? `(${l[0].toFixed(2)}, ${l[1].toFixed(2)}, ${l[2].toFixed(2)})` : "—"];
    cells.forEach((v, i) => {
      const td = document.createElement("td");
      td.textContent = v;
      if (i === 5 && c.online === false) td.className = "over";
      if (i === 1 && !c.converged) td.className = "fail";
      tr.appendChild(td);
    });
    tb.appendChild(tr);
  }
}

function updateStatus() {
  const s = ui.state;
  if (!s) { $("status").textContent = "—"; return; }
  const conv = ui.cycles.filter((c) => c.converged).length;
  const over = ui.cycles.filter((c) => c.online === false).length;
  const total = ui.cycles.reduce((a, c) => a + c.compute_s, 0);
  $("status").textContent = `next cycle ${s.cycle} of ${ui.config ? ui.config.cycles : "?"}` +
    (s.done ? " (episode over)" : "") + (s.stepping ? " · planning…" : "") + (ui.running ? " · running" : "") +
    ` · ${conv} converged, ${over} over budget, ${total.toFixed(2)} s computing`;
}

function updateSessionInfo() {
  $("sessinfo").textContent = ui.session ? `session ${ui.session} · ${ui.terrain ? ui.terrain.name : ""} · ${methodName(ui.config)}` : "no session";
}

function updateButtons() {
  const inS = !!ui.session;
  $("btnRun").disabled = !inS || ui.running;
  $("btnStop").disabled = !inS || !ui.running;
  $("btnReset").disabled = !inS;
  $("btnSave").disabled = !inS;
  $("btnSaveAs").disabled = !inS;
}

function updatePatchEditor() {
  const k = ui.selected;
  if (k === null || !ui.terrain || !ui.terrain.patches[k]) { $("patchIdx").textContent = "(click one)"; return; }
  const p = ui.terrain.patches[k];
  const [kind, a] = tiltOf(p);
  $("patchIdx").textContent = `${k} · slope ${(slope(p) * 180 / Math.PI).toFixed(1)}°` + (ui.state && k < ui.state.locked ? " · fixed (stepped on)" : "");
  if (kind) $("tiltKind").value = kind;
  $("tiltDeg").value = (a * 180 / Math.PI).toFixed(2);
  $("verts").value = "[" + p.map((v) => "[" + v.map((x) => +x.toFixed(6)).join(", ") + "]").join(",\n ") + "]";
}

function onTopClick(ev) {
  if (!ui.terrain || !topXf) return;
  const r = $("top").getBoundingClientRect();
  const px = (ev.clientX - r.left) * devicePixelRatio, py = (ev.clientY - r.top) * devicePixelRatio;
  const x = topXf.x0 + (px - topXf.ox) / topXf.s, y = (topXf.oy - py) / topXf.s;
  const inside = (p) => {
    // counter-clockwise convex polygon: inside if left of every edge
    for (let i = 0; i < 4; i++) {
      const a = p[i], b = p[(i + 1) % 4];
      if ((b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0]) < 0) return false;
    }
    return true;
  };
  const k = ui.terrain.patches.findIndex(inside);
  ui.selected = k >= 0 ? k : null;
  updatePatchEditor();
  draw();
}

function draw() { drawTop(); drawSide(); drawBars(); }

function refreshAll() {
  draw();
  updateTable();
  updateStatus();
  updateSessionInfo();
  updateButtons();
  updatePatchEditor();
}

// ---------- start ----------
bind();
$("method").onchange(); // LG-RHP's fields for the default method
refreshAll();
loadHealth().catch(() => {});
loadTerrains().catch(() => {});
connect();
