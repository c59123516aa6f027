// The live view: one WebSocket (/ws?robot=ID) brings the scene, then snapshots; the page
// draws the newest. Tests and scripts read `window.khepera` and the data-* attributes of
// #view (data-connected, data-step, data-seq, data-t, data-pose-x/y/theta, data-drawn-x/y,
// data-ir, data-paused, data-sim-time, data-scenes) instead of pixels.
"use strict";

const TRAIL_POINTS = 3000;
const RAY_RADII = 1.7;      // drawn length of an IR ray in body radii (60 mm on a Khepera II);
                            // its reading is the label and the colour
const JUMP_MM = 80;         // a pose this far from the last one starts a new trail piece
const el = (id) => document.getElementById(id);
const view = el("view");
const canvas = el("arena");
const ctx = canvas.getContext("2d");

const state = {
  connected: false, scene: null, last: null, trail: [], scenes: 0, snapshots: 0,
  drawn: null, drag: null, socket: null, control: null,
};
window.khepera = state;

function robotParam() {
  return new URLSearchParams(location.search).get("robot");
}

function connect() {
  const robot = robotParam();
  const url = (location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws" +
    (robot ? "?robot=" + encodeURIComponent(robot) : "");
  const ws = new WebSocket(url);
  state.socket = ws;
  ws.onopen = () => setConnected(true);
  ws.onmessage = (ev) => receive(JSON.parse(ev.data));
  ws.onclose = () => {
    setConnected(false);
    // the server (a restarted simulator) may come back: keep trying, a second apart
    setTimeout(connect, 1000);
  };
  ws.onerror = () => ws.close();
}

function setConnected(on) {
  state.connected = on;
  view.dataset.connected = on ? "1" : "0";
  const conn = el("conn");
  conn.textContent = on ? "live" : "disconnected, retrying…";
  conn.className = on ? "ok" : "bad";
}

function send(message) {
  if (state.socket && state.socket.readyState === WebSocket.OPEN) {
    state.socket.send(JSON.stringify(message));
  }
}

function receive(msg) {
  if (msg.type === "scene") {
    // a reconnection to the same run keeps the trail; another arena or source clears it
    const same = state.scene && JSON.stringify(state.scene.arena) === JSON.stringify(msg.arena) &&
      state.scene.source === msg.source;
    state.scene = msg;
    if (!same) state.trail = [];
    state.scenes += 1;
    view.dataset.scenes = String(state.scenes);
    showScene(msg);
  } else if (msg.type === "step") {
    state.last = msg;
    state.snapshots += 1;
    addTrail(msg.pose);
    showStep(msg);
  } else if (msg.type === "control") {
    state.control = msg;
    el("control-msg").textContent = msg.ok ? "" : msg.error;
  }
  draw();
}

// The camera frame is decoded at most once per animation frame, whatever the snapshot rate.
let pendingFrame = null;
function queueFrame(frame, blobs) {
  if (!frame) return;
  const first = pendingFrame === null;
  pendingFrame = [frame, blobs];
  if (first) {
    requestAnimationFrame(() => {
      const [f, b] = pendingFrame;
      pendingFrame = null;
      showCamera(f, b);
    });
  }
}

function showScene(scene) {
  const where = scene.arena ? "arena " + scene.arena.name : "no arena (hardware)";
  el("title").textContent = (scene.robot_id ? scene.robot_id + " · " : "") + scene.source +
    " · " + scene.robot.name + " · " + where;
  el("controls").hidden = !scene.controls;
  el("pose-label").textContent = scene.pose_kind === "true"
    ? "pose: the simulator's true pose"
    : "pose: odometry estimate (from the wheel encoders; it drifts)";
  const robots = el("robots");
  robots.replaceChildren();
  if (scene.robots && scene.robots.length > 1) {
    for (const id of scene.robots) {
      const a = document.createElement("a");
      a.href = "?robot=" + encodeURIComponent(id);
      a.textContent = id;
      if (id === scene.robot_key) a.className = "current";
      robots.append(a);
    }
  }
}

function addTrail(pose) {
  if (!pose) return;
  const last = state.trail[state.trail.length - 1];
  const jump = last && Math.hypot(pose[0] - last[0], pose[1] - last[1]) > JUMP_MM;
  state.trail.push([pose[0], pose[1], jump]);
  if (state.trail.length > TRAIL_POINTS) state.trail.shift();
}

function fmt(v, digits) {
  return v === null || v === undefined ? "–" : Number(v).toFixed(digits);
}

function showStep(s) {
  view.dataset.step = String(s.step);
  view.dataset.seq = String(s.seq);
  view.dataset.t = String(s.t);
  view.dataset.poseX = String(s.pose[0]);
  view.dataset.poseY = String(s.pose[1]);
  view.dataset.poseTheta = String(s.pose[2]);
  view.dataset.ir = s.ir ? s.ir.join(",") : "";
  el("t").textContent = fmt(s.t, 2) + " s" + (s.sim && s.sim.time !== s.t
    ? " (world " + fmt(s.sim.time, 2) + " s)" : "");
  el("stepno").textContent = String(s.step);
  el("behaviour").textContent = s.behaviour + (s.phase ? " / " + s.phase : "") +
    (s.loop && s.loop.ended ? " (ended: " + s.loop.ended + ")" : "");
  el("command").textContent = s.command ? "left " + s.command[0] + ", right " + s.command[1] : "–";
  el("encoders").textContent = s.encoders ? s.encoders[0] + ", " + s.encoders[1] : "–";
  el("note").textContent = s.note || "";
  el("missed").textContent = s.missed === undefined ? "–" : String(s.missed);
  showIR(s.ir);
  queueFrame(s.frame, s.blobs);
  showSim(s.sim);
  showEfsm(s.efsm);
  showRL(s.rl);
}

// Bars are made once per box and then updated in place: a page costs the machine (often the
// robot's own) little CPU per snapshot.
function bars(box, names, cls) {
  if (box.childElementCount !== names.length || box.dataset.names !== names.join()) {
    box.replaceChildren();
    box.dataset.names = names.join();
    for (const name of names) {
      const row = document.createElement("div");
      row.className = "bar";
      row.innerHTML = '<span class="name"></span><span class="track"><span class="fill ' +
        (cls || "") + '"></span></span><span class="value"></span>';
      row.querySelector(".name").textContent = name;
      row.querySelector(".fill").style.display = "block";
      box.append(row);
    }
  }
  return [...box.children];
}

function setBar(row, value, max) {
  // a negative value (a Q-value) is drawn by its size, in another colour
  const frac = Math.max(0, Math.min(1, Math.abs(value) / max));
  const fill = row.querySelector(".fill");
  fill.style.width = (100 * frac).toFixed(1) + "%";
  fill.classList.toggle("negative", value < 0);
  row.querySelector(".value").textContent = Number.isInteger(value) ? String(value)
    : value.toFixed(3);
  row.dataset.value = String(value);
}

function showIR(ir) {
  const box = el("ir");
  if (!ir) {
    box.replaceChildren();
    box.textContent = "no reading yet";
    return;
  }
  bars(box, ir.map((_, i) => "IR " + i)).forEach((row, i) => {
    row.dataset.sensor = String(i);
    setBar(row, ir[i], 1023);
  });
}

function showCamera(frame, blobs) {
  if (!frame) return;
  el("camera-box").hidden = false;
  const bytes = atob(frame.rgb);
  const image = new ImageData(frame.w, frame.h);
  for (let i = 0, j = 0; i < frame.w * frame.h; i++, j += 3) {
    image.data[4 * i] = bytes.charCodeAt(j);
    image.data[4 * i + 1] = bytes.charCodeAt(j + 1);
    image.data[4 * i + 2] = bytes.charCodeAt(j + 2);
    image.data[4 * i + 3] = 255;
  }
  const off = document.createElement("canvas");
  off.width = frame.w;
  off.height = frame.h;
  off.getContext("2d").putImageData(image, 0, 0);
  const cam = el("camera");
  const c = cam.getContext("2d");
  c.imageSmoothingEnabled = false;
  c.drawImage(off, 0, 0, cam.width, cam.height);
  if (blobs) {
    el("blobs").textContent = Object.entries(blobs)
      .map(([name, b]) => name + " " + b.count + " px").join(" · ");
  }
}

function showSim(sim) {
  if (!sim) return;
  view.dataset.paused = sim.paused ? "1" : "0";
  view.dataset.simTime = String(sim.time);
  view.dataset.speed = String(sim.speed);
  el("pause").textContent = sim.paused ? "resume" : "pause";
  el("step").disabled = !sim.paused;
  const select = el("speed");
  if (document.activeElement !== select) select.value = String(sim.speed);
}

function showEfsm(efsm) {
  if (!efsm) return;
  el("efsm-box").hidden = false;
  view.dataset.efsmCount = String(efsm.count);
  view.dataset.replans = String(efsm.replans);
  const plan = el("plan");
  const predicted = efsm.predicted.map((p) => p.symbol + " d=" + fmt(p.d, 2)).join(", ");
  plan.textContent = (efsm.goal ? "goal " + efsm.goal + " · " : "") +
    "plan [" + efsm.program.join(" ") + "]" + (predicted ? " → predicted " + predicted : "") +
    " · re-plans " + efsm.replans + " · mispredictions " + efsm.mispredictions +
    " · BPs " + efsm.count;
  const table = el("bps");
  const key = JSON.stringify(efsm.bps.slice(-12));
  if (table.dataset.key === key) return;  // unchanged since the last snapshot
  table.dataset.key = key;
  table.replaceChildren();
  const head = table.insertRow();
  for (const h of ["#", "kind", "symbol", "d", "predicted", "decision"]) {
    const th = document.createElement("th");
    th.textContent = h;
    head.append(th);
  }
  for (const bp of efsm.bps.slice(-12).reverse()) {
    const row = table.insertRow();
    if (bp.mispredicted) row.className = "wrong";
    const pred = bp.predicted ? bp.predicted.symbol + " " + fmt(bp.predicted.d, 2) : "";
    for (const v of [bp.n, bp.kind, bp.symbol, fmt(bp.d, 3), pred,
      bp.decision === null || bp.decision === undefined ? "…" : bp.decision]) {
      row.insertCell().textContent = String(v);
    }
  }
}

function showRL(rl) {
  if (!rl) return;
  el("rl-box").hidden = false;
  const names = rl.actions;
  const top = Math.max(1e-9, ...rl.q.map(Math.abs));
  el("rl-note").textContent = "activation: collision module " + rl.act_c.toFixed(3) +
    ", approach module " + rl.act_a.toFixed(3) + " · action " + names[rl.action];
  bars(el("rl"), names, "q").forEach((row, i) => {
    setBar(row, rl.q[i], top);
    row.classList.toggle("chosen", i === rl.action);
  });
}

// --- the arena -------------------------------------------------------------------------
function bounds() {
  const scene = state.scene;
  if (scene && scene.arena) return scene.arena.bounds;
  // no arena (odometry on hardware): fit the trail, at least a metre square
  let x0 = -500, y0 = -500, x1 = 500, y1 = 500;
  for (const [x, y] of state.trail) {
    x0 = Math.min(x0, x - 100); y0 = Math.min(y0, y - 100);
    x1 = Math.max(x1, x + 100); y1 = Math.max(y1, y + 100);
  }
  return [x0, y0, x1, y1];
}

function transform() {
  const [x0, y0, x1, y1] = bounds();
  const pad = 16;
  const scale = Math.min((canvas.width - 2 * pad) / (x1 - x0), (canvas.height - 2 * pad) / (y1 - y0));
  const ox = (canvas.width - scale * (x1 - x0)) / 2;
  const oy = (canvas.height - scale * (y1 - y0)) / 2;
  return {
    scale,
    px: (x, y) => [ox + (x - x0) * scale, canvas.height - oy - (y - y0) * scale],
    world: (px, py) => [x0 + (px - ox) / scale, y0 + (canvas.height - oy - py) / scale],
  };
}

function draw() {
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const scene = state.scene;
  if (!scene) return;
  const tf = transform();
  if (scene.arena) {
    for (const o of scene.arena.objects) {
      const [cx, cy] = tf.px(o.x, o.y);
      ctx.beginPath();
      ctx.arc(cx, cy, Math.max(2, o.r * tf.scale), 0, 2 * Math.PI);
      ctx.fillStyle = "rgb(" + o.colour.join(",") + ")";
      ctx.fill();
      ctx.strokeStyle = "#333";
      ctx.lineWidth = 1;
      ctx.stroke();
    }
    ctx.strokeStyle = "#222";
    ctx.lineWidth = 3;
    ctx.lineCap = "round";
    for (const [ax, ay, bx, by] of scene.arena.walls) {
      ctx.beginPath();
      ctx.moveTo(...tf.px(ax, ay));
      ctx.lineTo(...tf.px(bx, by));
      ctx.stroke();
    }
  }
  drawTrail(tf);
  const s = state.last;
  if (!s) return;
  const pose = state.drag ? [state.drag.x, state.drag.y, s.pose[2]] : s.pose;
  drawRobot(tf, pose, s.ir, scene);
}

function drawTrail(tf) {
  ctx.strokeStyle = "rgba(28, 126, 214, 0.7)";
  ctx.lineWidth = 1.5;
  ctx.beginPath();
  state.trail.forEach(([x, y, jump], i) => {
    const [px, py] = tf.px(x, y);
    if (i === 0 || jump) ctx.moveTo(px, py); else ctx.lineTo(px, py);
  });
  ctx.stroke();
}

function drawRobot(tf, pose, ir, scene) {
  const [x, y, th] = pose;
  const c = Math.cos(th), s = Math.sin(th);
  const toWorld = (bx, by) => [x + c * bx - s * by, y + s * bx + c * by];
  const RAY_MM = RAY_RADII * scene.robot.radius;
  const LABEL_MM = 0.4 * scene.robot.radius;
  // IR rays: from each sensor along its axis, red as the reading nears 1023
  scene.robot.ir.forEach(([sx, sy, deg], i) => {
    const a = deg * Math.PI / 180;
    const v = ir ? ir[i] : 0;
    const frac = Math.max(0, Math.min(1, v / 1023));
    const [wx, wy] = toWorld(sx, sy);
    const [tx, ty] = toWorld(sx + RAY_MM * Math.cos(a), sy + RAY_MM * Math.sin(a));
    ctx.strokeStyle = "rgba(" + Math.round(120 + 135 * frac) + "," + Math.round(120 - 100 * frac) +
      "," + Math.round(120 - 100 * frac) + "," + (0.35 + 0.65 * frac) + ")";
    ctx.lineWidth = 1 + 3 * frac;
    ctx.beginPath();
    ctx.moveTo(...tf.px(wx, wy));
    ctx.lineTo(...tf.px(tx, ty));
    ctx.stroke();
    const [lx, ly] = tf.px(...toWorld(sx + (RAY_MM + LABEL_MM) * Math.cos(a),
      sy + (RAY_MM + LABEL_MM) * Math.sin(a)));
    ctx.fillStyle = "#333";
    ctx.font = "10px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    // kept inside the canvas: a robot against the outer wall still shows every reading
    ctx.fillText(String(v), Math.min(canvas.width - 10, Math.max(10, lx)),
      Math.min(canvas.height - 6, Math.max(6, ly)));
  });
  const [px, py] = tf.px(x, y);
  const r = Math.max(4, scene.robot.radius * tf.scale);
  ctx.beginPath();
  ctx.arc(px, py, r, 0, 2 * Math.PI);
  ctx.fillStyle = state.drag ? "rgba(250, 176, 5, 0.6)" : "rgba(250, 176, 5, 0.95)";
  ctx.fill();
  ctx.strokeStyle = "#5c3d00";
  ctx.lineWidth = 1.5;
  ctx.stroke();
  ctx.beginPath();
  ctx.moveTo(px, py);
  ctx.lineTo(...tf.px(...toWorld(scene.robot.radius, 0)));
  ctx.stroke();
  state.drawn = { x: px, y: py, r };
  view.dataset.drawnX = px.toFixed(2);
  view.dataset.drawnY = py.toFixed(2);
}

// --- controls --------------------------------------------------------------------------
el("pause").addEventListener("click", () => {
  const paused = state.last && state.last.sim && state.last.sim.paused;
  send({ cmd: paused ? "resume" : "pause" });
});
el("step").addEventListener("click", () => send({ cmd: "step" }));
el("speed").addEventListener("change", (ev) => send({ cmd: "speed", factor: Number(ev.target.value) }));

function canvasPoint(ev) {
  const rect = canvas.getBoundingClientRect();
  return [(ev.clientX - rect.left) * canvas.width / rect.width,
    (ev.clientY - rect.top) * canvas.height / rect.height];
}

canvas.addEventListener("pointerdown", (ev) => {
  if (!state.scene || !state.scene.controls || !state.drawn) return;
  const [px, py] = canvasPoint(ev);
  if (Math.hypot(px - state.drawn.x, py - state.drawn.y) > state.drawn.r + 6) return;
  const [x, y] = transform().world(px, py);
  state.drag = { x, y };
  canvas.classList.add("dragging");
  canvas.setPointerCapture(ev.pointerId);
});
canvas.addEventListener("pointermove", (ev) => {
  if (!state.drag) return;
  const [x, y] = transform().world(...canvasPoint(ev));
  state.drag = { x, y };
  draw();
});
canvas.addEventListener("pointerup", (ev) => {
  if (!state.drag) return;
  const { x, y } = state.drag;
  state.drag = null;
  canvas.classList.remove("dragging");
  send({ cmd: "place", x, y });
  draw();
});

connect();
