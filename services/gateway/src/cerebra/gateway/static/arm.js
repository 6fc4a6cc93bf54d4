// cerebra gateway page, the arm's part: which robot the sim serves (GET /spec, or Status.robot_kind),
// one live MJPEG image per arm camera, the arm state (names + values), the last action the cerebellum
// sent and its safety interventions. The mobile base's page is untouched: body[data-robot] switches
// the cards (style.css), and nothing here runs unless the robot is an arm. Loaded before app.js, whose
// helpers ($, state, fmt, withToken, startCamera, stopCamera) it uses at run time.
"use strict";

const ARM_KIND = "arm";
const arm = { kind: null, spec: null, timers: [] };

function isArm() { return arm.kind === ARM_KIND; }

// GET /spec once per robot; a robot without a sim (404) or a sim that is down keeps the mobile page.
async function loadRobotSpec() {
  arm.spec = null;
  try {
    const resp = await fetch(withToken(state.base + "/spec"));
    if (resp.ok) arm.spec = await resp.json();
  } catch (_) { /* gateway restarting */ }
  setRobotKind(arm.spec ? arm.spec.kind : null, true);
}

// Switch the page to the robot `kind` ("arm" | "mobile_base" | null = not known: the mobile page).
function setRobotKind(kind, initial) {
  if (!initial && (!kind || kind === arm.kind)) return;
  const was = arm.kind;
  arm.kind = kind || null;
  document.body.dataset.robot = arm.kind || "";
  if (isArm()) {
    stopCamera();
    startArmCameras(armCameraNames());
    $("arm-info").textContent = arm.spec ? `${arm.spec.name} · ${arm.spec.action.dim}-D action` : "";
  } else {
    stopArmCameras();
    if (!initial && was === ARM_KIND) startCamera();
  }
}

function armCameraNames() {
  if (arm.spec && arm.spec.cameras.length) return arm.spec.cameras.map((c) => c.name);
  const frames = (state.scan && state.scan.frames) || [];
  return frames.map((f) => f.name).filter(Boolean);
}

function armCameraUrl(name) {
  return withToken(state.base + "/camera.mjpeg?name=" + encodeURIComponent(name)) + "&t=" + Date.now();
}

function startArmCameras(names) {
  stopArmCameras();
  $("arm-cams").replaceChildren(...names.map((name) => {
    const fig = document.createElement("figure");
    fig.className = "arm-cam";
    const img = document.createElement("img");
    img.alt = name; img.dataset.camera = name; img.dataset.frames = "0";
    const cap = document.createElement("figcaption");
    cap.className = "muted"; cap.textContent = name + " — waiting…";
    img.onload = () => {
      img.dataset.frames = String(Number(img.dataset.frames) + 1);
      cap.textContent = `${name} ${img.naturalWidth}×${img.naturalHeight}`;
    };
    img.onerror = () => {
      if (!img.isConnected) return;
      cap.textContent = name + " unavailable — retrying…";
      arm.timers.push(setTimeout(() => { if (img.isConnected) img.src = armCameraUrl(name); }, 2000));
    };
    img.src = armCameraUrl(name);
    fig.append(img, cap);
    return fig;
  }));
}

function stopArmCameras() {
  arm.timers.forEach(clearTimeout);
  arm.timers = [];
  for (const img of $("arm-cams").querySelectorAll("img")) {
    img.onerror = null; img.onload = null; img.removeAttribute("src");  // ends the MJPEG request
  }
  $("arm-cams").replaceChildren();
}

// Rows of a two-column table: name, value.
function renderNamed(tbody, names, values, digits) {
  tbody.replaceChildren(...values.map((v, i) => {
    const tr = document.createElement("tr");
    const th = document.createElement("th");
    th.textContent = names[i] || `#${i}`;
    const td = document.createElement("td");
    td.textContent = fmt(v, digits);
    tr.append(th, td);
    return tr;
  }));
}

function renderCounts(dd, counts, cls) {
  const names = Object.keys(counts).filter((k) => counts[k] > 0).sort((a, b) => counts[b] - counts[a]);
  if (!names.length) { dd.textContent = "none"; return; }
  dd.replaceChildren(...names.flatMap((k, i) => {
    const span = document.createElement("span");
    span.className = cls;
    span.textContent = `${k.replace("_", " ")} ${counts[k]}`;
    return i ? [document.createTextNode(" · "), span] : [span];
  }));
}

// The arm card from a cerebellum status (and the sim's latest observation where the status has nothing).
function renderArm(s) {
  if (!isArm()) return;
  const fromStatus = s && s.state, st = fromStatus || (state.scan && state.scan.state);
  if (st) renderNamed($("arm-state"), st.names, st.values, 3);
  $("arm-state-from").textContent = fromStatus ? "(cerebellum)" : st ? "(sim)" : "";
  const names = (arm.spec && arm.spec.action.names) || [];
  if (s && s.last_action) renderNamed($("arm-action"), names, s.last_action, 3);
  else $("arm-action").replaceChildren();
  renderCounts($("arm-interventions"), (s && s.interventions) || {}, "intervention");
  const contacts = state.scan && state.scan.table_contacts;
  $("arm-contacts").textContent = contacts && contacts.length ? contacts.join(", ") : "none";
}

// Hooks app.js calls.
function armOnStatus(s) {
  setRobotKind(s.robot_kind, false);
  renderArm(s);
}
function armOnScan() { renderArm(state.status); }
