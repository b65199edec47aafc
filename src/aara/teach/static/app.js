// aara teach: the page is a view and a remote control; the simulation runs in the server.
// Frames come over the websocket /ws; commands go back over it (or POST /api/command
// while it is down). No framework, nothing fetched from elsewhere.
"use strict";

const GRID_COLS = 16, GRID_ROWS = 12, N_PROPRIO = 6, N_CELLS = GRID_COLS * GRID_ROWS;
const GREEN0 = N_PROPRIO, BLUE0 = N_PROPRIO + N_CELLS;
// Keyboard shortcuts per unit, in the model's order: [good, bad].
const UNIT_KEYS = [["Q", "A"], ["W", "S"], ["E", "D"], ["U", "J"]];
const SIM_KEYS = { " ": "pause", "N": "step", "R": "reset", "T": "autopilot" };

const $ = (id) => document.getElementById(id);
let ws = null;
let state = null;          // the latest state
let eyeState = null;       // the state the eye image was sent with (for its overlay)
let eyeFrames = 0;
let nextId = 1;
let unitsBuilt = false;
const unitKeys = {};       // key -> {unit, value}
const eyeImg = new Image();

// ------------------------------------------------------------------ connection
function connect() {
  const proto = location.protocol === "https:" ? "wss://" : "ws://";
  ws = new WebSocket(proto + location.host + "/ws");
  ws.onopen = () => setConn(true);
  ws.onclose = () => { setConn(false); setTimeout(connect, 1000); };
  ws.onerror = () => { /* onclose follows */ };
  ws.onmessage = (ev) => {
    let msg;
    try { msg = JSON.parse(ev.data); } catch (e) { return; }
    if (msg.type === "frame") onFrame(msg);
    else if (msg.type === "reply") onReply(msg);
  };
}

function setConn(on) {
  const el = $("conn");
  el.textContent = on ? "live" : "disconnected — reconnecting…";
  el.className = "conn " + (on ? "on" : "off");
}

function send(cmd) {
  cmd.id = nextId++;
  if (ws && ws.readyState === WebSocket.OPEN) {
    ws.send(JSON.stringify(cmd));
  } else {
    fetch("/api/command", { method: "POST", body: JSON.stringify(cmd) })
      .then((r) => r.json()).then(onReply)
      .catch((e) => showStatus("not connected: " + e, true));
  }
}

function onReply(msg) {
  if (msg.ok) {
    const bits = [msg.cmd];
    if (msg.unit) bits.push(msg.unit, msg.n > 0 ? "good (+0.5)" : "bad (−0.5)", "at t=" + msg.at);
    if (msg.ball) bits.push(msg.ball, msg.where || "taken away");
    if (msg.path) bits.push(msg.path);
    if (msg.speed !== undefined) bits.push(msg.speed === "max" ? "as fast as possible" : msg.speed + "×");
    if (msg.autopilot !== undefined) bits.push(msg.autopilot ? "on" : "off", msg.env);
    if (msg.learner !== undefined && !msg.path) bits.push(msg.learner, "(a new model, seed " + msg.model_seed + ")");
    showStatus("✓ " + bits.join(" "), false);
  } else {
    showStatus("✗ " + msg.error, true);
  }
}

function showStatus(text, isError) {
  const el = $("status");
  el.textContent = text;
  el.className = "reply " + (isError ? "error" : "ok");
}

// ------------------------------------------------------------------ frames
function onFrame(msg) {
  state = msg.state;
  if (!unitsBuilt) buildUnits(state.units);
  updateHeader(state);
  updateUnits(state);
  updateControls(state);
  drawElements(state);
  updateNps(state);
  if (msg.eye) {
    const s = state, t = msg.eye_t;
    eyeImg.onload = () => { eyeState = s; drawEye(t); };
    eyeImg.src = "data:image/jpeg;base64," + msg.eye;
  } else if (eyeState) {
    eyeState = state;
  }
  if (msg.scene) {
    const img = $("scene");
    img.src = "data:image/jpeg;base64," + msg.scene;
    img.dataset.t = msg.scene_t;
  }
}

function updateHeader(s) {
  $("t").textContent = s.t;
  $("time").textContent = s.time.toFixed(1);
  $("rate").textContent = s.paused ? "0" : s.rate.toFixed(1);
  const speed = s.speed === "max" ? "as fast as possible" : s.speed + "×";
  let run = s.paused ? "paused" : "running at " + speed;
  if (s.error) run = "stopped by an error: " + s.error;
  $("run-state").textContent = run + (s.autopilot ? " · autopilot " + s.env : " · you teach (" + s.env + ")");
  $("situation").textContent = s.situation;
  $("run-folder").textContent = "recording into " + s.run + " · world " + s.world +
    " · learner " + s.model.learner + ", model seed " + s.model.seed + ", " + s.model.t +
    " steps · " + s.viewers + " viewer(s)";
  const b = s.scene.balls;
  $("ball-where").textContent = "green: " + b.green.where + " · blue: " + b.blue.where +
    " · arm " + s.scene.arm.target + (s.scene.arm.settled ? "" : " (moving)") +
    " · hand " + s.scene.hand.state + (s.scene.hand.holding ? " holding " + s.scene.hand.holding : "") +
    (s.by_hand ? " · the robot cannot see where the balls are; by hand, please: " +
      (s.by_hand.slice(-3).join("; ") || "nothing yet") : "");
}

// ------------------------------------------------------------------ the eye
function drawEye(t) {
  const cv = $("eye"), ctx = cv.getContext("2d");
  const W = cv.width, H = cv.height, cw = W / GRID_COLS, ch = H / GRID_ROWS;
  ctx.imageSmoothingEnabled = false;
  ctx.drawImage(eyeImg, 0, 0, W, H);
  const p = dense(eyeState.elements);
  const alpha = eyeState.elements.alpha;  // null: the learner has no α
  const above = (v) => alpha !== null && v >= alpha;
  for (let col = 0; col < GRID_COLS; col++) {
    for (let row = 0; row < GRID_ROWS; row++) {
      const c = col * GRID_ROWS + row, g = p[GREEN0 + c], bl = p[BLUE0 + c];
      const x = col * cw, y = row * ch;
      if (g > 0) { ctx.fillStyle = `rgba(0,255,90,${0.15 + 0.45 * g})`; ctx.fillRect(x, y, cw, ch); }
      if (bl > 0) { ctx.fillStyle = `rgba(40,140,255,${0.15 + 0.45 * bl})`; ctx.fillRect(x, y, cw, ch); }
      if (above(g) || above(bl)) {
        ctx.strokeStyle = above(g) ? "#b6ffc9" : "#bfe0ff";
        ctx.lineWidth = 2;
        ctx.strokeRect(x + 1, y + 1, cw - 2, ch - 2);
        ctx.fillStyle = "#fff";
        ctx.font = "10px DejaVu Sans, sans-serif";
        ctx.fillText(above(g) ? "g" + c : "b" + c, x + 3, y + 11);
      }
    }
  }
  ctx.strokeStyle = "rgba(255,255,255,0.28)";
  ctx.lineWidth = 1;
  ctx.beginPath();
  for (let col = 1; col < GRID_COLS; col++) { ctx.moveTo(col * cw + 0.5, 0); ctx.lineTo(col * cw + 0.5, H); }
  for (let row = 1; row < GRID_ROWS; row++) { ctx.moveTo(0, row * ch + 0.5); ctx.lineTo(W, row * ch + 0.5); }
  ctx.stroke();
  ctx.fillStyle = "rgba(0,0,0,0.55)";
  ctx.fillRect(0, H - 18, 120, 18);
  ctx.fillStyle = "#fff";
  ctx.font = "12px DejaVu Sans, sans-serif";
  ctx.fillText("eye · t = " + t, 5, H - 5);
  cv.dataset.t = t;
  cv.dataset.frames = ++eyeFrames;
}

function dense(el) {
  const p = new Float32Array(el.n);
  for (let i = 0; i < el.idx.length; i++) p[el.idx[i]] = el.val[i];
  return p;
}

// ------------------------------------------------------------------ units
function buildUnits(units) {
  const box = $("units");
  box.innerHTML = "";
  Object.keys(units).forEach((name, i) => {
    const [kg, kb] = UNIT_KEYS[i] || ["", ""];
    const div = document.createElement("div");
    div.className = "unit";
    div.innerHTML = `
      <div class="unit-head">
        <span class="unit-name">${name}</span>
        <span class="unit-state" id="${name}-state">–</span>
        <span class="unit-want" id="${name}-want"></span>
        <span class="unit-pending" id="${name}-pending"></span>
      </div>
      <div class="lab"><span>lability</span>
        <div class="lab-bar" title="the unit switches when it reaches 1">
          <div class="lab-fill" id="${name}-lability"></div><div class="lab-mark"></div></div>
        <span class="lab-val" id="${name}-lability-value">0</span></div>
      <canvas class="spark" id="${name}-history" width="360" height="46"
              title="the last steps: state (black), lability (red), NPs (triangles)"></canvas>
      <div class="acts" id="${name}-acts"></div>
      <div class="unit-buttons">
        <button class="good" id="btn-${name}-good">${cap(name)} good ▲ <kbd>${kg}</kbd></button>
        <button class="bad" id="btn-${name}-bad">${cap(name)} bad ▼ <kbd>${kb}</kbd></button>
      </div>`;
    box.appendChild(div);
    const acts = div.querySelector(".acts");
    units[name].states.forEach((st, j) => {
      acts.insertAdjacentHTML("beforeend",
        `<span class="act-name" id="${name}-act-name-${j}">${st}</span>
         <div class="act-bar"><div class="zero"></div><div class="fill" id="${name}-act-${j}"></div></div>
         <span class="act-val" id="${name}-act-val-${j}">0</span>`);
    });
    $(`btn-${name}-good`).onclick = () => press(name, "good");
    $(`btn-${name}-bad`).onclick = () => press(name, "bad");
    if (kg) { unitKeys[kg] = { unit: name, value: "good" }; unitKeys[kb] = { unit: name, value: "bad" }; }
  });
  unitsBuilt = true;
}

function cap(s) { return s.charAt(0).toUpperCase() + s.slice(1); }

function press(unit, value) {
  const btn = $(`btn-${unit}-${value}`);
  if (btn) { btn.classList.add("flash"); setTimeout(() => btn.classList.remove("flash"), 150); }
  send({ cmd: "np", unit: unit, value: value });
}

function updateUnits(s) {
  for (const [name, u] of Object.entries(s.units)) {
    const st = $(`${name}-state`);
    st.textContent = u.state;
    st.classList.toggle("moving", u.moving);
    $(`${name}-want`).textContent = u.appropriate ? "tutor's table: " + u.appropriate : "tutor's table: —";
    $(`${name}-pending`).textContent = u.pending ? `NP ${u.pending > 0 ? "+" : "−"}0.5 waiting` : "";
    const lab = u.lability;  // null: the learner has no lability
    $(`${name}-lability`).style.width = lab === null ? "0%" : Math.min(100, 100 * lab) + "%";
    const labValue = $(`${name}-lability-value`);
    labValue.textContent = lab === null ? "—" : lab.toFixed(3);
    labValue.title = lab === null ? "no lability: " + s.model.learner + " has none" : "";
    u.activations.forEach((a, j) => {
      const fill = $(`${name}-act-${j}`), w = a === null ? 0 : Math.min(50, 50 * Math.abs(a) / 3);
      fill.style.left = (a === null || a >= 0 ? 50 : 50 - w) + "%";
      fill.style.width = w + "%";
      fill.className = "fill" + (a !== null && a < 0 ? " neg" : "");
      $(`${name}-act-val-${j}`).textContent = a === null ? "–" : a.toFixed(2);
      $(`${name}-act-name-${j}`).classList.toggle("current", j === u.index);
    });
    drawSpark(name, u, s);
  }
}

function drawSpark(name, u, s) {
  const cv = $(`${name}-history`), ctx = cv.getContext("2d");
  const W = cv.width, H = cv.height, h = u.history, n = u.states.length;
  ctx.clearRect(0, 0, W, H);
  if (!h.t.length) return;
  const t1 = h.t[h.t.length - 1], t0 = Math.min(h.t[0], t1 - 1);
  const x = (t) => 2 + (W - 4) * (t - t0) / Math.max(1, t1 - t0);
  const yState = (i) => 4 + (H - 8) * (1 - i / Math.max(1, n - 1));
  const yLab = (l) => H - 2 - (H - 4) * Math.min(1.05, l) / 1.05;
  ctx.strokeStyle = "#ddd";
  ctx.beginPath(); ctx.moveTo(0, yLab(1)); ctx.lineTo(W, yLab(1)); ctx.stroke();
  ctx.strokeStyle = "#222"; ctx.lineWidth = 1.5; ctx.beginPath();
  h.t.forEach((t, k) => {
    const y = yState(h.index[k]);
    if (k === 0) ctx.moveTo(x(t), y); else { ctx.lineTo(x(t), yState(h.index[k - 1])); ctx.lineTo(x(t), y); }
  });
  ctx.stroke();
  ctx.strokeStyle = "#d9534f"; ctx.lineWidth = 1.2; ctx.beginPath();
  let drawing = false;  // a learner without lability has nulls: nothing is drawn
  h.t.forEach((t, k) => {
    const l = h.lability[k];
    if (l === null) { drawing = false; return; }
    if (!drawing) ctx.moveTo(x(t), yLab(l)); else ctx.lineTo(x(t), yLab(l));
    drawing = true;
  });
  ctx.stroke();
  ctx.font = "9px DejaVu Sans, sans-serif"; ctx.fillStyle = "#888";
  ctx.fillText(u.states[n - 1], 2, 9); ctx.fillText(u.states[0], 2, H - 2);
  for (const e of s.nps) {
    if (e.unit !== name || e.t < t0) continue;
    const px = x(e.t), up = e.n > 0;
    ctx.fillStyle = e.kind === "unteachable" ? "#999" : up ? "#1f8a3b" : "#c0392b";
    ctx.beginPath();
    if (up) { ctx.moveTo(px, H / 2 - 5); ctx.lineTo(px - 4, H / 2 + 2); ctx.lineTo(px + 4, H / 2 + 2); }
    else { ctx.moveTo(px, H / 2 + 5); ctx.lineTo(px - 4, H / 2 - 2); ctx.lineTo(px + 4, H / 2 - 2); }
    ctx.fill();
  }
}

// ------------------------------------------------------------------ elements
const EL = { cell: 9, gap: 12, top: 26 };

function drawElements(s) {
  const cv = $("elements"), ctx = cv.getContext("2d");
  const p = dense(s.elements), alpha = s.elements.alpha, assoc = new Set(s.elements.associated);
  const above = (v) => alpha !== null && v >= alpha;  // null: the learner has no α
  const c = EL.cell;
  ctx.clearRect(0, 0, cv.width, cv.height);
  ctx.font = "10px DejaVu Sans, sans-serif"; ctx.fillStyle = "#555";
  ctx.fillText("hand p0–p5", 0, 9);
  for (let k = 0; k < N_PROPRIO; k++) cell(ctx, 70 + k * (c + 2), 1, p[k], [200, 120, 0], above(p[k]), assoc.has(k));
  ctx.fillStyle = "#555";
  ctx.fillText("green g0–g191", 0, EL.top - 3);
  ctx.fillText("blue b0–b191", GRID_COLS * c + EL.gap, EL.top - 3);
  for (const [base, x0, rgb] of [[GREEN0, 0, [20, 170, 60]], [BLUE0, GRID_COLS * c + EL.gap, [40, 90, 230]]]) {
    for (let col = 0; col < GRID_COLS; col++) {
      for (let row = 0; row < GRID_ROWS; row++) {
        const e = base + col * GRID_ROWS + row;
        cell(ctx, x0 + col * c, EL.top + row * c, p[e], rgb, above(p[e]), assoc.has(e));
      }
    }
  }
}

function cell(ctx, x, y, v, rgb, above, associated) {
  const c = EL.cell;
  const mix = (k) => Math.round(245 - (245 - rgb[k]) * Math.min(1, v));
  ctx.fillStyle = `rgb(${mix(0)},${mix(1)},${mix(2)})`;
  ctx.fillRect(x, y, c - 1, c - 1);
  if (above) { ctx.strokeStyle = "#000"; ctx.lineWidth = 1; ctx.strokeRect(x + 0.5, y + 0.5, c - 2, c - 2); }
  if (associated) { ctx.fillStyle = "#f2c200"; ctx.fillRect(x + c - 4, y, 3, 3); }
}

function elementAt(px, py) {
  const c = EL.cell;
  if (py < EL.top - 12) {
    const k = Math.floor((px - 70) / (c + 2));
    return k >= 0 && k < N_PROPRIO ? k : null;
  }
  const row = Math.floor((py - EL.top) / c);
  if (row < 0 || row >= GRID_ROWS) return null;
  let col = Math.floor(px / c), base = GREEN0;
  if (px >= GRID_COLS * c + EL.gap) { col = Math.floor((px - GRID_COLS * c - EL.gap) / c); base = BLUE0; }
  else if (px >= GRID_COLS * c) return null;
  if (col < 0 || col >= GRID_COLS) return null;
  return base + col * GRID_ROWS + row;
}

function elementName(e) {
  if (e < GREEN0) return "p" + e;
  return (e < BLUE0 ? "g" + (e - GREEN0) : "b" + (e - BLUE0));
}

$("elements").addEventListener("mousemove", (ev) => {
  if (!state) return;
  const r = ev.target.getBoundingClientRect();
  const e = elementAt(ev.clientX - r.left, ev.clientY - r.top);
  if (e === null) return;
  const p = dense(state.elements);
  let text = `${elementName(e)} (element ${e}) = ${p[e].toFixed(2)}`;
  if (e >= GREEN0) {
    const c = (e - GREEN0) % N_CELLS;
    text += ` · cell column ${Math.floor(c / GRID_ROWS)}, row ${c % GRID_ROWS}`;
  }
  if (state.elements.associated.includes(e)) text += " · associated";
  $("element-info").textContent = text;
});

// ------------------------------------------------------------------ NPs
function updateNps(s) {
  const c = s.np_counts;
  $("np-counts").textContent = `(+${c.positive} / −${c.negative}; yours ${c.person}` +
    (c.unteachable ? `; ${c.unteachable} unteachable)` : ")");
  const ol = $("nps");
  const key = s.nps.map((e) => e.t + e.unit).join(",");
  if (ol.dataset.key === key) return;
  ol.dataset.key = key;
  ol.innerHTML = "";
  for (const e of [...s.nps].reverse()) {
    const li = document.createElement("li");
    const sign = e.n > 0 ? "▲ +0.5" : "▼ −0.5";
    li.className = e.kind === "unteachable" ? "unteachable" : e.n > 0 ? "pos" : "neg";
    const want = e.appropriate ? `, table: ${e.appropriate}` : "";
    li.textContent = `t=${e.t} ${e.unit} ${sign} on ${e.state}${want} — ${e.reason}` +
      (e.kind === "unteachable" ? " (unteachable: no element ≥ α)" : "");
    li.title = e.situation || "";
    ol.appendChild(li);
  }
}

// ------------------------------------------------------------------ controls
function updateControls(s) {
  $("btn-pause").innerHTML = (s.paused ? "Resume" : "Pause") + " <kbd>Space</kbd>";
  const sp = $("speed");
  if (document.activeElement !== sp) sp.value = String(s.speed);
  const ap = $("autopilot");
  if (document.activeElement !== ap) ap.checked = s.autopilot;
  const env = $("env");
  if (document.activeElement !== env) env.value = s.env;
  const learner = $("learner");
  if (document.activeElement !== learner) learner.value = s.model.learner;
  const ul = $("saved"), key = s.saved.join("|");
  if (ul.dataset.key !== key) {
    ul.dataset.key = key;
    ul.innerHTML = "";
    for (const path of s.saved) {
      const li = document.createElement("li");
      li.textContent = path;
      li.title = "click to use this model's name";
      li.onclick = () => { $("model-name").value = path.split(/[\\/]/).pop(); };
      ul.appendChild(li);
    }
  }
}

function togglePause() { send({ cmd: state && state.paused ? "resume" : "pause" }); }
function toggleAutopilot() { send({ cmd: "autopilot", on: !(state && state.autopilot), env: $("env").value }); }

document.querySelectorAll("button[data-cmd]").forEach((b) => {
  b.onclick = () => send(JSON.parse(b.dataset.cmd));
});
$("btn-pause").onclick = togglePause;
$("btn-step").onclick = () => send({ cmd: "step" });
$("btn-reset").onclick = () => send({ cmd: "reset" });
$("speed").onchange = (ev) => {
  const v = ev.target.value;
  send({ cmd: "speed", value: v === "max" ? "max" : Number(v) });
  ev.target.blur();
};
$("autopilot").onchange = (ev) => { send({ cmd: "autopilot", on: ev.target.checked, env: $("env").value }); ev.target.blur(); };
$("env").onchange = (ev) => { send({ cmd: "autopilot", on: $("autopilot").checked, env: ev.target.value }); ev.target.blur(); };
// Another learner: the session's model starts afresh with it (save the old one first).
$("learner").onchange = (ev) => { send({ cmd: "learner", name: ev.target.value }); ev.target.blur(); };
// Models are saved and loaded by name in the server's models folder, never by path.
const MODEL_NAME = /^[A-Za-z0-9_-][A-Za-z0-9_.-]*\.npz$/;

function modelName() {
  let name = $("model-name").value.trim();
  if (name && !name.endsWith(".npz")) name += ".npz";
  if (name && (!MODEL_NAME.test(name) || name.includes("..") || name.length > 128)) {
    showStatus("✗ a model's name is letters, digits, _ - and . ending in .npz " +
      "(not a path), e.g. my-model.npz", true);
    return null;
  }
  return name;
}

$("btn-save").onclick = () => {
  const name = modelName();
  if (name === null) return;
  const cmd = name ? { cmd: "save", name: name } : { cmd: "save" };
  if ($("model-overwrite").checked) cmd.overwrite = true;
  send(cmd);
};
$("btn-load").onclick = () => {
  const name = modelName();
  if (name === null) return;
  if (!name) { showStatus("✗ type the name of a model in the models folder to load", true); return; }
  send({ cmd: "load", name: name });
};

document.addEventListener("keydown", (ev) => {
  const tag = (ev.target.tagName || "").toLowerCase();
  if (tag === "input" || tag === "select" || tag === "textarea") return;
  if (ev.ctrlKey || ev.metaKey || ev.altKey || ev.repeat) return;
  const key = ev.key.length === 1 ? ev.key.toUpperCase() : ev.key;
  if (unitKeys[key]) { press(unitKeys[key].unit, unitKeys[key].value); ev.preventDefault(); return; }
  const what = SIM_KEYS[key];
  if (!what) return;
  ev.preventDefault();
  if (what === "pause") togglePause();
  else if (what === "step") send({ cmd: "step" });
  else if (what === "reset") send({ cmd: "reset" });
  else if (what === "autopilot") toggleAutopilot();
});

connect();
