// mdpp planning service page. Hand-written, no framework, no build step, no CDN.
// The instance is kept as instance JSON (`doc`); clicks edit it, Solve posts it to /v1/plans,
// the job is polled until it ends, and the plan's path is drawn as SVG polylines.
"use strict";

const SVG = "http://www.w3.org/2000/svg";
const FINAL = ["done", "failed", "cancelled", "interrupted"];
const ROUTE_COLOURS = ["#e8590c", "#7c3aed", "#0891b2", "#be185d", "#4d7c0f", "#a16207"];

const state = {
  doc: null,        // instance JSON being edited
  map: null,        // uploaded map's description (GET /v1/maps/{id})
  mapUrl: null,     // its PNG (an object URL when a token is needed)
  job: null,        // the job shown: {id, status, ...}
  plan: null,       // its plan JSON
  added: [],        // tasks clicked after the plan: the replan's "add"
  position: null,   // the robot's position for a replan
  poll: null,
  files: [],        // object URLs to revoke
};

const $ = (id) => document.getElementById(id);

function headers(extra) {
  const token = $("token").value.trim();
  const h = Object.assign({}, extra || {});
  if (token) h.Authorization = "Bearer " + token;
  return h;
}

async function api(method, path, body) {
  const init = { method, headers: headers() };
  if (body instanceof FormData) init.body = body;
  else if (body !== undefined) {
    init.body = JSON.stringify(body);
    init.headers["Content-Type"] = "application/json";
  }
  const response = await fetch(path, init);
  let data = null;
  try { data = await response.json(); } catch (e) { data = null; }
  if (!response.ok) {
    const message = data && data.error ? data.error : response.status + " " + response.statusText;
    throw new Error(message);
  }
  return data;
}

function setStatus(text, failed) {
  const el = $("status");
  el.textContent = text;
  el.classList.toggle("failed", !!failed);
}

// --- loading ---------------------------------------------------------------------------------

function fromGeoJSON(data) {
  const doc = { name: (data.properties && data.properties.name) || "instance", obstacles: [], tasks: [] };
  const props = data.properties || {};
  if (props.robot_radius !== undefined) doc.robot_radius = props.robot_radius;
  if (props.map !== undefined) doc.map = props.map;
  for (const f of data.features || []) {
    const g = f.geometry || {}, p = f.properties || {};
    if (g.type === "Polygon" && p.role === "obstacle") doc.obstacles.push(g.coordinates[0]);
    else if (g.type === "Polygon" && p.role === "boundary") doc.boundary = g.coordinates[0];
    else if (g.type === "Point" && p.role === "start") doc.start = g.coordinates;
    else if (g.type === "Point" && p.role === "end") doc.end = g.coordinates;
    else if (g.type === "Point" && p.role === "task") {
      doc.tasks.push(p.id !== undefined ? { id: String(p.id), xy: g.coordinates } : g.coordinates);
    }
  }
  return doc;
}

async function loadInstanceFile(file) {
  try {
    const data = JSON.parse(await file.text());
    const doc = data && data.type === "FeatureCollection" ? fromGeoJSON(data) : data;
    if (!doc || typeof doc !== "object" || Array.isArray(doc)) throw new Error("not an instance object");
    if (state.map && !(typeof doc.map === "string" && doc.map.startsWith("map:"))) {
      if (doc.map !== undefined) doc.map = state.map.reference;  // its map is the uploaded one
    }
    state.doc = doc;
    if (typeof doc.map === "string" && doc.map.startsWith("map:")) await showMap(doc.map.slice(4));
    else if (doc.map === undefined) clearMap();
    resetPlan();
    setStatus(doc.map !== undefined && !String(doc.map).startsWith("map:")
      ? "This instance names a map file: upload its YAML and image." : "Instance " + (doc.name || "") + " loaded.");
  } catch (e) {
    setStatus("error: " + file.name + ": " + e.message, true);
  }
  draw();
}

async function uploadMap() {
  const yaml = $("map-yaml").files[0], image = $("map-image").files[0];
  if (!yaml || !image) return;
  const form = new FormData();
  form.append("yaml", yaml, yaml.name);
  form.append("image", image, image.name);
  setStatus("Uploading the map...");
  try {
    const info = await api("POST", "/v1/maps", form);
    await showMap(info.id);
    if (!state.doc) state.doc = { name: info.name.replace(/\.yaml$/, ""), tasks: [] };
    state.doc.map = info.reference;
    resetPlan();
    setStatus("Map " + info.name + " uploaded (" + info.reference + "). Place the start and the tasks.");
  } catch (e) {
    setStatus("error: " + e.message, true);
  }
  draw();
}

async function showMap(id) {
  state.map = await api("GET", "/v1/maps/" + id);
  if (state.mapUrl && state.mapUrl.startsWith("blob:")) URL.revokeObjectURL(state.mapUrl);
  const url = "/v1/maps/" + id + "/image.png";
  if ($("token").value.trim()) {
    const response = await fetch(url, { headers: headers() });
    state.mapUrl = URL.createObjectURL(await response.blob());
  } else state.mapUrl = url;
}

function clearMap() { state.map = null; state.mapUrl = null; }

// --- editing ----------------------------------------------------------------------------------

function mode() { return document.querySelector("input[name=mode]:checked").value; }

function worldPoint(event) {
  const svg = $("canvas"), world = $("world");
  const p = svg.createSVGPoint();
  p.x = event.clientX; p.y = event.clientY;
  const q = p.matrixTransform(world.getScreenCTM().inverse());
  const round = (v) => Math.round(v * 1000) / 1000;
  return [round(q.x), round(q.y)];
}

function onCanvasClick(event) {
  if (!state.doc) state.doc = { name: "drawn", tasks: [] };
  const xy = worldPoint(event);
  const m = mode();
  const planned = state.plan && state.job && FINAL.includes(state.job.status);
  if (m === "task") {
    if (planned) state.added.push(xy);
    else state.doc.tasks = (state.doc.tasks || []).concat([xy]);
  } else if (m === "start") {
    state.doc.start = xy;
    if (planned) resetPlan();
  } else if (m === "end") {
    state.doc.end = xy;
    if (planned) resetPlan();
  } else if (m === "position") {
    state.position = xy;
  }
  updateButtons();
  draw();
}

function resetPlan() {
  state.plan = null; state.job = null; state.added = []; state.position = null;
  setLinks(null);
  $("progress").textContent = "";
  updateButtons();
}

// --- jobs -------------------------------------------------------------------------------------

async function solve() {
  if (!state.doc) { setStatus("error: load an instance or upload a map first", true); return; }
  if (!state.doc.start && !state.doc.robots) { setStatus("error: place the start first (click mode: place the start)", true); return; }
  const body = { instance: state.doc, solver: $("solver").value, seed: Number($("seed").value || 0) };
  const limit = $("time-limit").value;
  body.time_limit = limit === "" ? null : Number(limit);
  const robots = $("robots").value;
  if (robots !== "") body.robots = Number(robots);
  await submit(() => api("POST", "/v1/plans", body));
}

async function replan() {
  if (!state.job) return;
  const events = {};
  if (state.position) events.position = state.position;
  if (state.added.length) events.add = state.added;
  const limit = $("time-limit").value;
  if (limit !== "") events.time_limit = Number(limit);
  await submit(() => api("POST", "/v1/plans/" + state.job.id + "/replan", events));
}

async function submit(post) {
  clearInterval(state.poll);
  setLinks(null);
  try {
    const created = await post();
    state.job = { id: created.id, status: created.status, kind: "solve" };
    setStatus("job " + created.id + ": " + created.status);
    updateButtons();
    state.poll = setInterval(poll, 300);
  } catch (e) {
    setStatus("error: " + e.message, true);
  }
}

async function poll() {
  const id = state.job && state.job.id;
  if (!id) return;
  let job;
  try { job = await api("GET", "/v1/plans/" + id); } catch (e) { setStatus("error: " + e.message, true); clearInterval(state.poll); return; }
  if (!state.job || state.job.id !== id) return;
  state.job = job;
  const p = job.progress || {};
  const parts = [p.stage];
  if (p.best_length !== null && p.best_length !== undefined) parts.push("best " + fmt(p.best_length));
  if (p.bound !== null && p.bound !== undefined) parts.push("bound " + fmt(p.bound));
  if (p.elapsed !== null && p.elapsed !== undefined) parts.push(p.elapsed.toFixed(1) + " s");
  $("progress").textContent = parts.filter(Boolean).join(" · ");
  if (!FINAL.includes(job.status)) {
    setStatus("job " + id + ": " + job.status);
    updateButtons();
    return;
  }
  clearInterval(state.poll);
  if (job.files && job.files["plan.json"]) {
    try {
      state.plan = await api("GET", job.files["plan.json"]);
      if (job.kind === "replan") {  // the new route replaces the old: so does its instance
        state.doc = await api("GET", "/v1/plans/" + id + "/instance.json");
        state.added = []; state.position = null;
      }
    } catch (e) { state.plan = null; }
  }
  const value = job.makespan !== null && job.makespan !== undefined ? job.makespan : job.length;
  const what = value !== null && value !== undefined
    ? "length " + fmt(value) + (job.plan_status ? " (" + job.plan_status + ")" : "") + ", " : "";
  const error = job.error ? job.error + "; " : "";
  setStatus("job " + id + ": " + error + what + job.status, job.status === "failed");
  setLinks(job);
  updateButtons();
  draw();
}

async function cancel() {
  if (!state.job) return;
  try { await api("DELETE", "/v1/plans/" + state.job.id); } catch (e) { setStatus("error: " + e.message, true); }
}

function fmt(v) { return Number(v).toFixed(Math.abs(v) >= 100 ? 2 : 3); }

function setLinks(job) {
  for (const url of state.files) URL.revokeObjectURL(url);
  state.files = [];
  const files = (job && job.files) || {};
  const nav2 = files["route.yaml"] ? "route.yaml" : Object.keys(files).find((n) => /^route\.\d+\.yaml$/.test(n));
  const links = { "download-plan": "plan.json", "download-geojson": "plan.geojson", "download-nav2": nav2 };
  for (const [id, name] of Object.entries(links)) {
    const a = $(id);
    const url = name && files[name];
    if (!url) { a.removeAttribute("href"); a.setAttribute("aria-disabled", "true"); continue; }
    a.setAttribute("aria-disabled", "false");
    a.setAttribute("download", name);
    if ($("token").value.trim()) {
      fetch(url, { headers: headers() }).then((r) => r.blob()).then((blob) => {
        const local = URL.createObjectURL(blob);
        state.files.push(local);
        a.href = local;
      });
    } else a.href = url;
  }
}

function updateButtons() {
  const running = state.job && !FINAL.includes(state.job.status);
  $("solve").disabled = !!running;
  $("cancel").disabled = !running;
  $("replan").disabled = !!running || !state.plan || !(state.added.length || state.position);
}

// --- drawing ----------------------------------------------------------------------------------

function el(name, attrs, parent) {
  const node = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (parent) parent.appendChild(node);
  return node;
}

function taskXY(t) { return Array.isArray(t) ? t : t.xy; }

function extent() {
  const xs = [], ys = [];
  const add = (p) => { if (p) { xs.push(Number(p[0])); ys.push(Number(p[1])); } };
  const d = state.doc || {};
  (d.boundary || []).forEach(add);
  (d.obstacles || []).forEach((ring) => ring.forEach(add));
  add(d.start); add(d.end);
  (d.tasks || []).forEach((t) => add(taskXY(t)));
  (d.robots || []).forEach((r) => { add(r.start); add(r.end); });
  if (state.map) {  // the part of the map that has been seen (maps are mostly unknown)
    const m = state.map;
    const k = m.known || [m.origin[0], m.origin[1],
      m.origin[0] + m.width * m.resolution, m.origin[1] + m.height * m.resolution];
    add([k[0], k[1]]);
    add([k[2], k[3]]);
  }
  if (!xs.length) return [0, 0, 100, 100];
  let [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
  const pad = Math.max(x1 - x0, y1 - y0, 1) * 0.04;
  if (x1 - x0 < 1e-9) { x0 -= 5; x1 += 5; }
  if (y1 - y0 < 1e-9) { y0 -= 5; y1 += 5; }
  return [x0 - pad, y0 - pad, x1 + pad, y1 + pad];
}

function draw() {
  const [x0, y0, x1, y1] = extent();
  const svg = $("canvas");
  svg.setAttribute("viewBox", [x0, -y1, x1 - x0, y1 - y0].join(" "));
  const size = Math.max(x1 - x0, y1 - y0);
  const r = size * 0.009;
  for (const id of ["backdrop", "shapes", "routes", "points", "labels"]) $(id).replaceChildren();
  const d = state.doc || {};
  if (state.map && state.mapUrl) {
    const m = state.map, w = m.width * m.resolution, h = m.height * m.resolution;
    el("image", { href: state.mapUrl, x: m.origin[0], y: -(m.origin[1] + h), width: w, height: h,
      preserveAspectRatio: "none", style: "image-rendering: pixelated", "data-testid": "map" }, $("backdrop"));
  }
  const pts = (ring) => ring.map((p) => p[0] + "," + p[1]).join(" ");
  if (d.boundary) el("polygon", { points: pts(d.boundary), class: "boundary", "vector-effect": "non-scaling-stroke", "stroke-width": 1.5 }, $("shapes"));
  for (const ring of d.obstacles || []) el("polygon", { points: pts(ring), class: "obstacle", "vector-effect": "non-scaling-stroke" }, $("shapes"));
  drawRoutes();
  const label = (xy, text, colour) => {
    const t = el("text", { x: xy[0] + r * 1.3, y: -xy[1] - r * 1.3, class: "label", "font-size": r * 3.2,
      "stroke-width": r * 0.6, fill: colour || "#1d2430" }, $("labels"));
    t.textContent = text;
  };
  (d.tasks || []).forEach((t, i) => {
    const xy = taskXY(t);
    el("circle", { cx: xy[0], cy: xy[1], r, fill: "#1f6feb", "data-testid": "task" }, $("points"));
    label(xy, Array.isArray(t) ? String(i) : String(t.id !== undefined ? t.id : i));
  });
  state.added.forEach((xy) => el("circle", { cx: xy[0], cy: xy[1], r, fill: "#f59e0b", "data-testid": "added-task" }, $("points")));
  const mark = (xy, fill, id, text) => {
    if (!xy) return;
    el("rect", { x: xy[0] - r * 1.3, y: xy[1] - r * 1.3, width: r * 2.6, height: r * 2.6, fill, "data-testid": id }, $("points"));
    label(xy, text, fill);
  };
  for (const robot of d.robots || []) { mark(robot.start, "#16a34a", "start", robot.id || "start"); }
  const closed = d.start && (!d.end || (d.end[0] === d.start[0] && d.end[1] === d.start[1]));
  mark(d.start, "#16a34a", "start", closed ? "S = E" : "S");
  mark(d.end && (!d.start || d.end[0] !== d.start[0] || d.end[1] !== d.start[1]) ? d.end : null, "#dc2626", "end", "E");
  if (state.position) {
    el("circle", { cx: state.position[0], cy: state.position[1], r: r * 1.5, fill: "#7c3aed", "data-testid": "position" }, $("points"));
  }
}

function drawRoutes() {
  const plan = state.plan;
  if (!plan) return;
  const paths = plan.routes ? plan.routes.map((route) => route.path) : [plan.path];
  paths.forEach((path, i) => {
    if (!path || path.length < 2) return;
    el("polyline", {
      points: path.map((p) => p[0] + "," + p[1]).join(" "),
      class: "route", stroke: ROUTE_COLOURS[i % ROUTE_COLOURS.length], "stroke-width": 3,
      "vector-effect": "non-scaling-stroke", "data-testid": "route",
    }, $("routes"));
  });
}

// --- start ------------------------------------------------------------------------------------

async function loadSolvers() {
  // The solver names are the API's own (its OpenAPI schema), so the page never lists others.
  try {
    const schema = await (await fetch("/openapi.json")).json();
    const names = schema.components.schemas.PlanRequest.properties.solver.enum;
    if (Array.isArray(names) && names.length) {
      $("solver").replaceChildren(...names.map((n) => { const o = document.createElement("option"); o.value = n; o.textContent = n; return o; }));
      $("solver").value = "auto";
    }
  } catch (e) { /* keep "auto" */ }
}

window.addEventListener("DOMContentLoaded", () => {
  $("instance-file").addEventListener("change", (e) => { if (e.target.files[0]) loadInstanceFile(e.target.files[0]); });
  $("map-yaml").addEventListener("change", uploadMap);
  $("map-image").addEventListener("change", uploadMap);
  $("canvas").addEventListener("click", onCanvasClick);
  $("solve").addEventListener("click", solve);
  $("cancel").addEventListener("click", cancel);
  $("replan").addEventListener("click", replan);
  $("clear-tasks").addEventListener("click", () => { if (state.doc) { state.doc.tasks = []; resetPlan(); draw(); } });
  loadSolvers();
  draw();
});
