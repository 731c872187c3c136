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
  terrainId: null,    // the saved terrain the session was opened on
  saveId: null,       // the saved terrain "Save" writes: terrainId, or the last "Save as new"
  terrains: [],       // GET /api/terrains
  undo: [],           // inverse edits of the session's edits, the last one last
  episodeId: null,    // the session's episode as stored (GET /api/episodes/{id})
  busy: null,         // { what: "step" | "run", since: ms, stopping }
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
// A message with "what: " before it, unless it starts so already (no "edit: edit: ...").
function prefixed(what, msg) {
  if (!what || msg.startsWith(what + ":")) return msg;
  return `${what}: ${msg}`;
}
// An error already shown to the person (api() shows its own): guard() does not show it again.
class Shown extends Error {}
// An event handler whose failures are shown, never left as uncaught promise errors.
function guard(f) {
  return (...args) => {
    try {
      const r = f(...args);
      if (r && r.catch) r.catch((e) => { if (!(e instanceof Shown)) showError(String(e.message || e)); });
    } catch (e) {
      if (!(e instanceof Shown)) showError(String(e.message || e));
    }
  };
}
// The number in input `id`; an empty or non-numeric field is an error naming it (never 0).
function num(id, what, opts) {
  const el = $(id), raw = el.value.trim(), o = opts || {};
  if (raw === "") throw new Error(`${what}: the field is empty: give a number`);
  const v = Number(raw);
  if (!Number.isFinite(v) || el.validity.badInput) throw new Error(`${what}: \`${raw}\` is not a number`);
  if (o.int && !Number.isInteger(v)) throw new Error(`${what}: ${v} is not a whole number`);
  if (o.min !== undefined && v < o.min) throw new Error(`${what}: ${v} is below ${o.min}`);
  if (o.max !== undefined && v > o.max) throw new Error(`${what}: ${v} is above ${o.max}`);
  return v;
}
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
    throw new Shown(String(e));
  }
  const text = await resp.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch (_) { data = text; }
  if (!resp.ok) {
    const msg = data && data.error ? data.error : `${resp.status} ${resp.statusText}`;
    showError(`${method} ${path}: ${msg}`);
    throw new Shown(msg);
  }
  return data;
}

// a URL of this page or the server with the page's token (for links the browser follows)
function withToken(path) {
  return token ? `${path}${path.includes("?") ? "&" : "?"}token=${encodeURIComponent(token)}` : path;
}
// the session id in the page's URL: a reload joins it again
function setUrlSession(id) {
  const q = new URLSearchParams(location.search);
  if (id) q.set("session", id); else q.delete("session");
  const qs = q.toString();
  history.replaceState(null, "", location.pathname + (qs ? "?" + qs : ""));
}

async function loadTerrains(selectId) {
  const data = await api("GET", "/api/terrains");
  const sel = $("terrainSel");
  const prev = selectId ?? sel.value;
  sel.innerHTML = "";
  ui.terrains = data.terrains;
  for (const t of data.terrains) {
    const o = document.createElement("option");
    o.value = t.id;
    o.textContent = `${t.id}: ${t.name} (${t.patches} patches${t.demo ? ", demo" : ""})`;
    o.title = t.name;
    sel.appendChild(o);
  }
  if (prev && [...sel.options].some((o) => o.value == prev)) sel.value = prev;
  updateButtons();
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
  if (ui.config) showSettings(ui.config); // the oracle of a session joined before the list came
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
      // ?session=ID joins that session (a link to share a session, or a reloaded page)
      const want = ui.rejoin || new URLSearchParams(location.search).get("session");
      if (want) send("join", { session: want, req: "rejoin" });
      break;
    }
    case "session":
      // "Save" keeps writing the terrain last saved as new, unless this is another session
      if (m.reason !== "reset" || m.session !== ui.session) { ui.saveId = m.terrain_id; ui.undo = []; }
      ui.session = m.session;
      ui.terrain = m.terrain;
      ui.terrainId = m.terrain_id;
      ui.episodeId = m.episode_id ?? null;
      ui.busy = m.state.running ? { what: "run", since: performance.now() }
        : m.state.stepping ? { what: "step", since: performance.now() } : null;
      setUrlSession(m.session);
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
    case "terrain": {
      const inv = inverse(m.edit, ui.terrain);
      if (inv && !(typeof m.req === "string" && m.req.startsWith("undo"))) ui.undo.push(inv);
      if (ui.undo.length > 50) ui.undo.shift();
      ui.terrain = m.terrain;
      log(`terrain edited (${m.edit.op} ${m.edit.patch ?? m.edit.index}), revision ${m.revision}`);
      if (ui.selected !== null && ui.selected >= ui.terrain.patches.length) ui.selected = null;
      refreshAll();
      warnImpossible(m.impossible_steps);
      break;
    }
    case "cycle": {
      const c = m.cycle;
      ui.cycles.push(c);
      ui.state = m.state;
      if (m.episode_id != null) ui.episodeId = m.episode_id;
      if (ui.busy && ui.busy.what === "step") ui.busy = null;
      const b = c.budget_s == null ? "not scored" : `budget ${c.budget_s.toFixed(3)} s, ${c.online ? "online" : "OVER BUDGET"}`;
      log(`cycle ${c.index}: ${c.status} in ${c.iterations} it, ${c.compute_s.toFixed(3)} s, ${b}`);
      if (!c.converged) showError(failureText(c));
      if (m.done) log("the episode is over");
      refreshAll();
      break;
    }
    case "run_started":
      ui.running = true;
      ui.busy = { what: "run", since: performance.now(), cycles: m.cycles };
      log(`run of ${m.cycles} cycles started`);
      updateButtons();
      updateStatus();
      break;
    case "run_end":
      ui.running = false;
      ui.busy = null;
      if (m.state) ui.state = m.state;
      log(`run ended: ${m.reason}, ${m.cycles_run} cycles` + (m.message ? ` (${m.message})` : ""));
      if (m.reason === "error" && m.message) showError(prefixed("run", m.message));
      updateButtons();
      updateStatus();
      break;
    case "error":
      if (m.request === "step" && ui.busy && ui.busy.what === "step") ui.busy = null;
      if (m.request === "stop" && ui.busy) ui.busy.stopping = false;
      // a session in the URL that has closed meanwhile: start afresh
      if (m.req === "rejoin") { setUrlSession(null); ui.rejoin = null; }
      showError(prefixed(m.request, m.message));
      updateButtons();
      updateStatus();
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
  const parts = [m.oracle];
  if (cfg.viability != null) parts.push(`viability ${cfg.viability} s`);
  if (cfg.phase_limits) parts.push("phase limits");
  if (cfg.rescue != null) parts.push(`rescue n = ${cfg.rescue}`); else if (cfg.rescue_auto) parts.push("rescue");
  if (cfg.viability == null && !cfg.phase_limits && cfg.rescue == null && !cfg.rescue_auto) parts.push("the authors'");
  return `lg-rhp (${parts.join(", ")})`;
}

// why a cycle failed: its status, the most violated constraint and every solver attempt
function failureText(c) {
  const w = c.worst_constraint;
  const worst = w ? `worst constraint ${w.name} violated by ${Number(w.violation).toExponential(2)}` : "no constraint reported";
  const att = (c.attempts || []).map((a) => `${a.start}: ${a.status} in ${a.iterations} it`).join("; ");
  return `cycle ${c.index} did not converge (${c.status}): ${worst}; attempts: ${att || "none recorded"}. ` +
    "The episode ends (its last plan is drawn in magenta); reset to start again";
}

// the edit that undoes `e` on terrain `prev` (the terrain before it)
function inverse(e, prev) {
  if (!prev || !e) return null;
  switch (e.op) {
    case "move": case "tilt": case "set_vertices":
      return prev.patches[e.patch] ? { op: "set_vertices", patch: e.patch, vertices: prev.patches[e.patch] } : null;
    case "insert": return { op: "delete", patch: e.index };
    case "delete": return prev.patches[e.patch] ? { op: "insert", index: e.patch, vertices: prev.patches[e.patch] } : null;
    default: return null;
  }
}

// ---------- settings and actions ----------
function settings() {
  const s = {
    method: $("method").value,
    cycles: num("cycles", "cycles", { int: true, min: 1 }),
    budget_scale: num("budgetScale", "budget ×"),
    preset: $("preset").value,
  };
  if (s.method === "long") s.lookahead = num("lookahead", "lookahead", { int: true, min: 1 });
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

// the controls show the session's settings (for a client that joined it); a long-horizon
// session leaves LG-RHP's check boxes as they were, for the next LG-RHP session
function showSettings(cfg) {
  const m = cfg.method;
  $("method").value = m.kind;
  if (m.kind === "long") $("lookahead").value = m.lookahead;
  else {
    if ([...$("oracle").options].some((o) => o.value === m.oracle)) $("oracle").value = m.oracle;
    $("viability").checked = cfg.viability != null;
    $("rescue").checked = cfg.rescue != null || !!cfg.rescue_auto;
  }
  $("deadline").checked = !!cfg.deadline;
  $("method").onchange();
  $("cycles").value = cfg.cycles;
  $("budgetScale").value = cfg.budget_scale;
  $("preset").value = cfg.preset;
}

function openSession() {
  const id = Number($("terrainSel").value);
  if (!id) { showError("pick a saved terrain first"); return false; }
  const s = settings();
  ui.selected = null;
  send("create", Object.assign({ terrain_id: id }, s));
  return true;
}

function edit(e) {
  if (!ui.session) { showError("open a session first: edits go through it"); return; }
  send("edit", { edit: e });
}

function step() {
  if (ui.busy) return;
  ui.busy = { what: "step", since: performance.now() };
  send("step");
  updateButtons();
  updateStatus();
}

// "Save": the terrain shown, to the saved terrain it came from (or was last saved as); a
// shipped demo terrain only after the person confirms
async function save() {
  if (!ui.terrain) { showError("no session terrain to save"); return; }
  const id = ui.saveId;
  if (!id) { showError("this terrain is not saved yet: use Save as new"); return; }
  const t = ui.terrains.find((x) => x.id === id);
  if (t && t.demo && !confirm(`terrain ${id} (${t.name}) is a shipped demo terrain: overwrite it with the edited one?`)) {
    log(`not saved: demo terrain ${id} kept`);
    return;
  }
  // under the saved terrain's name (the session's file keeps the name it was opened with)
  await api("PUT", `/api/terrains/${id}`, Object.assign({}, ui.terrain, t ? { name: t.name } : {}));
  log(`saved terrain ${id}`);
  await loadTerrains(id);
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
  const on = (id, f) => { $(id).onclick = guard(f); };
  on("btnOpen", openSession);
  on("btnRefresh", () => loadTerrains());
  on("btnDelTerrain", async () => {
    const id = $("terrainSel").value;
    if (!id || !confirm(`delete saved terrain ${id}?`)) return;
    await api("DELETE", `/api/terrains/${id}`);
    await loadTerrains();
  });
  $("genKind").onchange = () => { $("genSteps").value = $("genKind").value === "large-slope" ? 12 : 40; };
  on("btnGenerate", async () => {
    const t = await api("POST", "/api/terrains/generate", {
      kind: $("genKind").value, seed: num("genSeed", "seed", { int: true, min: 0 }), steps: num("genSteps", "steps", { int: true, min: 1 }),
    });
    log(`generated ${t.name} (id ${t.id})`);
    await loadTerrains(t.id);
  });
  on("btnSave", save);
  on("btnSaveAs", async () => {
    if (!ui.terrain) { showError("no session terrain to save"); return; }
    const name = prompt("name of the new terrain (at most 80 characters)", ui.terrain.name + "-edited");
    if (!name) return;
    const r = await api("POST", "/api/terrains", Object.assign({}, ui.terrain, { name }));
    log(`saved as terrain ${r.id}`);
    ui.saveId = r.id; // "Save" now writes this one
    await loadTerrains(r.id);
  });
  on("btnStep", () => {
    if (ui.session) { step(); return; }
    if (openSession()) setTimeout(guard(step), 300);
  });
  on("btnRun", () => send("run", { cycles: num("runN", "cycles to run", { int: true, min: 1 }) }));
  on("btnStop", () => {
    if (ui.busy) ui.busy.stopping = true;
    send("stop");
    updateButtons();
    updateStatus();
  });
  on("btnReset", () => send("reset", settings()));
  on("btnJoin", () => {
    const id = $("joinId").value.trim();
    if (id) send("join", { session: id });
  });
  on("btnUndo", () => {
    const e = ui.undo.pop();
    if (!e) { showError("undo: no edit to undo"); return; }
    if (!ui.session) { showError("open a session first: edits go through it"); return; }
    send("edit", { edit: e, req: "undo-" + (++ui.reqNo) });
    updateButtons();
  });
  on("btnTilt", () => {
    const k = selectedOrError();
    if (k === null) return;
    const deg = num("tiltDeg", "angle°", { min: 0, max: 80 });
    edit({ op: "tilt", patch: k, kind: $("tiltKind").value, angle: deg * Math.PI / 180 });
  });
  on("btnMove", () => {
    const k = selectedOrError();
    if (k === null) return;
    edit({ op: "move", patch: k, offset: [num("dx", "move dx"), num("dy", "move dy"), num("dz", "move dz")] });
  });
  on("btnVerts", () => {
    const k = selectedOrError();
    if (k === null) return;
    let v;
    try { v = JSON.parse($("verts").value); } catch (e) { showError("vertices: not JSON: " + e.message); return; }
    edit({ op: "set_vertices", patch: k, vertices: v });
  });
  on("btnInsert", () => {
    const k = selectedOrError();
    if (k === null) return;
    edit({ op: "insert", index: k + 1 });
  });
  on("btnDelete", () => {
    const k = selectedOrError();
    if (k === null) return;
    edit({ op: "delete", patch: k });
  });
  for (const id of ["win", "follow", "x0"]) $(id).oninput = draw;
  $("top").onclick = onTopClick;
  window.onresize = draw;
  // the elapsed time of a step or run in the status line
  setInterval(() => { if (ui.busy) updateStatus(); }, 200);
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
// sizes the canvas to its CSS width (and `hcss` CSS pixels high, if given); its context, cleared
function fitCanvas(c, hcss) {
  const w = c.clientWidth;
  if (!c.getAttribute("height-css")) c.setAttribute("height-css", c.height);
  const h = hcss || Number(c.getAttribute("height-css"));
  if (hcss) c.style.height = `${hcss}px`;
  if (w && (c.width !== Math.round(w * devicePixelRatio) || c.height !== Math.round(h * devicePixelRatio))) {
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
// the last cycle if it failed (its plan, the solver's last iterate, is drawn in magenta)
function failedPlan() {
  const c = ui.cycles[ui.cycles.length - 1];
  return c && !c.converged && c.plan && c.plan.knots && c.plan.knots.length ? c : null;
}
const FAILED = "#d81b60";

// tick values every "nice" step (0.05, 0.1, 0.2, 0.25, 0.5, 1, 2, 5, ... m) within [a, b]
function ticks(a, b, want) {
  const raw = (b - a) / want;
  const steps = [0.05, 0.1, 0.2, 0.25, 0.5, 1, 2, 5, 10, 20, 50, 100];
  const st = steps.find((x) => x >= raw) || steps[steps.length - 1];
  const out = [];
  for (let v = Math.ceil(a / st - 1e-9) * st; v <= b + 1e-9; v += st) out.push(+v.toFixed(6));
  return out;
}
// an axis along the bottom (horizontal: values by X) or the left edge (by Y), labelled in metres
function axis(g, W, H, horizontal, vals, at, name) {
  const d = devicePixelRatio;
  g.save();
  g.strokeStyle = "#888"; g.fillStyle = "#555"; g.lineWidth = 1 * d;
  g.font = `${10 * d}px sans-serif`;
  for (const v of vals) {
    const p = at(v);
    g.beginPath();
    if (horizontal) { g.moveTo(p, H); g.lineTo(p, H - 6 * d); } else { g.moveTo(0, p); g.lineTo(6 * d, p); }
    g.stroke();
    const label = String(+v.toFixed(2));
    if (horizontal) g.fillText(label, p + 2 * d, H - 8 * d); else g.fillText(label, 8 * d, p + 3 * d);
  }
  if (horizontal) g.fillText(name, W - 40 * d, H - 8 * d); else g.fillText(name, 8 * d, 12 * d);
  g.restore();
}

let topXf = null, sideXf = null;

function drawTop() {
  const c = $("top");
  const [x0, x1] = xWindow();
  const t = ui.terrain;
  // the window's x fills the width (a 3 m window draws larger than a 5 m one); the height
  // follows, 200..520 px, showing as much of the terrain's y as fits
  let yabs = 0.6;
  if (t) for (const p of t.patches) for (const v of p) if (v[0] >= x0 && v[0] <= x1) yabs = Math.max(yabs, Math.abs(v[1]) + 0.05);
  const sCss = (c.clientWidth || 1000) / (x1 - x0);
  const g = fitCanvas(c, Math.round(Math.min(520, Math.max(200, 2 * yabs * sCss))));
  const W = c.width, H = c.height;
  const s = W / (x1 - x0);
  const ox = 0, oy = H / 2;
  const X = (x) => ox + (x - x0) * s, Y = (y) => oy - y * s;
  topXf = { X, Y, s, x0, x1, ox, oy, ticks: { x: [], y: [] } };
  g.lineWidth = 1 * devicePixelRatio;
  if (!t) { g.fillStyle = "#888"; g.font = `${14 * devicePixelRatio}px sans-serif`; g.fillText("open a session on a terrain (left)", 20, 30); return; }
  topXf.ticks.x = ticks(x0, x1, 8);
  topXf.ticks.y = ticks(-oy / s, oy / s, 6);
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
  // a failed cycle's plan (the solver's last iterate)
  const fp = failedPlan();
  if (fp) {
    g.strokeStyle = FAILED; g.lineWidth = 2 * devicePixelRatio;
    g.setLineDash([6 * devicePixelRatio, 3 * devicePixelRatio]);
    g.beginPath();
    fp.plan.knots.forEach((k, i) => i ? g.lineTo(X(k.com[0]), Y(k.com[1])) : g.moveTo(X(k.com[0]), Y(k.com[1])));
    g.stroke();
    g.setLineDash([]);
    for (const l of fp.plan.landings || []) { g.beginPath(); g.arc(X(l[0]), Y(l[1]), 5 * devicePixelRatio, 0, 2 * Math.PI); g.stroke(); }
    g.lineWidth = 1 * devicePixelRatio;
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
  axis(g, W, H, true, topXf.ticks.x, X, "x (m)");
  axis(g, W, H, false, topXf.ticks.y, Y, "y (m)");
}

// the outline of a patch seen from the side: the convex hull of its vertices in (x, z), so a
// patch tilted sideways is a band, not crossed edges
function sideOutline(p) {
  const pts = p.map((v) => [v[0], v[2]]).sort((a, b) => a[0] - b[0] || a[1] - b[1]);
  const cr = (o, a, b) => (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
  const half = (list) => {
    const h = [];
    for (const q of list) {
      while (h.length >= 2 && cr(h[h.length - 2], h[h.length - 1], q) <= 1e-12) h.pop();
      h.push(q);
    }
    h.pop();
    return h;
  };
  const hull = half(pts).concat(half(pts.slice().reverse()));
  return hull.length ? hull : [pts[0]];
}

function drawSide() {
  const c = $("side"), g = fitCanvas(c);
  const W = c.width, H = c.height;
  const t = ui.terrain;
  sideXf = null;
  if (!t) return;
  // the same x as the top view; z fitted to the height: from the lowest patch in the window
  // to above the CoM, at most 4 times x's scale
  const X = topXf.X, s = topXf.s;
  let zlo = 0, zhi = 0;
  for (const p of [t.start.left_patch, t.start.right_patch, ...t.patches]) {
    for (const v of p) if (v[0] >= topXf.x0 - 0.3 && v[0] <= topXf.x1 + 0.3) { zlo = Math.min(zlo, v[2]); zhi = Math.max(zhi, v[2]); }
  }
  const comZ = ui.state && ui.state.com ? ui.state.com[2] : t.start.com[2];
  const zmin = zlo - 0.1, zmax = Math.max(zhi, comZ) + 0.25;
  const sz = Math.min(H / (zmax - zmin), 4 * s);
  const Z = (z) => H - 14 * devicePixelRatio - (z - zmin) * sz;
  const ratio = sz / s;
  sideXf = { Z, sz, ratio, outlines: [], ticks: { x: topXf.ticks.x, z: ticks(zmin, zmin + (H - 14 * devicePixelRatio) / sz, 4) } };
  $("sideTitle").textContent = "Side view (x, z; " + (Math.abs(ratio - 1) < 0.02 ? "z at the same scale as x)"
    : ratio > 1 ? `z exaggerated ×${ratio.toFixed(1)})` : `z compressed ×${ratio.toFixed(2)})`);
  g.strokeStyle = "#eee";
  g.beginPath(); g.moveTo(0, Z(0)); g.lineTo(W, Z(0)); g.stroke();
  const locked = ui.state ? ui.state.locked : 0;
  const draw = (p, col, what) => {
    const q = sideOutline(p).map((v) => [X(v[0]), Z(v[1])]);
    sideXf.outlines.push({ what, points: q });
    g.beginPath(); q.forEach((v, i) => i ? g.lineTo(v[0], v[1]) : g.moveTo(v[0], v[1])); g.closePath();
    g.fillStyle = col; g.fill();
    g.strokeStyle = col; g.lineWidth = 3 * devicePixelRatio; g.stroke(); g.lineWidth = 1 * devicePixelRatio;
  };
  draw(t.start.left_patch, "#bbb", "start left");
  draw(t.start.right_patch, "#bbb", "start right");
  t.patches.forEach((p, k) => draw(p, slopeColour(p, k < locked ? 0.5 : 0.95), `patch ${k}`));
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
  const fp = failedPlan();
  if (fp) {
    g.strokeStyle = FAILED; g.lineWidth = 2 * devicePixelRatio;
    g.setLineDash([6 * devicePixelRatio, 3 * devicePixelRatio]);
    g.beginPath();
    fp.plan.knots.forEach((k, i) => i ? g.lineTo(X(k.com[0]), Z(k.com[2])) : g.moveTo(X(k.com[0]), Z(k.com[2])));
    g.stroke();
    g.setLineDash([]);
    g.lineWidth = 1 * devicePixelRatio;
  }
  axis(g, W, H, true, sideXf.ticks.x, X, "x (m)");
  axis(g, W, H, false, sideXf.ticks.z, Z, "z (m)");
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
  // the busy state: what is being done, for how long
  const b = ui.busy;
  let busy = "";
  if (b) {
    const el = ((performance.now() - b.since) / 1000).toFixed(1);
    busy = b.stopping ? ` · stopping… (${el} s)` : b.what === "run" ? ` · running${b.cycles ? ` ${b.cycles} cycles` : ""}… ${el} s` : ` · planning cycle ${s.cycle}… ${el} s`;
  }
  $("status").textContent = `next cycle ${s.cycle} of ${ui.config ? ui.config.cycles : "?"}` +
    (s.done ? " (episode over)" : "") + busy +
    ` · ${conv} converged, ${over} over budget, ${total.toFixed(2)} s computing`;
  $("status").classList.toggle("busy", !!b);
}

function updateSessionInfo() {
  const text = ui.session ? `session ${ui.session} · ${ui.terrain ? ui.terrain.name : ""} · ${methodName(ui.config)}` : "no session";
  $("sessinfo").textContent = text;
  $("sessinfo").title = text;
  const a = $("recordLink");
  a.hidden = ui.episodeId == null;
  if (ui.episodeId != null) {
    a.href = withToken(`/api/episodes/${ui.episodeId}`);
    a.download = `episode-${ui.episodeId}.json`;
    a.textContent = `stored as episode ${ui.episodeId} (download)`;
  }
}

function updateButtons() {
  const inS = !!ui.session;
  $("btnStep").disabled = !!ui.busy || ui.running;
  $("btnRun").disabled = !inS || ui.running || !!ui.busy;
  $("btnStop").disabled = !inS || !ui.running || !!(ui.busy && ui.busy.stopping);
  $("btnReset").disabled = !inS;
  $("btnSave").disabled = !inS || !ui.saveId;
  $("btnSaveAs").disabled = !inS;
  $("btnUndo").disabled = !inS || !ui.undo.length;
  const t = ui.terrains.find((x) => x.id === ui.saveId);
  $("btnSave").title = ui.saveId ? `save the terrain shown over saved terrain ${ui.saveId}${t ? ` (${t.name}${t.demo ? ", a demo: asks first" : ""})` : ""}` : "not saved yet: use Save as new";
}

function updatePatchEditor() {
  const k = ui.selected;
  if (k === null || !ui.terrain || !ui.terrain.patches[k]) {
    // nothing selected: nothing shown to edit
    $("patchIdx").textContent = "(click one)";
    $("tiltDeg").value = "";
    $("verts").value = "";
    return;
  }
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
