// cerebra gateway page: live camera (MJPEG), lidar plot and status (SSE), instructions and stop (fetch);
// the arm's cameras and state in arm.js.
// Plain JS, no build step, nothing loaded from the internet.
"use strict";

const $ = (id) => document.getElementById(id);
const state = { robot: null, base: "", token: localStorage.getItem("cerebraToken") || "", events: null,
                scan: null, status: null, camRetry: null };

// The robot base's footprint (robot frame) and hard-avoid distance come from GET /robots ("base",
// from cerebra.common.robot); until it answers nothing of the robot is drawn.
const base = { footprint: null, hard_avoid_m: 0 };
const FRONT_DEG = 15;

function authHeaders() {
  return state.token ? { Authorization: "Bearer " + state.token } : {};
}
function withToken(url) {
  return state.token ? url + (url.includes("?") ? "&" : "?") + "token=" + encodeURIComponent(state.token) : url;
}
function fmt(x, digits, unit) {
  return x === null || x === undefined ? "—" : Number(x).toFixed(digits) + (unit || "");
}

function showBanner(text) {
  const b = $("banner");
  b.textContent = text || "";
  b.hidden = !text;
}

const upstreamDown = {};
function setUpstream(name, ok, detail) {
  if (ok) delete upstreamDown[name]; else upstreamDown[name] = detail || name + " unreachable";
  showBanner(Object.values(upstreamDown).join(" · "));
  if (name === "sim" && !ok) $("cam-overlay").textContent = "sim unreachable";
}

// ------------------------------------------------------------------ status
function renderStatus(s) {
  state.status = s;
  $("st-instruction").textContent = s.instruction || "(none — robot stopped)";
  renderTask(s.task);
  const src = $("st-source");
  src.textContent = s.source.replace("_", " ");
  src.className = "source " + s.source;
  $("st-twist").textContent = `lin ${fmt(s.last_twist.linear_x, 2, " m/s")} · ang ${fmt(s.last_twist.angular_z, 2, " rad/s")}`;
  $("st-latency").textContent = fmt(s.brain_latency_ms, 0, " ms") +
    ` (${s.brain_requests} requests, ${s.brain_failures} failed)`;
  $("st-age").textContent = s.brain_action_age_s === null ? "no brain action in use" : fmt(s.brain_action_age_s, 1, " s") +
    (s.queued_actions ? ` · ${s.queued_actions} queued` : "");
  renderOutcomes(s.brain_outcomes || {});
  $("st-model").textContent = s.brain_model || "—";
  $("st-brain-error").textContent = s.last_brain_error || "—";
  const l = s.lidar;
  $("st-lidar").textContent = `front ${fmt(l.front_min_m, 2, " m")} · left ${fmt(l.left_min_m, 2, " m")} · ` +
    `right ${fmt(l.right_min_m, 2, " m")}` + (l.obstacle_front ? " · OBSTACLE AHEAD" : "");
  $("st-loop").textContent = `${fmt(s.loop.control_hz, 1, " Hz")} · compute ${fmt(s.loop.last_compute_ms, 1, " ms")} · ` +
    `${s.loop.overruns} overruns / ${s.loop.ticks} ticks` + (s.lockstep ? " · lockstep" : "");
  $("st-sim").textContent = (s.sim_connected ? "connected" : "NOT connected") +
    ` · t=${fmt(s.sim_time, 1, " s")} · obs age ${fmt(s.observation_age_s, 2, " s")}` +
    (s.episode_id ? ` · episode ${s.episode_id}` : "");
  document.body.dataset.source = s.source;
  armOnStatus(s);
}

// The current task (an instruction's lifecycle): state, text, elapsed time, why it ended; cancel while active.
function renderTask(t) {
  const st = $("task-state");
  st.textContent = t ? t.state : "no task yet";
  st.className = "task-state " + (t ? t.state : "none");
  $("task-text").textContent = t ? `"${t.text}" (id ${t.id})` : "";
  $("task-elapsed").textContent = t ? `${fmt(t.elapsed_s, 1, " s")}` +
    (t.time_limit_s ? ` of ${fmt(t.time_limit_s, 0, " s")}` : "") +
    (t.feedback && t.feedback.distance_m ? ` · ${fmt(t.feedback.distance_m, 2, " m")} driven` : "") : "";
  $("task-reason").textContent = t && t.reason ? `— ${t.reason}` + (t.done_by ? ` (${t.done_by.replace("_", " ")})` : "")
    : (t && t.feedback && t.feedback.brain_progress ? `— ${t.feedback.brain_progress}` : "");
  $("task-cancel").hidden = !(t && t.active);
}

// Brain requests by outcome ("ok", "timeout", "http_502", ...): every count, the failures marked.
function renderOutcomes(outcomes) {
  const dd = $("st-brain-outcomes");
  const names = Object.keys(outcomes).filter((k) => outcomes[k] > 0).sort((a, b) => outcomes[b] - outcomes[a]);
  if (!names.length) { dd.textContent = "—"; return; }
  dd.replaceChildren(...names.flatMap((k, i) => {
    const span = document.createElement("span");
    span.className = "outcome " + (k === "ok" ? "ok" : "failed");
    span.textContent = `${k.replace("_", " ")} ${outcomes[k]}`;
    return i ? [document.createTextNode(" · "), span] : [span];
  }));
}

function connectEvents() {
  if (state.events) state.events.close();
  const es = new EventSource(withToken(state.base + "/status/stream"));
  state.events = es;
  es.addEventListener("open", () => { $("conn").textContent = "live"; $("conn").className = "pill ok"; });
  es.addEventListener("error", () => { $("conn").textContent = "reconnecting…"; $("conn").className = "pill bad"; });
  es.addEventListener("status", (e) => renderStatus(JSON.parse(e.data)));
  es.addEventListener("scan", (e) => { state.scan = JSON.parse(e.data); drawLidar(); drawBrainMap(); armOnScan(); });
  es.addEventListener("upstream", (e) => { const u = JSON.parse(e.data); setUpstream(u.upstream, u.ok, u.detail); });
}

// ------------------------------------------------------------------ alerts (from Alertmanager, via GET /alerts)
const ALERTS_EVERY_MS = 5000;
function renderAlerts(alerts) {
  const list = $("alerts-list");
  list.replaceChildren(...alerts.map((a) => {
    const li = document.createElement("li");
    li.className = "alert";
    const sev = document.createElement("span");
    sev.className = "severity " + a.severity;
    sev.textContent = a.severity || "alert";
    const name = document.createElement("strong");
    name.className = "name";
    name.textContent = a.name;
    const summary = document.createElement("span");
    summary.className = "summary";
    summary.textContent = a.summary;
    const since = document.createElement("span");
    since.className = "since muted";
    since.textContent = "since " + new Date(a.since).toLocaleString();
    li.append(sev, name, summary, since);
    return li;
  }));
  $("alerts-none").hidden = alerts.length > 0;
  $("alerts-count").textContent = alerts.length ? `(${alerts.length} firing)` : "";
}
async function pollAlerts() {
  try {
    const resp = await fetch(withToken("/alerts"));
    if (resp.ok) renderAlerts((await resp.json()).alerts);
  } catch (_) { /* gateway restarting: keep the last list */ }
  setTimeout(pollAlerts, ALERTS_EVERY_MS);
}

// ------------------------------------------------------------------ camera
function startCamera() {
  const img = $("camera");
  clearTimeout(state.camRetry);
  img.onload = () => {
    img.style.visibility = "visible";
    $("cam-overlay").hidden = true;
    img.dataset.frames = String(Number(img.dataset.frames || 0) + 1);
    $("cam-info").textContent = `${img.naturalWidth}×${img.naturalHeight}`;
  };
  img.onerror = () => {
    img.style.visibility = "hidden";  // no broken-image icon
    $("cam-overlay").hidden = false;
    $("cam-overlay").textContent = "camera unavailable — retrying…";
    state.camRetry = setTimeout(startCamera, 2000);
  };
  img.src = withToken(state.base + "/camera.mjpeg") + (state.token ? "&" : "?") + "t=" + Date.now();
}
function stopCamera() {  // the arm shows its own cameras (arm.js)
  const img = $("camera");
  clearTimeout(state.camRetry);
  img.onload = null; img.onerror = null; img.removeAttribute("src");
}

// ------------------------------------------------------------------ lidar
function drawLidar() {
  const cv = $("lidar"), ctx = cv.getContext("2d");
  const W = cv.width, H = cv.height, cx = W / 2, cy = H / 2;
  const rmax = (state.scan && state.scan.scan.range_max) || 3.5;
  const k = (Math.min(W, H) / 2 - 10) / rmax;  // px per metre
  // robot frame (x forward, y left) -> screen (forward up, left left)
  const P = (x, y) => [cx - y * k, cy - x * k];
  ctx.clearRect(0, 0, W, H);
  ctx.strokeStyle = "#2b3340"; ctx.fillStyle = "#8b95a5"; ctx.font = "11px system-ui"; ctx.lineWidth = 1;
  for (let r = 1; r <= Math.floor(rmax); r++) {
    ctx.beginPath(); ctx.arc(cx, cy, r * k, 0, 2 * Math.PI); ctx.stroke();
    ctx.fillText(r + " m", cx + 3, cy - r * k + 12);
  }
  // front sector with the hard-avoid distance
  const a0 = -Math.PI / 2 - FRONT_DEG * Math.PI / 180, a1 = -Math.PI / 2 + FRONT_DEG * Math.PI / 180;
  ctx.fillStyle = "rgba(248, 81, 73, .12)";
  ctx.beginPath(); ctx.moveTo(cx, cy); ctx.arc(cx, cy, base.hard_avoid_m * k, a0, a1); ctx.closePath(); ctx.fill();
  // scan points
  if (state.scan) {
    const s = state.scan.scan;
    for (let i = 0; i < s.ranges.length; i++) {
      const r = s.ranges[i];
      if (r === null) continue;
      const a = s.angle_min + i * s.angle_increment;
      const [px, py] = P(r * Math.cos(a), r * Math.sin(a));
      const deg = ((a * 180 / Math.PI) % 360 + 360) % 360;
      const front = deg <= FRONT_DEG || deg >= 360 - FRONT_DEG;
      ctx.fillStyle = front && r < base.hard_avoid_m ? "#f85149" : "#58a6ff";
      ctx.fillRect(px - 1.5, py - 1.5, 3, 3);
    }
    const o = state.scan.odom;
    ctx.fillStyle = "#8b95a5";
    ctx.fillText(`odom x ${fmt(o.x, 2)} y ${fmt(o.y, 2)} yaw ${fmt(o.yaw, 2)} · v ${fmt(o.v, 2)} ω ${fmt(o.omega, 2)}`, 8, H - 8);
  }
  // robot footprint and heading
  const f = base.footprint;
  if (!f) return;
  const c = [P(f.x_max, f.y_max), P(f.x_max, f.y_min), P(f.x_min, f.y_min), P(f.x_min, f.y_max)];
  ctx.fillStyle = "rgba(63, 185, 80, .35)"; ctx.strokeStyle = "#3fb950"; ctx.lineWidth = 2;
  ctx.beginPath(); ctx.moveTo(...c[0]); c.slice(1).forEach((p) => ctx.lineTo(...p)); ctx.closePath(); ctx.fill(); ctx.stroke();
  ctx.beginPath(); ctx.moveTo(cx, cy); ctx.lineTo(...P(0.3, 0)); ctx.stroke();
}

// ------------------------------------------------------------------ brain map (GET /brain/debug)
// A mapping brain's debug object (docs/CONTRACTS.md): map PNG (8-bit grey, row 0 = lowest y; 0 occupied,
// 255 free, 128 unknown), path, target and pose, all in the odometry frame. The card is hidden without one.
const DEBUG_EVERY_MS = 1000;
const BRAIN_COLOURS = { path: "#e040fb", target: "#f2cc60", pose: "#3fb950", live: "#58a6ff" };
const MAP_PALETTE = { occupied: [201, 209, 217, 255], free: [36, 48, 66, 255], unknown: [0, 0, 0, 0] };
const brainView = { debug: null, mapKey: "", mapCanvas: null, toCanvas: null, polling: false, polls: 0 };

// The map PNG as a canvas in the page's palette (decoded once per new PNG).
function decodeMap(m) {
  return new Promise((resolve, reject) => {
    const img = new Image();
    img.onload = () => {
      const c = document.createElement("canvas");
      c.width = img.naturalWidth; c.height = img.naturalHeight;
      const cx = c.getContext("2d");
      cx.drawImage(img, 0, 0);
      const px = cx.getImageData(0, 0, c.width, c.height), d = px.data;
      let c0 = c.width, r0 = c.height, c1 = -1, r1 = -1;  // the known cells' bounding box (PNG columns/rows)
      for (let i = 0; i < d.length; i += 4) {
        const v = d[i], known = v < 64 || v > 192;
        d.set(v < 64 ? MAP_PALETTE.occupied : v > 192 ? MAP_PALETTE.free : MAP_PALETTE.unknown, i);
        if (known) {
          const col = (i / 4) % c.width, row = Math.floor(i / 4 / c.width);
          c0 = Math.min(c0, col); c1 = Math.max(c1, col); r0 = Math.min(r0, row); r1 = Math.max(r1, row);
        }
      }
      cx.putImageData(px, 0, 0);
      c.known = c1 >= 0 ? [c0, r0, c1 + 1, r1 + 1] : null;
      resolve(c);
    };
    img.onerror = () => reject(new Error("map PNG could not be decoded"));
    img.src = "data:image/png;base64," + m.png_b64;
  });
}

const isPoint = (p) => Array.isArray(p) && p.length >= 2 && p.every((v) => typeof v === "number");

// World (odometry frame) bounds to show: the explored part of the map and every point of the path, target
// and pose, with a margin (0.5 m, or 1 m around points alone).
function brainBounds(dbg) {
  const m = dbg.map, pts = [...(Array.isArray(dbg.path) ? dbg.path : []), dbg.target, dbg.pose].filter(isPoint);
  const known = m && m.resolution > 0 && brainView.mapCanvas && brainView.mapCanvas.known, pad = known ? 0.5 : 1;
  if (known) {
    const [c0, r0, c1, r1] = known;
    pts.push([m.origin_x + c0 * m.resolution, m.origin_y + r0 * m.resolution],
             [m.origin_x + c1 * m.resolution, m.origin_y + r1 * m.resolution]);
  }
  if (!pts.length) return [-2, -2, 2, 2];
  const xs = pts.map((p) => p[0]), ys = pts.map((p) => p[1]);
  return [Math.min(...xs) - pad, Math.min(...ys) - pad, Math.max(...xs) + pad, Math.max(...ys) + pad];
}

function drawBrainMap() {
  const dbg = brainView.debug;
  $("brain-card").hidden = !dbg;
  if (!dbg) return;
  const cv = $("brainmap"), ctx = cv.getContext("2d"), W = cv.width, H = cv.height;
  const [x0, y0, x1, y1] = brainBounds(dbg);
  const k = Math.min((W - 20) / Math.max(x1 - x0, 1e-6), (H - 20) / Math.max(y1 - y0, 1e-6));  // px per metre
  const left = (W - (x1 - x0) * k) / 2, bottom = H - (H - (y1 - y0) * k) / 2;
  const P = (x, y) => [left + (x - x0) * k, bottom - (y - y0) * k];  // odometry frame -> canvas (y up)
  brainView.toCanvas = P;
  ctx.clearRect(0, 0, W, H);
  const m = dbg.map;
  if (m && brainView.mapCanvas) {  // row 0 of the PNG is the lowest y: draw it flipped, origin lower-left
    ctx.save();
    ctx.imageSmoothingEnabled = false;
    ctx.translate(...P(m.origin_x, m.origin_y));
    ctx.scale(m.resolution * k, -m.resolution * k);
    ctx.drawImage(brainView.mapCanvas, 0, 0);
    ctx.restore();
  }
  const path = (Array.isArray(dbg.path) ? dbg.path : []).filter(isPoint);
  if (path.length > 1) {
    ctx.strokeStyle = BRAIN_COLOURS.path; ctx.lineWidth = 3; ctx.lineJoin = "round";
    ctx.beginPath(); ctx.moveTo(...P(...path[0])); path.slice(1).forEach((p) => ctx.lineTo(...P(p[0], p[1]))); ctx.stroke();
  }
  if (isPoint(dbg.target)) {
    const [tx, ty] = P(dbg.target[0], dbg.target[1]);
    ctx.strokeStyle = BRAIN_COLOURS.target; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.arc(tx, ty, 7, 0, 2 * Math.PI); ctx.moveTo(tx - 10, ty); ctx.lineTo(tx + 10, ty);
    ctx.moveTo(tx, ty - 10); ctx.lineTo(tx, ty + 10); ctx.stroke();
  }
  const o = state.scan && state.scan.odom;
  if (o && o.x !== null && o.y !== null) {  // where the robot is now (the same odometry frame)
    const [lx, ly] = P(o.x, o.y);
    ctx.fillStyle = BRAIN_COLOURS.live; ctx.beginPath(); ctx.arc(lx, ly, 4, 0, 2 * Math.PI); ctx.fill();
  }
  if (isPoint(dbg.pose)) {  // where the brain thought it was, and its heading
    const [x, y] = dbg.pose, yaw = typeof dbg.pose[2] === "number" ? dbg.pose[2] : 0;
    const tip = P(x + 0.3 * Math.cos(yaw), y + 0.3 * Math.sin(yaw));
    const l = P(x + 0.15 * Math.cos(yaw + 2.7), y + 0.15 * Math.sin(yaw + 2.7));
    const r = P(x + 0.15 * Math.cos(yaw - 2.7), y + 0.15 * Math.sin(yaw - 2.7));
    ctx.fillStyle = BRAIN_COLOURS.pose;
    ctx.beginPath(); ctx.moveTo(...tip); ctx.lineTo(...l); ctx.lineTo(...r); ctx.closePath(); ctx.fill();
  }
}

async function renderDebug(answer) {
  const dbg = answer && answer.debug;
  brainView.debug = dbg || null;
  $("brain-info").textContent = dbg ? `· ${dbg.mode || "?"} · ${(dbg.path || []).length} path points · ` +
    `t=${fmt(answer.sim_time, 1, " s")}` : "";
  const m = dbg && dbg.map;
  const key = m && typeof m.png_b64 === "string" ? m.png_b64 : "";
  if (key !== brainView.mapKey) {
    brainView.mapKey = key;
    brainView.mapCanvas = null;
    if (key) {
      try { brainView.mapCanvas = await decodeMap(m); } catch (_) { /* drawn without the map */ }
    }
  }
  drawBrainMap();
}

async function pollDebug() {
  try {
    const resp = await fetch(withToken(state.base + "/brain/debug"));
    await renderDebug(resp.ok ? await resp.json() : null);  // 404/503: hidden, as with none
  } catch (_) { await renderDebug(null); }
  brainView.polls++;
  setTimeout(pollDebug, DEBUG_EVERY_MS);
}

// ------------------------------------------------------------------ commands
async function post(path, body) {
  const resp = await fetch(state.base + path, {
    method: "POST", headers: { "Content-Type": "application/json", ...authHeaders() },
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  let data = {};
  try { data = await resp.json(); } catch (_) { /* empty body */ }
  if (resp.status === 401) $("token-row").hidden = false;
  if (!resp.ok) throw new Error(`${resp.status}: ${typeof data.detail === "string" ? data.detail : JSON.stringify(data)}`);
  return data;
}
function result(text, isError) {
  const r = $("result");
  r.textContent = text;
  r.className = isError ? "error" : "muted";
}
async function sendInstruction(text) {
  try {
    const ack = await post("/instruction", { text });
    result(`sent "${ack.text}" (id ${ack.id})`);
  } catch (err) { result(String(err.message), true); }
}
async function stopRobot() {
  try {
    await post("/stop");
    result("stop sent — robot stopping");
  } catch (err) { result(String(err.message), true); }
}

// ------------------------------------------------------------------ start
async function chooseRobot() {
  const want = new URLSearchParams(location.search).get("robot");
  let robots = [], def = null;
  try {
    const resp = await fetch(withToken("/robots"));
    if (resp.status === 401) $("token-row").hidden = false;
    const data = await resp.json();
    robots = data.robots || []; def = data.default;
    if (data.base) Object.assign(base, data.base);
  } catch (_) { /* gateway restarting: fall back to the bare paths */ }
  const sel = $("robot-select");
  sel.innerHTML = "";
  for (const r of robots) {
    const o = document.createElement("option");
    o.value = r.id; o.textContent = r.id + (r.default ? " (default)" : "");
    sel.appendChild(o);
  }
  $("robot-pick").hidden = robots.length < 2;
  state.robot = robots.some((r) => r.id === want) ? want : def;
  sel.value = state.robot || "";
  state.base = state.robot ? "/robots/" + encodeURIComponent(state.robot) : "";
  document.title = "cerebra — " + (state.robot || "robot");
}

async function start() {
  await chooseRobot();
  await loadRobotSpec();  // arm.js: the arm gets its own cameras and state card
  connectEvents();
  if (!isArm()) startCamera();
  drawLidar();
  if (!brainView.polling) { brainView.polling = true; pollDebug(); }
}

window.addEventListener("load", () => {
  $("instruction-form").addEventListener("submit", (e) => {
    e.preventDefault();
    const text = $("instruction-text").value.trim();
    if (text) sendInstruction(text);
  });
  for (const b of document.querySelectorAll(".example")) {
    b.addEventListener("click", () => { $("instruction-text").value = b.textContent; sendInstruction(b.textContent); });
  }
  $("stop").addEventListener("click", stopRobot);
  $("task-cancel").addEventListener("click", stopRobot);   // Stop ends the task cancelled ("stopped")
  document.addEventListener("keydown", (e) => { if (e.key === "Escape") stopRobot(); });
  $("token-save").addEventListener("click", () => {
    state.token = $("token").value.trim();
    localStorage.setItem("cerebraToken", state.token);
    $("token-row").hidden = true;
    start();
  });
  $("robot-select").addEventListener("change", (e) => {
    const u = new URL(location.href);
    u.searchParams.set("robot", e.target.value);
    history.replaceState(null, "", u);
    start();
  });
  // Streams start after the load event so the never-ending MJPEG does not keep the page "loading".
  start();
  pollAlerts();
});
