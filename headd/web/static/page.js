// headd web: the page's script (plain JavaScript, no build step). It opens the server's
// websocket, shows what comes (images as binary messages, the rest as JSON) and sends
// the commands. window.headd holds what a test (or a curious person) may read.
// What the page no longer knows it shows as unknown, its buttons disabled: the daemon
// gone, the server gone, or a sample older than STALE_MS (or a few of its periods).
"use strict";

const STALE_MS = 1000;
const LOOP_MODES = ["fixating", "exploring"];   // the vergence loop runs in these

const headd = {
  frames: { left: 0, right: 0 },       // images shown, by side
  sequences: { left: [], right: [] },  // the last sequences shown
  arrivals: { left: [], right: [] },   // when the last images came (ms since the epoch)
  meta: { left: null, right: null },   // the metadata of the image shown
  state: null, status: null, vergence: null, map: null,
  lastClick: null, replies: [], nextId: 1,
  commander: false,                    // logged in: it may command (else watch, and stop)
  connected: false, alive: false,      // the server's socket open; the daemon answering
  received: {},                        // kind: [when its sample was taken (ms), period (ms)]
  known: false,                        // the state is live (what the buttons go by)
};
window.headd = headd;

const $ = (id) => document.getElementById(id);
let socket = null;

// ---- the websocket ---------------------------------------------------------------
function connect() {
  const scheme = location.protocol === "https:" ? "wss:" : "ws:";
  socket = new WebSocket(`${scheme}//${location.host}/ws`);
  socket.binaryType = "arraybuffer";
  socket.onopen = () => { headd.connected = true; setDaemon(headd.alive, "page connected"); };
  socket.onclose = () => {
    headd.connected = false;
    setDaemon(false, "the page lost its server; reconnecting");
    watch();
    setTimeout(connect, 1000);
  };
  socket.onmessage = (event) => {
    if (typeof event.data === "string") onJson(JSON.parse(event.data));
    else onImage(event.data);
  };
}

// When a sample of ``kind`` was taken (its age when the server sent it), and about how
// often they come: what says whether it is still known. A gap longer than the samples'
// staleness (the daemon gone, then back) counts only as that long: else a 30 s outage
// made the period 9 s, and a state 27 s old passed as known after it.
function received(kind, ageS) {
  const taken = Date.now() - 1000 * (ageS || 0);
  const last = headd.received[kind];
  const gap = last ? Math.min(Math.max(0, taken - last[0]), staleAfter(last[1])) : 0;
  headd.received[kind] = [taken, last ? Math.min(60000, 0.7 * last[1] + 0.3 * gap) : 0];
}

function staleAfter(periodMs) {
  return Math.max(STALE_MS, 3 * periodMs);
}

function fresh(kind) {
  const last = headd.received[kind];
  return !!last && Date.now() - last[0] < staleAfter(last[1]);
}

function send(request) {
  request.id = headd.nextId++;
  if (socket && socket.readyState === WebSocket.OPEN) socket.send(JSON.stringify(request));
  else showReply({ ok: false, command: request.command, error: "not connected to the server" });
  return request.id;
}

// ---- images ----------------------------------------------------------------------
const urls = { left: null, right: null };

function onImage(buffer) {
  const view = new DataView(buffer);
  const side = view.getUint8(0) === 0 ? "left" : "right";
  const length = view.getUint32(1);
  const meta = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 5, length)));
  const jpeg = new Blob([new Uint8Array(buffer, 5 + length)], { type: "image/jpeg" });
  const url = URL.createObjectURL(jpeg);
  const img = $(side);
  const old = urls[side];
  img.onload = () => { if (old) URL.revokeObjectURL(old); };
  img.src = url;
  urls[side] = url;
  headd.meta[side] = meta;
  received(side, meta.age_s);
  img.classList.remove("stale");
  headd.frames[side] += 1;
  headd.sequences[side].push(meta.sequence);
  if (headd.sequences[side].length > 20) headd.sequences[side].shift();
  headd.arrivals[side].push(Date.now());
  if (headd.arrivals[side].length > 2000) headd.arrivals[side].shift();
  $(`${side}-info`).textContent = `#${meta.sequence}, joints from the ${meta.joints_from}`;
}

$("right").addEventListener("click", (event) => {
  const img = event.currentTarget;
  const meta = headd.meta.right;
  if (!meta || !headd.known || !headd.commander) return;
  const box = img.getBoundingClientRect();
  // The pixel under the pointer, its centre at a whole number (as the camera model's).
  const u = (event.clientX - box.left) * meta.width / box.width - 0.5;
  const v = (event.clientY - box.top) * meta.height / box.height - 0.5;
  headd.lastClick = { u, v, sequence: meta.sequence, joints_deg: meta.joints_deg };
  headd.lastClick.id = send({ command: "fixate_pixel", u, v, sequence: meta.sequence });
  showReply({ command: "fixate", ok: true, reply: `fixating pixel (${u.toFixed(1)}, ${v.toFixed(1)}) of image #${meta.sequence}…` });
});

// ---- JSON: state, status, vergence, map, replies --------------------------------
function onJson(message) {
  if (message.kind === "login") {
    headd.commander = message.commander;
    $("login").textContent = message.commander ? "logged in: commands" :
      "watching (and stop) only: open the address with ?token= that headd web printed to command";
    $("login").className = message.commander ? "good" : "bad";
    watch();
    return;
  }
  if (message.kind === "reply") {
    headd.replies.push(message);
    showReply(message);
    return;
  }
  headd[message.kind] = message.data;
  received(message.kind, message.age_s);
  if (message.kind === "state") showState(message.data);
  else if (message.kind === "status") showStatus(message.data);
  else if (message.kind === "vergence") showVergence(message.data);
  else if (message.kind === "map") drawMap(message.data);
  else if (message.kind === "daemon") {
    headd.alive = message.data.alive;
    setDaemon(message.data.alive, message.data.why || "daemon answering");
  }
  watch();
}

// What is still known: the daemon answering, through the server, its state fresh. What
// is not is shown as unknown and the buttons are disabled; the stop only while the
// server or the daemon is gone (it would not arrive): a state that is late may be a head
// still moving. The vergence is known while its loop runs and its cycles come.
function watch() {
  const reachable = headd.connected && headd.alive;
  const known = reachable && fresh("state");
  headd.known = known;
  if (!known) {
    $("mode").textContent = "unknown";
    for (const row of document.querySelectorAll("#axes tr")) {
      row.querySelector(".pos").textContent = "unknown";
      row.querySelector(".flags").textContent = "unknown";
      row.querySelector(".bar span").style.display = "none";
      delete row.dataset.position;
    }
  }
  const looping = known && headd.state && LOOP_MODES.includes(headd.state.mode);
  if (!(looping && fresh("vergence"))) {
    for (const id of ["dc", "level", "converged"]) $(id).textContent = "unknown";
  }
  for (const side of ["left", "right"]) {
    if (!(known && fresh(side))) {
      $(side).classList.add("stale");
      $(`${side}-info`).textContent = "no live image";
    }
  }
  for (const button of document.querySelectorAll("#buttons button")) {
    const stop = button.dataset.command === "stop";
    button.disabled = stop ? !reachable : !known || !headd.commander;
  }
}
setInterval(watch, 250);

function setDaemon(alive, why) {
  const el = $("daemon");
  el.textContent = why;
  el.className = alive ? "good" : "bad";
}

function showStatus(status) {
  $("head").textContent = status.head || "";
  showJog(Object.keys(status.axes || {}));
}

function showState(state) {
  $("mode").textContent = state.mode + (state.fault ? ` (${state.fault.reason})` : "");
  const limits = (headd.status && headd.status.limits_deg) || {};
  const table = $("axes");
  for (const [name, axis] of Object.entries(state.axes)) {   // the axes this head has
    let row = document.getElementById(`axis-${name}`);
    if (!row) {
      row = table.insertRow();
      row.id = `axis-${name}`;
      // The name as text (it comes from the bus, not from this page): never as HTML.
      row.insertCell().textContent = name;
      for (const cls of ["pos", "track", "lim", "flags"]) row.insertCell().className = cls;
      row.querySelector(".track").innerHTML = '<div class="bar"><span></span></div>';
    }
    row.querySelector(".pos").textContent = `${axis.position_deg.toFixed(3)}°`;
    row.querySelector(".bar span").style.display = "";
    row.dataset.position = axis.position_deg;
    const lim = limits[name];
    if (lim) {
      const f = Math.min(1, Math.max(0, (axis.position_deg - lim[0]) / (lim[1] - lim[0])));
      row.querySelector(".bar span").style.left = `${(f * 100).toFixed(1)}%`;
      row.querySelector(".lim").textContent = `[${lim[0]}, ${lim[1]}]`;
    }
    const flags = [axis.homed ? "homed" : "NOT HOMED", axis.in_position ? "in position" : "moving"];
    if (axis.fault) flags.push(`fault: ${axis.fault_reason}`);
    if (axis.limit) flags.push(`${axis.limit} limit`);
    row.querySelector(".flags").textContent = flags.join(", ");
  }
}

function showVergence(cycle) {
  $("dc").textContent = cycle.dc_px === null ? "nothing confident" : `${cycle.dc_px.toFixed(2)} px`;
  $("level").textContent = cycle.level;
  $("converged").textContent = cycle.converged ? "yes" : "no";
}

// ---- the depth map: Z as the radius, azimuth as the angle (forward up) ----------
function drawMap(map) {
  const canvas = $("map");
  const g = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height, cx = w / 2, cy = h - 16;
  const cells = map.cells || [];
  const zmax = Math.max(1000, ...cells.map((c) => c.z_mm)) / 1000;
  const rings = Math.ceil(zmax);
  const scale = (Math.min(cx, cy) - 14) / rings;
  const at = (az, z) => [cx + z * scale * Math.sin(az * Math.PI / 180), cy - z * scale * Math.cos(az * Math.PI / 180)];
  g.clearRect(0, 0, w, h);
  g.strokeStyle = "#ccc"; g.fillStyle = "#888"; g.font = "10px sans-serif";
  for (let r = 1; r <= rings; r++) {
    g.beginPath(); g.arc(cx, cy, r * scale, Math.PI, 2 * Math.PI); g.stroke();
    g.fillText(`${r} m`, cx + 3, cy - r * scale + 11);
  }
  for (let az = -90; az <= 90; az += 30) {
    const [x, y] = at(az, rings);
    g.beginPath(); g.moveTo(cx, cy); g.lineTo(x, y); g.stroke();
  }
  const sorted = cells.slice().sort((a, b) => a.azimuth_deg - b.azimuth_deg);
  g.fillStyle = "#1f77b4";
  for (const c of sorted) {
    const [x, y] = at(c.azimuth_deg, c.z_mm / 1000);
    g.beginPath(); g.arc(x, y, 3, 0, 2 * Math.PI); g.fill();
  }
  $("map-info").textContent = `${cells.length} cells, ${map.status}` +
    (map.views ? `, views ${map.views_done}/${map.views}` : "");
}

// ---- commands --------------------------------------------------------------------
for (const button of document.querySelectorAll("#buttons [data-command]")) {
  button.addEventListener("click", () => send({ command: button.dataset.command }));
}

let jogAxes = "";
function showJog(axes) {
  // Only the jogs this head's axes allow: pan/tilt, and vergence with both cameras.
  const key = axes.join(",");
  if (key === jogAxes) return;
  jogAxes = key;
  const jogs = [];
  if (axes.includes("pan")) jogs.push(["pan −", { pan: -1 }], ["pan +", { pan: 1 }]);
  if (axes.includes("tilt")) jogs.push(["tilt −", { tilt: -1 }], ["tilt +", { tilt: 1 }]);
  if (axes.includes("left_vergence") && axes.includes("right_vergence")) {
    jogs.push(["vergence −", { left_vergence: -1, right_vergence: -1 }],
              ["vergence +", { left_vergence: 1, right_vergence: 1 }]);
  }
  const box = $("jog");
  box.innerHTML = "";
  for (const [label, signs] of jogs) {
    const button = document.createElement("button");
    button.textContent = label;
    button.dataset.jog = Object.keys(signs).join(",") + (Object.values(signs)[0] > 0 ? "+" : "-");
    button.addEventListener("click", () => {
      const step = parseFloat($("step").value);
      const axes = {};
      for (const [name, sign] of Object.entries(signs)) axes[name] = sign * step;
      send({ command: "move", axes });
    });
    box.appendChild(button);
  }
  watch();
}

function showReply(message) {
  const text = message.ok ? JSON.stringify(message.reply) : `error: ${message.error}`;
  $("reply").textContent = `${message.command}: ${text}`.slice(0, 600);
  $("reply").className = message.ok ? "" : "bad";
}

drawMap({ cells: [], status: "nothing measured yet" });
connect();
