// missionlog console: the page. Talks only to the console that served it (/api, /ws).
// One MapPane draws one mission (scenario layers, reward and belief heat layers, operator
// sketches and waypoints, the path and the UAS); frames from /ws (live, planning) or from
// /api/recordings/{i}/frames (replay) are applied to it with the same code.
"use strict";

const VIRIDIS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
const INFERNO = [[40, 11, 84], [120, 28, 109], [190, 55, 82], [240, 112, 32], [252, 255, 164]];
const LAYER_COLOURS = {
  structures: "#6d4c41", roads: "#424242", trails: "#c0641a", tree_canopy: "#2e7d32",
  water_bodies: "#1565c0", streams: "#29b6f6",
};

function colourAt(stops, t) {
  const x = Math.min(Math.max(t, 0), 1) * (stops.length - 1);
  const i = Math.min(Math.floor(x), stops.length - 2);
  const f = x - i;
  const a = stops[i], b = stops[i + 1];
  return [0, 1, 2].map((k) => Math.round(a[k] + (b[k] - a[k]) * f));
}

function gradientCss(stops) {
  return "linear-gradient(to right, " + stops.map((c) => `rgb(${c[0]},${c[1]},${c[2]})`).join(", ") + ")";
}

function decodeGrid(grid) {
  // A logged Grid2D: {shape: [rows, cols], dtype: "float32"|"float64", data_b64}.
  const bin = atob(grid.data_b64);
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  return grid.dtype === "float64" ? new Float64Array(bytes.buffer) : new Float32Array(bytes.buffer);
}

function el(tag, attrs, text) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
}

// A grid of values drawn as one canvas of cell quads (exact for any projected CRS: the
// corners come from the scenario's own grid, in lon/lat).
const GridHeat = L.Layer.extend({
  initialize(corners, rows, cols, options) {
    L.setOptions(this, options);
    this._corners = corners;
    this._rows = rows;
    this._cols = cols;
    this._values = null;
  },
  onAdd(map) {
    this._map = map;
    this._canvas = L.DomUtil.create("canvas", `grid-heat leaflet-zoom-hide ${this.options.className || ""}`);
    this._canvas.style.opacity = String(this.options.opacity);
    this._canvas.style.pointerEvents = "none";
    map.getPane(this.options.pane).appendChild(this._canvas);
    map.on("moveend zoomend resize viewreset", this._reset, this);
    this._reset();
  },
  onRemove(map) {
    map.off("moveend zoomend resize viewreset", this._reset, this);
    L.DomUtil.remove(this._canvas);
    this._canvas = null;
  },
  setValues(values, vmin, vmax) {
    this._values = values;
    this._vmin = vmin;
    this._vmax = vmax;
    this._redraw();
  },
  _reset() {
    if (!this._canvas) return;
    const size = this._map.getSize();
    L.DomUtil.setPosition(this._canvas, this._map.containerPointToLayerPoint([0, 0]));
    this._canvas.width = size.x;
    this._canvas.height = size.y;
    this._redraw();
  },
  _redraw() {
    if (!this._canvas) return;
    const ctx = this._canvas.getContext("2d");
    ctx.clearRect(0, 0, this._canvas.width, this._canvas.height);
    if (!this._values) return;
    const n = this._corners.lon.length;
    const xs = new Float64Array(n), ys = new Float64Array(n);
    for (let k = 0; k < n; k++) {
      const p = this._map.latLngToContainerPoint([this._corners.lat[k], this._corners.lon[k]]);
      xs[k] = p.x; ys[k] = p.y;
    }
    const span = this._vmax - this._vmin || 1;
    const stride = this._cols + 1;
    const floor = this.options.floor;
    for (let r = 0; r < this._rows; r++) {
      for (let c = 0; c < this._cols; c++) {
        const v = this._values[r * this._cols + c];
        const t = (v - this._vmin) / span;
        if (floor !== undefined && t <= floor) continue;
        const [R, G, B] = colourAt(this.options.stops, t);
        const k = r * stride + c;
        const alpha = this.options.alphaByValue ? Math.min(1, Math.max(0, t)) * 0.85 : 1;
        ctx.fillStyle = `rgba(${R},${G},${B},${alpha})`;
        ctx.beginPath();
        ctx.moveTo(xs[k], ys[k]);
        ctx.lineTo(xs[k + 1], ys[k + 1]);
        ctx.lineTo(xs[k + stride + 1], ys[k + stride + 1]);
        ctx.lineTo(xs[k + stride], ys[k + stride]);
        ctx.closePath();
        ctx.fill();
      }
    }
  },
});

function legendControl(title, stops) {
  const ctl = L.control({ position: "bottomright" });
  ctl.onAdd = () => {
    const div = L.DomUtil.create("div", "legend");
    div.innerHTML = "";
    div.appendChild(el("div", {}, title));
    const bar = el("div", { class: "bar" });
    bar.style.background = gradientCss(stops);
    div.appendChild(bar);
    const ends = el("div", { class: "ends" });
    ctl.lo = el("span", {}, "-");
    ctl.hi = el("span", {}, "-");
    ends.appendChild(ctl.lo);
    ends.appendChild(ctl.hi);
    div.appendChild(ends);
    return div;
  };
  ctl.setRange = (lo, hi) => {
    if (ctl.lo) { ctl.lo.textContent = lo.toPrecision(3); ctl.hi.textContent = hi.toPrecision(3); }
  };
  return ctl;
}

class MapPane {
  constructor(id, scenario, options) {
    this.scenario = scenario;
    this.id = id;
    this.container = document.getElementById(id);
    const map = L.map(id, { zoomAnimation: false, fadeAnimation: false, markerZoomAnimation: false,
      zoomSnap: 0.25, preferCanvas: false, attributionControl: !!scenario.tiles });
    this.map = map;
    map.fitBounds(scenario.bounds, { padding: [8, 8] });
    const overlays = {};
    if (scenario.tiles) {
      L.tileLayer(scenario.tiles, { maxZoom: 19, attribution: "basemap: --tiles" }).addTo(map);
    }
    map.createPane("heat").style.zIndex = 350;
    map.createPane("belief").style.zIndex = 360;
    const g = scenario.grid;
    this.reward = new GridHeat(scenario.corners, g.rows, g.cols, { pane: "heat", opacity: 0.55, stops: VIRIDIS, className: "reward-heat" });
    this.reward.addTo(map);
    overlays["reward map (heat)"] = this.reward;
    this.belief = new GridHeat(scenario.corners, g.rows, g.cols, { pane: "belief", opacity: 1, stops: INFERNO, floor: 0.002, alphaByValue: true, className: "belief-heat" });
    this.belief.addTo(map);
    overlays["belief over the target (heat)"] = this.belief;
    for (const feat of scenario.layers.features) {
      const name = feat.properties.name;
      const colour = LAYER_COLOURS[name] || "#7b1fa2";
      const layer = L.geoJSON(feat, { style: { color: colour, weight: 0.8, opacity: 0.8, fillColor: colour, fillOpacity: 0.12 }, interactive: false });
      overlays[`cells: ${name}`] = layer;  // the cells the model sees; the map draws the layer itself (topo.js)
    }
    this.grid = this._gridLines().addTo(map);
    overlays["grid"] = this.grid;
    L.polygon(scenario.outline.map((p) => [p[1], p[0]]), { color: "#1d2430", weight: 2, fill: false, interactive: false }).addTo(map);
    const starts = L.layerGroup();
    for (const s of scenario.starts) {
      L.circleMarker([s.lat, s.lon], { radius: 6, color: "#fff", weight: 2, fillColor: "#6a1b9a", fillOpacity: 1 })
        .bindTooltip(el("span", {}, `launch: ${s.name}`), { permanent: true, direction: "right", className: "cell-label" }).addTo(starts);
    }
    starts.addTo(map);
    overlays["launch points"] = starts;
    this.operator = L.geoJSON(null, {
      filter: (f) => f.properties.kind === "sketch" || f.properties.kind === "waypoint",  // area, launches: drawn above
      style: (f) => (f.properties.kind === "waypoint"
        ? { radius: 5, weight: 1.5, color: "#fff", fillColor: f.properties.visit ? "#2e7d32" : "#c62828", fillOpacity: 1 }
        : { color: "#ef6c00", weight: 2, fillOpacity: 0.08 }),
      pointToLayer: (f, ll) => L.circleMarker(ll, { radius: 5 }),
      onEachFeature: (f, layer) => {
        // names are the operator's text: shown as text, never as HTML
        if (f.properties.kind === "sketch") layer.bindTooltip(el("span", {}, f.properties.name), { permanent: true, className: "cell-label" });
      },
    }).addTo(map);
    overlays["operator sketches and waypoints"] = this.operator;
    this.pathLine = L.polyline([], { color: "#0d47a1", weight: 3, opacity: 0.9 }).addTo(map);
    overlays["path"] = this.pathLine;
    this.drone = L.circleMarker([0, 0], { radius: 8, color: "#fff", weight: 3, fillColor: "#0d47a1", fillOpacity: 1 });
    this.fleetLayer = L.layerGroup().addTo(map);  // a fleet mission: every aircraft (/console/fleet)
    overlays["fleet: aircraft and paths"] = this.fleetLayer;
    this.layersCtl = L.control.layers(null, overlays, { collapsed: true }).addTo(map);
    L.control.scale({ imperial: false }).addTo(map);
    this.rewardLegend = legendControl("reward map (mean)", VIRIDIS);
    this.rewardLegend.addTo(map);
    this.beliefLegend = legendControl("belief P(target in cell)", INFERNO);
    this.beliefLegend.addTo(map);
    this.options = options || {};
    this.reset();
    this.topoReady = addTopoLayers(this).catch(topoFailed);
  }

  _gridLines() {
    const g = this.scenario.grid, c = this.scenario.corners, stride = g.cols + 1;
    const lines = [];
    for (let r = 0; r <= g.rows; r++) {
      lines.push([...Array(stride).keys()].map((j) => [c.lat[r * stride + j], c.lon[r * stride + j]]));
    }
    for (let j = 0; j <= g.cols; j++) {
      lines.push([...Array(g.rows + 1).keys()].map((r) => [c.lat[r * stride + j], c.lon[r * stride + j]]));
    }
    return L.polyline(lines, { color: "#55606e", weight: 0.35, opacity: 0.45, interactive: false, className: "grid-lines" });
  }

  cellCentre(r, c) {
    const k = this.scenario.corners, stride = this.scenario.grid.cols + 1;
    const idx = [r * stride + c, r * stride + c + 1, (r + 1) * stride + c, (r + 1) * stride + c + 1];
    let lat = 0, lon = 0;
    for (const i of idx) { lat += k.lat[i] / 4; lon += k.lon[i] / 4; }
    return [lat, lon];
  }

  reset() {
    this.path = [];
    this.pathLine.setLatLngs([]);
    this.belief.setValues(null, 0, 1);
    this.drone.remove();
    this.fleetLayer.clearLayers();
    this.fleet = null;
    this.revision = null;
    this.container.dataset.revision = "";
    this.container.dataset.step = "";
  }

  setPath(cells) {
    this.path = cells.map(([r, c]) => this.cellCentre(r, c));
    this.pathLine.setLatLngs(this.path);
    if (cells.length) this._moveDrone(cells[cells.length - 1]);
  }

  setFleet(aircraft) {
    // each aircraft in its colour: one line a sortie from its launch cell, and where it is, labelled
    this.fleet = aircraft;
    this.fleetLayer.clearLayers();
    let step = -1;
    for (const a of aircraft) {
      const lines = a.paths.map((p) => p.map(([r, c]) => this.cellCentre(r, c)));
      if (lines.length) L.polyline(lines, { color: a.colour, weight: 3, opacity: 0.9, className: "fleet-path" }).addTo(this.fleetLayer);
      const label = `${a.name} · sortie ${a.sortie} · battery ${a.battery === null ? "-" : a.battery} · ${a.status}`;
      L.circleMarker(this.cellCentre(...a.cell), { radius: 8, color: "#1d2430", weight: 2, fillColor: a.colour, fillOpacity: 1,
        className: "fleet-aircraft" })
        .bindTooltip(el("span", {}, label), { permanent: true, direction: "right", className: "fleet-label" })
        .addTo(this.fleetLayer);
      if (a.step !== null && a.step > step) step = a.step;
    }
    this.container.dataset.fleet = aircraft.map((a) => `${a.name}:${a.sortie}:${a.battery}:${a.cell.join(",")}`).join(" ");
    if (step >= 0) this.container.dataset.step = String(step);
  }

  _moveDrone([r, c]) {
    this.drone.setLatLng(this.cellCentre(r, c));
    if (!this.map.hasLayer(this.drone)) this.drone.addTo(this.map);
  }

  apply(frame) {
    const d = frame.data;
    switch (frame.topic) {
      case "/fusion/map": {
        const v = decodeGrid(d.reward_mean);
        let lo = Infinity, hi = -Infinity;
        for (const x of v) { if (x < lo) lo = x; if (x > hi) hi = x; }
        this.reward.setValues(v, lo, hi);
        this.rewardLegend.setRange(lo, hi);
        this.revision = d.revision;
        this.container.dataset.revision = String(d.revision);
        break;
      }
      case "/operator/geojson":
        this.operator.clearLayers();
        this.operator.addData(JSON.parse(d.geojson));
        // a sketch's feature is labelled with its observations ("Bridge (N)"); its input name is "sketch"
        this.sketchNames = JSON.parse(d.geojson).features.filter((f) => f.properties.kind === "sketch")
          .map((f) => f.properties.sketch || f.properties.name);
        break;
      case "/console/path":
        this.setPath(d.cells);
        break;
      case "/console/fleet":
        this.setFleet(d.aircraft);
        break;
      case "/uas/observation": {
        const cell = [d.robot_row, d.robot_col];
        if (this.options.live) {
          this.path.push(this.cellCentre(...cell));
          this.pathLine.setLatLngs(this.path);
        }
        this._moveDrone(cell);
        this.container.dataset.step = String(d.step);
        break;
      }
      case "/planner/belief": {
        const p = decodeGrid(d.probabilities);
        // Colours saturate at 20 times the uniform probability (or at the maximum, when higher), so
        // that an uninformed belief stays faint and a concentrated one stands out.
        let hi = 0;
        for (const x of p) if (x > hi) hi = x;
        const top = Math.max(hi, 20 / p.length);
        this.belief.setValues(p, 0, top);
        this.beliefLegend.setRange(0, top);
        this.beliefMax = hi;
        this.container.dataset.beliefStep = String(d.step);
        break;
      }
      default:
        break;
    }
  }
}

// ---------------------------------------------------------------------------------------
// The page
// ---------------------------------------------------------------------------------------
const page = { scenario: null, panes: [], mode: "planning", pendingSketch: null, logItems: new Map(), replayStep: 0 };

function setText(id, text) { document.getElementById(id).textContent = text; }

function showError(id, text) {
  const e = document.getElementById(id);
  e.textContent = text || "";
}

async function postJson(url, obj) {
  const resp = await fetch(url, { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(obj) });
  let body;
  try { body = await resp.json(); } catch (err) { body = { accepted: false, error: `HTTP ${resp.status}` }; }
  return body;
}

async function sendInput(obj, errorId) {
  showError(errorId, "");
  const ans = await postJson("/api/inputs", obj);
  if (!ans.accepted) showError(errorId, ans.error);
  return ans;
}

async function importTeamMap() {
  // The team's map (CalTopo/SARTopo, QGIS GeoJSON, Google Earth KML): POST /api/import, one answer an input.
  showError("import-error", "");
  const result = document.getElementById("import-result");
  result.textContent = "";
  const file = (document.getElementById("import-file").files || [])[0];
  if (!file) { showError("import-error", "file: choose a GeoJSON or KML export first"); return; }
  const params = new URLSearchParams({ name: file.name });
  const ipp = document.getElementById("import-ipp").value.trim();
  if (ipp) params.set("ipp_from", ipp);
  const resp = await fetch(`/api/import?${params}`, { method: "POST",
    headers: { "Content-Type": "application/octet-stream" }, body: await file.arrayBuffer() });
  let ans;
  try { ans = await resp.json(); } catch (err) { ans = { accepted: false, error: `HTTP ${resp.status}` }; }
  if (!ans.accepted) { showError("import-error", ans.error); return; }
  result.textContent = `${file.name}: ${ans.accepted_inputs} of ${ans.inputs.length} inputs accepted` +
    (ans.skipped.length ? `; skipped: ${ans.skipped.join("; ")}` : "");
  const bad = ans.inputs.filter((a) => !a.accepted);
  if (bad.length) showError("import-error", bad.map((a) => `${a.feature}: ${a.error}`).join("\n"));
}

function describeInput(raw) {
  if (raw.unparsed_line !== undefined) return `(not an input) ${String(raw.unparsed_line).slice(0, 60)}`;
  switch (raw.kind) {
    case "sketch": return `sketch "${raw.name}" (${(raw.vertices || []).length} vertices)`;
    case "observation": return `observation: ${raw.label} of "${raw.sketch}"`;
    case "priority": return `priority: ${raw.name}`;
    case "waypoint": {
      const where = raw.row !== undefined ? `cell (${raw.row}, ${raw.col})` : `${Number(raw.lat).toFixed(5)}, ${Number(raw.lon).toFixed(5)}`;
      return `${raw.visit ? "visit" : "avoid"} waypoint at ${where}`;
    }
    case "review": return `review: ${raw.verdict} the "${raw.observation}" of step ${raw.step} at (${raw.row}, ${raw.col})`;
    default: return JSON.stringify(raw).slice(0, 80);
  }
}

function logInput(msg) {
  if (msg.source === "rescuer-file") return;  // the shipped inputs: counted, not listed one by one
  const list = document.getElementById("input-log");
  const li = el("li", { class: msg.accepted ? "accepted" : "rejected", "data-index": String(msg.input_index) });
  li.appendChild(el("span", { class: "what" }, `#${msg.input_index} step ${msg.at_step}: ${describeInput(msg.raw_input)} `));
  li.appendChild(el("span", { class: "verdict" }, msg.accepted ? "accepted" : `rejected: ${msg.rejection_reason}`));
  list.insertBefore(li, list.firstChild);
  page.logItems.set(msg.input_index, li);
}

function markRevision(fmap) {
  if (fmap.input_indices.length) markInput(Math.max(...fmap.input_indices), fmap.revision);
}

function markInput(index, revision) {
  const li = page.logItems.get(index);
  if (li && !li.dataset.revision) {
    li.dataset.revision = String(revision);
    li.querySelector(".verdict").textContent = `accepted, revision ${revision}`;
  }
}

function refreshSelects() {
  const pane = page.panes[0];
  const sketches = (pane && pane.sketchNames) || [];
  const obs = document.getElementById("obs-sketch");
  const keep = obs.value;
  obs.innerHTML = "";
  for (const s of sketches) obs.appendChild(el("option", { value: s }, s));
  const want = obs.dataset.want;
  if (want && sketches.includes(want)) obs.value = want;
  else if (sketches.includes(keep)) obs.value = keep;
  const pri = document.getElementById("priority-name");
  const keepP = pri.value;
  pri.innerHTML = "";
  for (const n of page.scenario.layer_names) pri.appendChild(el("option", { value: n }, `layer: ${n}`));
  for (const s of sketches) pri.appendChild(el("option", { value: s }, `sketch: ${s}`));
  if (keepP) pri.value = keepP;
}

function showDetection(det) {
  const list = document.getElementById("detections");
  let li = list.querySelector(`li[data-step="${det.step}"]`);
  if (!li) {
    li = el("li", { "data-step": String(det.step) });
    list.insertBefore(li, list.firstChild);
  }
  li.innerHTML = "";
  li.appendChild(el("span", {}, `step ${det.step}: "${det.observation_name}" at (${det.robot.join(", ")}) -> cell (${det.cell.join(", ")}) `));
  if (det.review) {
    const r = det.review;
    const on = r.verdict === "confirm" ? `"${det.observation_name}" again` : '"nothing here"';
    li.appendChild(el("span", { class: "review" },
      `${r.verdict}ed: ${r.accepted ? `on the belief (${on} at (${det.robot.join(", ")})), input #${r.input_index}` : "rejected: " + r.error}`));
  } else if (page.mode === "live") {
    for (const verdict of ["confirm", "reject"]) {
      const b = el("button", { type: "button", class: `review-${verdict}` }, verdict);
      b.addEventListener("click", async () => {
        b.disabled = true;
        const ans = await postJson(`/api/detections/${det.step}`, { verdict });
        if (!ans.accepted) li.appendChild(el("span", { class: "error" }, ` ${ans.error}`));
      });
      li.appendChild(b);
    }
  }
}

function applyStatus(frame) {
  const d = frame.data;
  switch (frame.topic) {
    case "/console/mode": break;
    case "/fusion/map": setText("revision", String(d.revision)); markRevision(d); break;
    case "/operator/geojson": refreshSelects(); break;
    case "/operator/input":
      logInput(d);
      if (d.accepted && d.raw_input && d.raw_input.kind === "ipp") for (const p of page.panes) refreshIpp(p).catch(topoFailed);
      break;
    case "/console/revisions":
      for (const [index, revision] of Object.entries(d.by_input)) markInput(Number(index), revision);
      break;
    case "/console/undo": {
      const li = page.logItems.get(d.input_index);
      if (li) { li.classList.add("undone"); li.querySelector(".verdict").textContent = `undone (revision ${d.revision})`; }
      for (const p of page.panes) refreshIpp(p).catch(topoFailed);
      break;
    }
    case "/planner/step": break;
    case "/uas/observation":
      setText("step", String(d.step));
      if (d.battery !== null && d.battery !== undefined) setText("battery", String(d.battery));
      break;
    case "/planner/belief":
      setText("belief-max", (page.panes[0].beliefMax || 0).toFixed(4));
      break;
    case "/console/detection": showDetection(d); break;
    case "/console/fleet": showFleet(d.aircraft); break;
    case "/mission/outcome":
      setText("outcome", `${d.found ? "found" : d.reason} after ${d.steps} steps`);
      break;
    case "/console/error": setText("outcome", d.error); break;
    default: break;
  }
}

function showFleet(aircraft) {
  // the side panel: every aircraft's colour, name, sortie, battery and what it does (names are text, never HTML)
  document.getElementById("fleet-panel").hidden = false;
  const list = document.getElementById("fleet-list");
  list.innerHTML = "";
  for (const a of aircraft) {
    const li = el("li", { "data-aircraft": a.name });
    const swatch = el("span", { class: "swatch" });
    swatch.style.background = a.colour;
    li.appendChild(swatch);
    li.appendChild(el("span", {}, `${a.name}: sortie ${a.sortie}, battery ${a.battery === null ? "-" : a.battery}, ${a.status}`));
    list.appendChild(li);
  }
  setText("battery", aircraft.map((a) => `${a.name} ${a.battery === null ? "-" : a.battery}`).join(" / "));
  const steps = aircraft.map((a) => a.step).filter((t) => t !== null);
  if (steps.length) setText("step", String(Math.max(...steps)));
}

function connectWs() {
  const ws = new WebSocket(`ws://${location.host}/ws`);
  const conn = document.getElementById("conn");
  ws.onopen = () => { conn.textContent = "connected"; conn.className = "badge ok"; };
  ws.onclose = () => {
    conn.textContent = "disconnected"; conn.className = "badge down";
    if (!page.closing) setTimeout(connectWs, 1500);
  };
  ws.onerror = () => {};
  ws.onmessage = (ev) => {
    const frame = JSON.parse(ev.data);
    if (frame.topic === "/console/mode" && frame.data.mode !== page.mode) {  // a mission attached: draw it afresh
      page.closing = true;
      location.reload();
      return;
    }
    if (frame.topic === "/console/mode" && page.logItems.size) {  // a reconnect: start over from the snapshot
      document.getElementById("input-log").innerHTML = "";
      page.logItems.clear();
    }
    page.panes[0].apply(frame);
    applyStatus(frame);
    page.lastFrame = frame.topic;
  };
  page.ws = ws;
}

// --- inputs by hand -----------------------------------------------------------------------
function wireInputs() {
  const map = page.panes[0].map;
  map.pm.setGlobalOptions({ snappable: false, continueDrawing: false });
  document.getElementById("draw-sketch").addEventListener("click", () => {
    if (page.pendingSketch) { page.pendingSketch.remove(); page.pendingSketch = null; }
    map.pm.enableDraw("Polygon", { finishOn: null });
    document.getElementById("draw-sketch").classList.add("armed");
  });
  map.on("pm:create", (e) => {
    page.pendingSketch = e.layer;
    document.getElementById("draw-sketch").classList.remove("armed");
    document.getElementById("add-sketch").disabled = false;
    document.getElementById("sketch-name").focus();
  });
  document.getElementById("add-sketch").addEventListener("click", async () => {
    if (!page.pendingSketch) { showError("sketch-error", "vertices: draw the area on the map first"); return; }
    const ring = page.pendingSketch.getLatLngs()[0];
    const name = document.getElementById("sketch-name").value.trim();
    document.getElementById("obs-sketch").dataset.want = name;
    const ans = await sendInput({ kind: "sketch", name, vertices: ring.map((ll) => ({ lon: ll.lng, lat: ll.lat })) }, "sketch-error");
    if (ans.accepted) {
      page.pendingSketch.remove();
      page.pendingSketch = null;
      document.getElementById("add-sketch").disabled = true;
      document.getElementById("sketch-name").value = "";
    }
  });
  document.getElementById("add-obs").addEventListener("click", () => {
    sendInput({ kind: "observation", sketch: document.getElementById("obs-sketch").value,
      label: document.getElementById("obs-label").value }, "obs-error");
  });
  document.getElementById("add-priority").addEventListener("click", () => {
    sendInput({ kind: "priority", name: document.getElementById("priority-name").value }, "priority-error");
  });
  document.getElementById("import-map").addEventListener("click", importTeamMap);
  const place = document.getElementById("place-waypoint");
  place.addEventListener("click", () => {
    place.classList.add("armed");
    map.getContainer().style.cursor = "crosshair";
    map.once("click", async (e) => {
      place.classList.remove("armed");
      map.getContainer().style.cursor = "";
      const visit = document.querySelector("input[name=wp-kind]:checked").value === "visit";
      await sendInput({ kind: "waypoint", lon: e.latlng.lng, lat: e.latlng.lat, visit }, "waypoint-error");
    });
  });
  document.getElementById("undo").addEventListener("click", async () => {
    showError("undo-error", "");
    const ans = await postJson("/api/undo", {});
    if (!ans.accepted) showError("undo-error", ans.error);
  });
  const labels = document.getElementById("obs-label");
  for (const lab of page.scenario.labels) labels.appendChild(el("option", { value: lab }, lab));
  refreshSelects();
}

// --- flying the planned inputs -------------------------------------------------------------
function wireFly() {
  document.getElementById("fly-panel").hidden = false;
  const planner = document.getElementById("fly-planner");
  for (const name of page.scenario.planners) planner.appendChild(el("option", { value: name }, name));
  const start = document.getElementById("fly-start");
  for (const s of page.scenario.starts) start.appendChild(el("option", { value: s.name }, `from ${s.name}`));
  document.getElementById("fly").addEventListener("click", async () => {
    showError("fly-error", "");
    const body = { planner: planner.value, start: start.value || null,
      step_seconds: Number(document.getElementById("fly-step").value) };
    const k = Number(document.getElementById("fly-aircraft").value || "1");
    if (k > 1) {  // a simulated fleet: K identical aircraft from the launch point (docs/console.md)
      body.aircraft = k;
      const endurance = document.getElementById("fly-endurance").value, swap = document.getElementById("fly-swap").value;
      if (endurance !== "") body.endurance_min = Number(endurance);
      if (endurance !== "" && swap !== "") body.swap_min = Number(swap);
    }
    const ans = await postJson("/api/mission", body);
    if (!ans.started) showError("fly-error", ans.error);  // on success the page reloads into the mission
  });
}

// --- replay -------------------------------------------------------------------------------
async function showReplayStep(step) {
  page.replayStep = step;
  setText("replay-step", `step ${step}`);
  document.getElementById("slider").value = String(step);
  const sets = await Promise.all(page.scenario.recordings.map((_, i) =>
    fetch(`/api/recordings/${i}/frames?step=${step}`).then((r) => r.json())));
  if (step !== page.replayStep) return;  // a newer request is on its way
  sets.forEach((frames, i) => {
    const pane = page.panes[i];
    pane.reset();
    if (i === 0) {
      document.getElementById("input-log").innerHTML = "";
      document.getElementById("detections").innerHTML = "";
      page.logItems.clear();
      setText("outcome", "");
    }
    for (const f of frames) {
      pane.apply(f);
      if (i === 0) applyStatus(f);
    }
    pane.container.dataset.replayStep = String(step);
  });
}

function wireReplay() {
  const recs = page.scenario.recordings;
  document.getElementById("replay-panel").hidden = false;
  document.getElementById("live-panel").hidden = false;  // the detections of the left recording, up to the slider
  const slider = document.getElementById("slider");
  slider.max = String(Math.max(...recs.map((r) => r.steps)) - 1);
  slider.addEventListener("input", () => showReplayStep(Number(slider.value)));
  const play = document.getElementById("play");
  play.addEventListener("click", () => {
    if (page.timer) {
      clearInterval(page.timer); page.timer = null; play.textContent = "Play";
      return;
    }
    play.textContent = "Pause";
    page.timer = setInterval(() => {
      if (page.replayStep >= Number(slider.max)) { clearInterval(page.timer); page.timer = null; play.textContent = "Play"; return; }
      showReplayStep(page.replayStep + 1);
    }, 250);
  });
  document.getElementById("replay-info").textContent = recs.map((r, i) =>
    `${i ? "right" : "left"}: ${r.file}, ${r.planner} (${r.preset}) from ${r.start_name || "launch"}, ${r.steps} steps` +
    (r.outcome ? `, ${r.outcome.found ? "found" : r.outcome.reason}` : "") +
    (r.scenario_hash !== page.scenario.content_hash ? ` (recorded on other scenario data: ${r.scenario_name})` : "")).join("; ");
  recs.forEach((r, i) => setText(`title${i}`, `${r.planner}: ${r.file}`));
  const plan = document.getElementById("export-plan");
  if (recs.length) for (const id of ["export-plan", "export-kml", "export-gpx", "export-caltopo"]) {
    const a = document.getElementById(id);
    a.href = a.getAttribute("href") + "?recording=0";
  }
  plan.title = "flown path of the left recording";
  return showReplayStep(0);
}

async function main() {
  const scenario = await fetch("/api/scenario").then((r) => r.json());
  page.scenario = scenario;
  page.mode = scenario.mode;
  setText("scenario-name", scenario.name);
  setText("mode", scenario.mode);
  const live = scenario.mode === "live";
  if (scenario.mode === "replay" && scenario.recordings.length > 1) document.getElementById("pane1").hidden = false;
  page.panes.push(new MapPane("map0", scenario, { live }));
  if (scenario.mode === "replay") {
    document.getElementById("inputs-panel").hidden = true;
    if (scenario.recordings.length > 1) {
      page.panes.push(new MapPane("map1", scenario, { live: false }));
      const [a, b] = page.panes.map((p) => p.map);
      a.on("moveend", () => { if (!page.syncing) { page.syncing = true; b.setView(a.getCenter(), a.getZoom()); page.syncing = false; } });
      b.on("moveend", () => { if (!page.syncing) { page.syncing = true; a.setView(b.getCenter(), b.getZoom()); page.syncing = false; } });
    }
    await wireReplay();
  } else {
    if (live) {
      document.getElementById("live-panel").hidden = false;
      const lv = scenario.live || {};
      setText("title0", `live: ${lv.planner} from ${lv.start || "launch"}, ${lv.step_seconds} s a step, recording ${lv.output}`);
    } else {
      setText("title0", "planning: inputs are fused at once");
      if (scenario.can_fly) wireFly();
      // back to planning after an attached mission: say how it ended (its recording holds the rest)
      const st = await fetch("/api/state").then((r) => r.json()).catch(() => ({}));
      const o = st.mission_outcome;
      if (o) setText("outcome", `last mission: ${o.found ? "found" : o.reason} after ${o.steps} steps`);
      else if (st.mission_error) setText("outcome", `last mission: ${st.mission_error}`);
    }
    wireInputs();
    connectWs();
  }
  document.body.dataset.ready = "1";
  await Promise.all(page.panes.map((p) => p.topoReady));  // the terrain layers come in behind the mission's
  document.body.dataset.topo = "1";
}

window.addEventListener("beforeunload", () => { page.closing = true; });
main().catch((err) => { setText("outcome", `console: ${err}`); throw err; });
