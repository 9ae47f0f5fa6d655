// fm2gcs's page: the latest snapshot from /ws drawn on a canvas in local metres (east, north) about the
// first position heard; nothing queued (each frame draws the newest state), nothing fetched from the internet.
"use strict";

const OWN = ["#1f5fbf", "#2a8f3a", "#7b3fb0", "#b05f1f"];
const OTHER = "#d9822b";
const ZONE = "#c0392b";
const FENCE = "#1f6fb2";
const state = { snap: null, ref: null, scale: 0.5, cx: 0, cy: 0, drag: null, pinch: null, frames: 0, moved: false,
                labels: [], grounds: {} };  // grounds: fleet -> {version, image, ready}: its map's hillshade
window.fm2gcsStats = { ageS: null, frames: 0, vehicles: 0, snapshots: 0, trajectories: 0, groundsShown: 0, zones: 0 };

function metres(lat, lon) {  // equirectangular about the reference: a few km, centimetres of error
  const [lat0, lon0] = state.ref;
  return [(lon - lon0) * 111320 * Math.cos(lat0 * Math.PI / 180), (lat - lat0) * 110540];
}

function toScreen(x, y, canvas) {
  return [canvas.width / 2 + (x - state.cx) * state.scale, canvas.height / 2 - (y - state.cy) * state.scale];
}

function text(s) { return s === null || s === undefined ? "?" : String(s); }

function niceLength(m) {
  const p = Math.pow(10, Math.floor(Math.log10(m)));
  for (const k of [5, 2, 1]) if (k * p <= m) return k * p;
  return p;
}

function draw() {
  const canvas = document.getElementById("map");
  const ctx = canvas.getContext("2d");
  if (canvas.width !== canvas.clientWidth || canvas.height !== canvas.clientHeight) {
    canvas.width = canvas.clientWidth; canvas.height = canvas.clientHeight;
  }
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const snap = state.snap;
  state.labels = [];
  if (snap && state.ref) {
    if (!state.moved) fit(snap, canvas);
    drawGrounds(ctx, canvas, snap);
    drawTrajectories(ctx, canvas, snap);
    let c = 0;
    for (const [name, fleet] of Object.entries(snap.fleets)) drawFleet(ctx, canvas, fleet, OWN[c++ % OWN.length]);
  }
  drawScale(ctx, canvas);
  drawNorth(ctx, canvas);
  state.frames += 1;
  window.fm2gcsStats.frames = state.frames;
  requestAnimationFrame(draw);
}

function polyline(ctx, canvas, pts) {
  ctx.beginPath();
  pts.forEach(([lat, lon], k) => {
    const [x, y] = toScreen(...metres(lat, lon), canvas);
    if (k === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
  });
  ctx.stroke();
}

function ground(name, map) {  // the hillshade of a fleet's map, fetched once per map version
  let g = state.grounds[name];
  if (!g || g.version !== map.version) {
    g = state.grounds[name] = { version: map.version, image: new Image(), ready: false };
    g.image.onload = () => { g.ready = true; };
    g.image.src = `/map/${encodeURIComponent(name)}.png?v=${map.version}`;
  }
  return g;
}

function height(v, digits) {  // above the flight's ground where its map holds it, else above its home
  if (v.agl_m !== null && v.agl_m !== undefined) return `${v.agl_m.toFixed(digits)} m AGL`;
  return v.alt_rel_m === null ? "?" : `${v.alt_rel_m.toFixed(digits)} m above home`;
}

function drawGrounds(ctx, canvas, snap) {  // under everything: the ground's hillshade, then the no-fly zones
  let shown = 0, zones = 0;
  for (const [name, fleet] of Object.entries(snap.fleets)) {
    if (!fleet.map) continue;
    const [s, w, n, e] = fleet.map.bounds_deg;
    const g = ground(name, fleet.map);
    if (g.ready) {
      const [x0, y0] = toScreen(...metres(n, w), canvas), [x1, y1] = toScreen(...metres(s, e), canvas);
      ctx.save(); ctx.globalAlpha = 0.55; ctx.imageSmoothingEnabled = true;
      ctx.drawImage(g.image, x0, y0, x1 - x0, y1 - y0);
      ctx.restore();
      shown += 1;
    }
    for (const z of fleet.map.zones) {
      ctx.save();
      ctx.beginPath();
      z.outline.forEach(([lat, lon], k) => {
        const [x, y] = toScreen(...metres(lat, lon), canvas);
        if (k === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
      });
      ctx.closePath();
      const fence = z.kind === "inclusion";  // a fence to stay inside: its edge only, dashed
      const colour = fence ? FENCE : ZONE;
      if (!fence) { ctx.fillStyle = colour; ctx.globalAlpha = 0.2; ctx.fill(); }
      if (fence) ctx.setLineDash([8, 5]);
      ctx.globalAlpha = 0.9; ctx.strokeStyle = colour; ctx.lineWidth = 2; ctx.stroke();
      const [lx, ly] = toScreen(...metres(...z.outline[0]), canvas);
      ctx.fillStyle = colour; ctx.font = "12px system-ui";
      ctx.fillText(`${fence ? "fence" : "no-fly"}: ${z.name}`, lx + 4, ly - 4);
      ctx.restore();
      zones += 1;
    }
  }
  window.fm2gcsStats.groundsShown = shown;
  window.fm2gcsStats.zones = zones;
}

function drawTrajectories(ctx, canvas, snap) {
  ctx.save();
  ctx.setLineDash([6, 5]);
  ctx.lineWidth = 1.5;
  for (const tr of snap.trajectories) {
    ctx.strokeStyle = tr.fleet in snap.fleets ? OWN[Object.keys(snap.fleets).indexOf(tr.fleet) % OWN.length] : OTHER;
    polyline(ctx, canvas, tr.lla);
  }
  ctx.restore();
}

function drawFleet(ctx, canvas, fleet, colour) {
  ctx.save();
  ctx.strokeStyle = colour; ctx.globalAlpha = 0.6; ctx.lineWidth = 2;
  for (const trail of Object.values(fleet.trails)) if (trail.length > 1) polyline(ctx, canvas, trail);
  ctx.restore();
  for (const v of fleet.vehicles) {
    if (v.lat_deg === null) continue;
    const [x, y] = toScreen(...metres(v.lat_deg, v.lon_deg), canvas);
    const vel = v.velocity_ned_mps || [0, 0, 0];
    const heading = Math.atan2(vel[1], vel[0]);  // from north, clockwise
    ctx.save();
    ctx.translate(x, y); ctx.rotate(heading);
    ctx.beginPath(); ctx.moveTo(0, -11); ctx.lineTo(7, 8); ctx.lineTo(0, 4); ctx.lineTo(-7, 8); ctx.closePath();
    ctx.fillStyle = v.armed ? colour : "#fff"; ctx.strokeStyle = colour; ctx.lineWidth = 2;
    ctx.fill(); ctx.stroke();
    ctx.restore();
    ctx.fillStyle = "#111"; ctx.font = "12px system-ui";
    const agl = height(v, 0);
    const bat = v.battery_remaining === null ? "?" : Math.round(v.battery_remaining * 100);
    let ly = y - 8;  // labels of vehicles close together are stacked, not drawn over each other
    while (state.labels.some(([lx, l]) => Math.abs(lx - x) < 150 && Math.abs(l - ly) < 14)) ly += 14;
    state.labels.push([x, ly]);
    ctx.fillText(`${v.sysid} ${text(v.mode)}${v.armed ? " armed" : ""} ${agl} ${bat}%`, x + 10, ly);
  }
}

function fit(snap, canvas) {  // until the user pans or zooms: everything in view, at least 200 m across
  const pts = [];
  for (const fleet of Object.values(snap.fleets)) {
    for (const v of fleet.vehicles) if (v.lat_deg !== null) pts.push(metres(v.lat_deg, v.lon_deg));
    for (const trail of Object.values(fleet.trails)) for (const [lat, lon] of trail) pts.push(metres(lat, lon));
  }
  for (const tr of snap.trajectories) if (tr.fleet in snap.fleets) for (const [lat, lon] of tr.lla) pts.push(metres(lat, lon));
  if (!pts.length) return;
  const xs = pts.map(p => p[0]), ys = pts.map(p => p[1]);
  const [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
  state.cx = (x0 + x1) / 2; state.cy = (y0 + y1) / 2;
  state.scale = Math.min(canvas.width / Math.max(x1 - x0 + 80, 200), canvas.height / Math.max(y1 - y0 + 80, 200));
}

function drawScale(ctx, canvas) {
  const m = niceLength(120 / state.scale);
  const px = m * state.scale, x0 = 16, y0 = canvas.height - 18;
  ctx.save(); ctx.strokeStyle = "#222"; ctx.fillStyle = "#222"; ctx.lineWidth = 2;
  ctx.beginPath(); ctx.moveTo(x0, y0 - 5); ctx.lineTo(x0, y0); ctx.lineTo(x0 + px, y0); ctx.lineTo(x0 + px, y0 - 5); ctx.stroke();
  ctx.font = "12px system-ui"; ctx.fillText(m >= 1000 ? `${m / 1000} km` : `${m} m`, x0 + 4, y0 - 7);
  ctx.restore();
}

function drawNorth(ctx, canvas) {
  const x = canvas.width - 24, y = 30;
  ctx.save(); ctx.fillStyle = "#222";
  ctx.beginPath(); ctx.moveTo(x, y - 16); ctx.lineTo(x + 7, y + 4); ctx.lineTo(x - 7, y + 4); ctx.closePath(); ctx.fill();
  ctx.font = "bold 12px system-ui"; ctx.fillText("N", x - 4, y + 18);
  ctx.restore();
}

function closestTwo(vehicles) {
  let best = null;
  const placed = vehicles.filter(v => v.lat_deg !== null && v.alt_rel_m !== null && v.alt_rel_m > 12);
  for (let i = 0; i < placed.length; i++) for (let j = i + 1; j < placed.length; j++) {
    const [ax, ay] = metres(placed[i].lat_deg, placed[i].lon_deg), [bx, by] = metres(placed[j].lat_deg, placed[j].lon_deg);
    const d = Math.hypot(ax - bx, ay - by, placed[i].alt_amsl_m - placed[j].alt_amsl_m);
    if (best === null || d < best[0]) best = [d, placed[i].sysid, placed[j].sysid];
  }
  return best;
}

function button(label, onClick) {
  const b = document.createElement("button");
  b.textContent = label; b.addEventListener("click", onClick);
  return b;
}

async function command(fleet, body, what) {
  if (!window.confirm(`${what}?`)) return;
  const answer = document.getElementById("answer");
  answer.textContent = `${what}: sent`;
  try {
    const r = await fetch("/api/command", { method: "POST", headers: { "Content-Type": "application/json", "X-FM2GCS": "1" },
                                            body: JSON.stringify({ fleet, ...body }) });
    const a = await r.json();
    answer.textContent = `${what}: ${a.status}: ${a.detail}`;
  } catch (e) {
    answer.textContent = `${what}: no answer (${e})`;
  }
}

function child(parent, tag, key, make) {  // the element of ``key`` under ``parent``, made once: a button
  let el = parent.querySelector(`:scope > [data-key="${key}"]`);  // is never replaced under the pointer
  if (!el) { el = document.createElement(tag); el.dataset.key = key; if (make) make(el); parent.append(el); }
  return el;
}

function panel(snap) {
  const bus = document.getElementById("bus");
  bus.textContent = snap.bus_online ? "bus online" : "bus offline";
  bus.classList.toggle("offline", !snap.bus_online);
  const root = document.getElementById("fleets");
  const progress = document.getElementById("progress");
  const lines = [];
  for (const [name, fleet] of Object.entries(snap.fleets)) {
    const box = child(root, "section", `fleet-${name}`);
    child(box, "h2", "title").textContent =
      `fleet ${name}: service ${fleet.service_online === null ? "?" : fleet.service_online ? "online" : "offline"}`;
    const table = child(box, "table", "vehicles", (t) => {
      t.innerHTML = "<tr><th>id</th><th>mode</th><th>armed</th><th title='above the ground where the map holds it, else above its home'>height</th><th>bat</th><th></th></tr>";
    });
    for (const v of fleet.vehicles) {
      const tr = child(table, "tr", `v${v.sysid}`, (row) => {
        for (let k = 0; k < 5; k++) row.append(document.createElement("td"));
        const td = document.createElement("td");
        for (const action of ["hold", "land", "return"]) {
          const b = button(action, () => command(name, { action, vehicle: v.sysid }, `${action} vehicle ${v.sysid}`));
          b.dataset.action = action; b.dataset.vehicle = v.sysid;
          td.append(b);
        }
        row.append(td);
      });
      for (const b of tr.querySelectorAll("button")) {
        b.disabled = fleet.commands !== true;
        b.title = b.disabled ? "this login's requests do not reach a service that takes commands" : "";
      }
      const cells = [v.sysid, text(v.mode), v.armed ? "yes" : "no", height(v, 1),
                     v.battery_remaining === null ? "?" : `${Math.round(v.battery_remaining * 100)}%`];
      cells.forEach((c, k) => { tr.children[k].textContent = c; });
    }
    const near = closestTwo(fleet.vehicles);
    child(box, "p", "closest", (p) => { p.className = "closest"; }).textContent =
      near ? `closest two above 12 m: ${near[1]} and ${near[2]}, ${near[0].toFixed(1)} m` : "closest two: none in the air";
    const flying = new Set(fleet.progress.map(l => l.flight));
    for (const l of fleet.results) flying.delete(l.flight);
    const aborts = child(box, "div", "aborts");
    for (const f of flying) child(aborts, "span", `abort-${f}`, (el) => {
      el.append(button(`abort ${f}`, () => command(name, { action: "abort", flight: f }, `abort flight ${f}`)));
    });
    for (const el of [...aborts.children]) if (!flying.has(el.dataset.key.slice(6))) el.remove();
    for (const b of aborts.querySelectorAll("button")) b.disabled = fleet.commands !== true;
    for (const l of fleet.results) lines.push(`${l.flight} ${l.status}: ${l.detail}`);
    for (const l of fleet.progress.slice(-12).reverse()) lines.push(`${l.flight}: ${l.detail}`);  // newest first
  }
  const shown = [...progress.children].map(li => li.textContent);
  if (shown.join("\n") !== lines.join("\n")) {
    progress.replaceChildren(...lines.map(t => { const li = document.createElement("li"); li.textContent = t; return li; }));
  }
}

function onSnapshot(snap) {
  state.snap = snap;
  window.fm2gcsStats.snapshots += 1;
  let newest = null, n = 0;
  for (const fleet of Object.values(snap.fleets)) for (const v of fleet.vehicles) {
    n += 1;
    if (v.lat_deg !== null && state.ref === null) state.ref = [v.lat_deg, v.lon_deg];
    const rx = v.position_rx_unix_s === null ? v.rx_unix_s : v.position_rx_unix_s;  // when the service heard it
    if (newest === null || rx > newest) newest = rx;
  }
  window.fm2gcsStats.vehicles = n;
  window.fm2gcsStats.trajectories = snap.trajectories.length;
  window.fm2gcsStats.newestRx = newest;
  window.fm2gcsStats.ageS = newest === null ? null : Date.now() / 1000 - newest;
  panel(snap);
}

function connect() {
  const ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  ws.onmessage = (e) => onSnapshot(JSON.parse(e.data));
  ws.onclose = () => {
    const bus = document.getElementById("bus");
    bus.textContent = "web server offline"; bus.classList.add("offline");
    setTimeout(connect, 1000);
  };
}

function interaction() {
  const canvas = document.getElementById("map");
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    state.moved = true;
    state.scale = Math.min(50, Math.max(0.005, state.scale * (e.deltaY < 0 ? 1.2 : 1 / 1.2)));
  }, { passive: false });
  canvas.addEventListener("pointerdown", (e) => { state.drag = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); });
  canvas.addEventListener("pointerup", () => { state.drag = null; });
  canvas.addEventListener("pointermove", (e) => {
    if (!state.drag || state.pinch) return;
    state.moved = true;
    state.cx -= (e.clientX - state.drag[0]) / state.scale; state.cy += (e.clientY - state.drag[1]) / state.scale;
    state.drag = [e.clientX, e.clientY];
  });
  canvas.addEventListener("touchmove", (e) => {
    if (e.touches.length !== 2) { state.pinch = null; return; }
    const d = Math.hypot(e.touches[0].clientX - e.touches[1].clientX, e.touches[0].clientY - e.touches[1].clientY);
    if (state.pinch) { state.moved = true; state.scale = Math.min(50, Math.max(0.005, state.scale * d / state.pinch)); }
    state.pinch = d;
  });
  canvas.addEventListener("touchend", () => { state.pinch = null; });
}

async function start() {
  const r = await fetch("/api/snapshot");
  if (r.status === 401) return;  // the login form stays
  document.getElementById("login").classList.add("hidden");
  document.getElementById("main").classList.remove("hidden");
  onSnapshot(await r.json());
  interaction();
  connect();
  requestAnimationFrame(draw);
}

document.getElementById("login-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  const r = await fetch("/login", { method: "POST", body: new URLSearchParams({ password: document.getElementById("password").value }) });
  if (r.ok) start(); else document.getElementById("login-error").textContent = "wrong password";
});
start();
