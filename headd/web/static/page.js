// headd web: the page's script (plain JavaScript, no build step). It opens the server's
// websocket, shows what comes (images as binary messages, the rest as JSON) and sends
// the commands. window.headd holds what a test (or a curious person) may read.
// What the page no longer knows it shows as unknown, its buttons disabled: the daemon
// gone, the server gone, or a sample older than STALE_MS (or a few of its periods).
"use strict";

const STALE_MS = 1000;
const LOOP_MODES = ["fixating", "exploring"];   // the vergence loop runs in these

const RATE_WINDOW_MS = 2000;          // the rate shown: images shown over the last 2 s

const headd = {
  frames: { left: 0, right: 0, disparity: 0 },     // images received, by kind
  shown: { left: [], right: [], disparity: [] },  // when the last were shown (decoded, drawn)
  sequences: { left: [], right: [] },  // the last sequences shown
  arrivals: { left: [], right: [] },   // when the last images came (ms since the epoch)
  meta: { left: null, right: null },   // the metadata of the image shown
  state: null, status: null, vergence: null, map: null,
  lastClick: null, replies: [], nextId: 1,
  commander: false,                    // logged in: it may command (else watch, and stop)
  maxImageHz: null, imageHz: null,     // the server's most, and the rate it granted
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
// Each image is decoded off the page's thread (createImageBitmap) and drawn on its
// canvas; at most DECODING of a camera's at a time, one more waiting, replaced by any
// newer: a page slower than the images shows fewer of them, never a backlog. (One at a
// time through an <img> showed 9 a second of the 15 that came, at load 12 on 2 cores.)
const IMAGE_KINDS = ["left", "right", "disparity"];   // by the message's first byte
const DECODING = 2;
const decoding = { left: 0, right: 0, disparity: 0 };
const waiting = { left: null, right: null, disparity: null };
const drawnSequence = { left: -1, right: -1, disparity: -1 };

function show(side, jpeg, meta) {
  decoding[side] += 1;
  createImageBitmap(jpeg).then((bitmap) => {
    if (meta.sequence > drawnSequence[side] || meta.sequence < drawnSequence[side] - 1000) {
      const canvas = $(side);        // (a daemon restarted counts its frames from 0 again)
      if (canvas.width !== bitmap.width) canvas.width = bitmap.width;
      if (canvas.height !== bitmap.height) canvas.height = bitmap.height;
      canvas.getContext("2d").drawImage(bitmap, 0, 0);
      drawnSequence[side] = meta.sequence;
      headd.meta[side] = meta;       // what a click on it is reckoned with
      headd.shown[side].push(Date.now());
      if (headd.shown[side].length > 2000) headd.shown[side].shift();
    }
    bitmap.close();
  }).catch(() => {}).finally(() => {
    decoding[side] -= 1;
    const next = waiting[side];
    if (next) { waiting[side] = null; show(side, ...next); }
  });
}

// The images a second of ``side`` shown over the last ``windowMs`` (null: too few).
function rate(side, windowMs) {
  const now = Date.now();
  const times = headd.shown[side].filter((t) => now - t <= windowMs);
  return times.length < 2 ? null : (times.length - 1) * 1000 / (times[times.length - 1] - times[0]);
}
headd.rate = rate;

function showRates() {
  for (const side of ["left", "right"]) {
    const fps = rate(side, RATE_WINDOW_MS);
    const asked = headd.imageHz === null ? "" : ` (asked ${headd.imageHz === 0 ? "none" : headd.imageHz.toFixed(0)})`;
    $(`${side}-rate`).textContent = `${fps === null ? "–" : fps.toFixed(1)} fps${asked}`;
  }
}
setInterval(showRates, 500);

function onImage(buffer) {
  const view = new DataView(buffer);
  const side = IMAGE_KINDS[view.getUint8(0)];
  const length = view.getUint32(1);
  const meta = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 5, length)));
  const jpeg = new Blob([new Uint8Array(buffer, 5 + length)], { type: "image/jpeg" });
  if (decoding[side] >= DECODING) waiting[side] = [jpeg, meta];
  else show(side, jpeg, meta);
  headd.frames[side] += 1;
  if (side === "disparity") {
    headd.disparity = meta;
    $("disparity-info").textContent = `pair #${meta.sequence}: ±${meta.span_px} px, ` +
      `${(100 * meta.valid).toFixed(0)} % measured (red nearer than the fixation, blue farther)`;
    return;
  }
  received(side, meta.age_s);
  $(side).classList.remove("stale");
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
  const mark = $("mark");                 // where it was clicked, until the next click
  mark.style.left = `${event.clientX - box.left}px`;
  mark.style.top = `${event.clientY - box.top}px`;
  mark.style.display = "block";
  mark.style.borderColor = "#0cf";
  $("click").className = "";
  $("click").textContent = `pixel (${u.toFixed(1)}, ${v.toFixed(1)}) of image #${meta.sequence}: fixating…`;
});

// A click's outcome, beside the images: where the pixel looks, and the depth measured
// there (or why not).
function showClick(message) {
  const click = headd.lastClick;
  const el = $("click");
  const where = click ? `pixel (${click.u.toFixed(1)}, ${click.v.toFixed(1)})` : "the click";
  const d = message.direction;
  const toward = d ? ` toward azimuth ${d.azimuth_deg.toFixed(2)}°, elevation ${d.elevation_deg.toFixed(2)}°` : "";
  const point = message.ok && message.reply && message.reply.point;
  if (point) {
    el.textContent = `${where}${toward}: Z = ${point.z_mm.toFixed(0)} mm ` +
      `(fixated at azimuth ${point.azimuth_deg.toFixed(2)}°, elevation ${point.elevation_deg.toFixed(2)}°, ` +
      `${point.cycles} cycles, residual ${point.residual_px.toFixed(2)} px)`;
  } else if (message.ok) {
    el.textContent = `${where}${toward}: aimed there (no depth on this head)`;
  } else {
    el.textContent = `${where}${toward}: ${message.error}`;
  }
  el.className = point || message.ok ? "good" : "bad";
  $("mark").style.borderColor = point || message.ok ? "#0c4" : "#e22";
}

// ---- JSON: state, status, vergence, map, replies --------------------------------
function onJson(message) {
  if (message.kind === "login") {
    headd.commander = message.commander;
    $("login").textContent = message.commander ? "logged in: commands" :
      "watching (and stop) only: open the address with ?token= that headd web printed to command";
    $("login").className = message.commander ? "good" : "bad";
    askImages();
    watch();
    return;
  }
  if (message.kind === "reply") {
    headd.replies.push(message);
    if (headd.replies.length > 200) headd.replies.shift();
    if (message.command === "images") {
      if (message.ok) [headd.imageHz, headd.maxImageHz] = [message.reply.image_hz, message.reply.max_hz];
      else showReply(message);
      return;
    }
    if (message.command === "fixate_pixel" && headd.lastClick && message.id === headd.lastClick.id) showClick(message);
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

// The images this page asks for (its own stream): the choice, "max" being all the server
// sends (the camera's rate at most).
function askImages() {
  const choice = $("image-hz").value;
  send({ command: "images", hz: choice === "max" ? "max" : parseFloat(choice) });
}
$("image-hz").addEventListener("change", askImages);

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

// ---- the depth map ----------------------------------------------------------------
// Two views of the daemon's cells: from above (range as the radius, azimuth as the
// angle, forward up) and azimuth by elevation (range as the colour, near red, far blue).
// Hovering over either shows the nearest cell's values; the links export the points.
let mapDots = [];                       // [canvas id, x, y, cell] of what was drawn

function colourOf(z, zmin, zmax) {
  const f = zmax > zmin ? (z - zmin) / (zmax - zmin) : 0.5;
  return `hsl(${(240 * f).toFixed(0)}, 80%, 45%)`;
}

function drawMap(map) {
  const cells = map.cells || [];
  mapDots = headd.mapDots = [];
  drawTop(cells);
  drawElevation(cells);
  $("map-info").textContent = `${cells.length} cells, ${map.status}` +
    (map.views ? `, views ${map.views_done}/${map.views}` : "");
  exportLinks(cells);
}

function drawTop(cells) {
  const canvas = $("map");
  const g = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height, cx = w / 2, cy = h - 16;
  const rings = Math.ceil(Math.max(1000, ...cells.map((c) => c.z_mm)) / 1000);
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
  g.fillText("seen from above", 4, 12);
  g.fillStyle = "#1f77b4";
  for (const c of cells) {
    const [x, y] = at(c.azimuth_deg, c.z_mm / 1000);
    g.beginPath(); g.arc(x, y, 3, 0, 2 * Math.PI); g.fill();
    mapDots.push(["map", x, y, c]);
  }
}

function drawElevation(cells) {
  const canvas = $("map-elevation");
  const g = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height, left = 30, bottom = h - 16;
  const span = (values, least) => {
    const lo = Math.min(-least, ...values), hi = Math.max(least, ...values);
    return [Math.floor(lo / 10) * 10, Math.ceil(hi / 10) * 10];
  };
  const [a0, a1] = span(cells.map((c) => c.azimuth_deg), 30);
  const [e0, e1] = span(cells.map((c) => c.elevation_deg), 10);
  const x = (az) => left + (az - a0) / (a1 - a0) * (w - left - 8);
  const y = (el) => bottom - (el - e0) / (e1 - e0) * (bottom - 8);
  g.clearRect(0, 0, w, h);
  g.strokeStyle = "#ccc"; g.fillStyle = "#888"; g.font = "10px sans-serif";
  for (let az = a0; az <= a1; az += 10) {
    g.beginPath(); g.moveTo(x(az), y(e0)); g.lineTo(x(az), y(e1)); g.stroke();
    if (az % 30 === 0) g.fillText(`${az}°`, x(az) - 8, h - 3);
  }
  for (let el = e0; el <= e1; el += 10) {
    g.beginPath(); g.moveTo(x(a0), y(el)); g.lineTo(x(a1), y(el)); g.stroke();
    g.fillText(`${el}°`, 2, y(el) + 3);
  }
  g.fillText("azimuth → , elevation ↑ ; colour: range (red near, blue far)", left + 4, 12);
  const zs = cells.map((c) => c.z_mm);
  const zmin = Math.min(...zs), zmax = Math.max(...zs);
  for (const c of cells) {
    const px = x(c.azimuth_deg), py = y(c.elevation_deg);
    g.fillStyle = colourOf(c.z_mm, zmin, zmax);
    g.fillRect(px - 3, py - 3, 7, 7);
    mapDots.push(["map-elevation", px, py, c]);
  }
}

function hoverMap(event) {
  const canvas = event.currentTarget;
  const box = canvas.getBoundingClientRect();
  const mx = (event.clientX - box.left) * canvas.width / box.width;
  const my = (event.clientY - box.top) * canvas.height / box.height;
  let best = null, bestD = 64;           // within 8 px
  for (const [id, x, y, c] of mapDots) {
    const d = (x - mx) ** 2 + (y - my) ** 2;
    if (id === canvas.id && d < bestD) { best = c; bestD = d; }
  }
  headd.hovered = best;
  $("map-hover").textContent = best ? `azimuth ${best.azimuth_deg.toFixed(1)}°, elevation ` +
    `${best.elevation_deg.toFixed(1)}°, range ${best.z_mm.toFixed(0)} mm` : "hover a point for its values";
}
for (const id of ["map", "map-elevation"]) $(id).addEventListener("mousemove", hoverMap);

// A cell's point in headd's world frame [mm]: x right, y up, z forward (docs/messages.md).
function pointOf(c) {
  const az = c.azimuth_deg * Math.PI / 180, el = c.elevation_deg * Math.PI / 180;
  return [c.z_mm * Math.cos(el) * Math.sin(az), c.z_mm * Math.sin(el), c.z_mm * Math.cos(el) * Math.cos(az)];
}

const exportUrls = {};
function exportLinks(cells) {
  const rows = cells.map((c) => [c.azimuth_deg, c.elevation_deg, c.z_mm, ...pointOf(c).map((v) => +v.toFixed(2))]);
  const csv = "azimuth_deg,elevation_deg,range_mm,x_mm,y_mm,z_mm\n" + rows.map((r) => r.join(",")).join("\n") + "\n";
  const ply = ["ply", "format ascii 1.0", "comment headd depth map: headd's world frame, mm (x right, y up, z forward)",
    `element vertex ${rows.length}`, "property float x", "property float y", "property float z", "end_header",
    ...rows.map((r) => r.slice(3).join(" "))].join("\n") + "\n";
  headd.exports = { csv, ply };
  for (const [kind, text, type] of [["csv", csv, "text/csv"], ["ply", ply, "text/plain"]]) {
    if (exportUrls[kind]) URL.revokeObjectURL(exportUrls[kind]);
    exportUrls[kind] = URL.createObjectURL(new Blob([text], { type }));
    $(`export-${kind}`).href = exportUrls[kind];
  }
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
    // Vergence is positive inward: + converges (nearer), − diverges (farther).
    jogs.push(["diverge", { left_vergence: -1, right_vergence: -1 }],
              ["converge", { left_vergence: 1, right_vergence: 1 }]);
  }
  const box = $("jog");
  box.innerHTML = "";
  for (const [label, signs] of jogs) {
    const button = document.createElement("button");
    button.textContent = label;
    button.dataset.jog = Object.keys(signs).join(",") + (Object.values(signs)[0] > 0 ? "+" : "-");
    button.addEventListener("click", () => jog(signs));
    box.appendChild(button);
  }
  showMoveTo(axes);
  watch();
}

function jog(signs) {
  const step = parseFloat($("step").value);
  const axes = {};
  for (const [name, sign] of Object.entries(signs)) axes[name] = sign * step;
  send({ command: "move", axes });
}

// ---- the keyboard: arrows jog, + and − converge and diverge, space or Esc stop --------
// A stop is sent at once, whatever else is on its way (the server sends it on a line of
// its own); a jog only as its button would be (enabled), and not while typing in a field.
const KEY_JOGS = {
  ArrowLeft: { pan: -1 }, ArrowRight: { pan: 1 }, ArrowDown: { tilt: -1 }, ArrowUp: { tilt: 1 },
  "+": { left_vergence: 1, right_vergence: 1 }, "=": { left_vergence: 1, right_vergence: 1 },
  "-": { left_vergence: -1, right_vergence: -1 },
};
document.addEventListener("keydown", (event) => {
  if (event.ctrlKey || event.altKey || event.metaKey) return;
  const typing = /^(INPUT|SELECT|TEXTAREA)$/.test(event.target.tagName);
  if (event.key === "Escape" || (event.key === " " && !typing)) {
    event.preventDefault();
    if (!$("buttons").querySelector('[data-command="stop"]').disabled) send({ command: "stop" });
    return;
  }
  const signs = KEY_JOGS[event.key];
  if (!signs || typing) return;
  const key = Object.keys(signs).join(",") + (Object.values(signs)[0] > 0 ? "+" : "-");
  const button = document.querySelector(`[data-jog="${key}"]`);
  event.preventDefault();
  if (button && !button.disabled) jog(signs);
});

// ---- move to: each axis's absolute angle, at a speed -----------------------------------
let moveAxes = "";
function showMoveTo(axes) {
  if (axes.join(",") === moveAxes) return;
  moveAxes = axes.join(",");
  const table = $("moveto-axes");
  table.innerHTML = "";
  for (const name of axes) {
    const row = table.insertRow();
    row.insertCell().textContent = name;
    const input = document.createElement("input");
    input.type = "number"; input.step = "any"; input.name = name; input.id = `to-${name}`;
    input.placeholder = "stay";
    row.insertCell().appendChild(input);
    row.insertCell().textContent = "deg";
  }
}

$("moveto-here").addEventListener("click", () => {
  for (const input of $("moveto-axes").querySelectorAll("input")) {
    const row = document.getElementById(`axis-${input.name}`);
    if (row && row.dataset.position !== undefined) input.value = parseFloat(row.dataset.position).toFixed(2);
  }
});

$("moveto").addEventListener("submit", (event) => {
  event.preventDefault();
  const axes = {};
  for (const input of $("moveto-axes").querySelectorAll("input")) {
    if (input.value.trim() !== "") axes[input.name] = parseFloat(input.value);
  }
  if (!Object.keys(axes).length) {
    showReply({ ok: false, command: "move", error: "give an angle to at least one axis" });
    return;
  }
  send({ command: "move", axes, relative: false, speed: parseFloat($("speed").value) });
});

function showReply(message) {
  const text = message.ok ? JSON.stringify(message.reply) : `error: ${message.error}`;
  $("reply").textContent = `${message.command}: ${text}`.slice(0, 600);
  $("reply").className = message.ok ? "" : "bad";
}

drawMap({ cells: [], status: "nothing measured yet" });
connect();
