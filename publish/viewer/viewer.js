// rtiflow viewer: user interface and glue (see docs/viewer.md).
//
// URL parameters: light=X,Y,Z (initial light), view=1:1|fit, bundle=<folder> (same origin;
// default: this page's folder), rbf=sigma|adaptive, mode=light|normals|layer:N.
// Test hooks on window.rtiViewer: ready (Promise of the first complete frame), setLight(x, y, z)
// and setView(...) (Promises of the frame that shows them), getLight(), getView(), stats.
// Frames are drawn on demand only: after a light or view change, a resize or a tile arriving.

import { makeModel, normalizeLight } from "./rti-weights.js";
import { openBundle } from "./rti-layout.js";
import { Renderer, TileStore } from "./rti-renderer.js";

const params = new URLSearchParams(location.search);
const $ = (id) => document.getElementById(id);

let resolveReady, rejectReady;
const ready = new Promise((resolve, reject) => { resolveReady = resolve; rejectReady = reject; });
ready.catch(() => {}); // the rejection is shown on the page; keep the console quiet

const state = {
  light: [0, 0, 1],
  view: { s: 1, ox: 0, oy: 0 },
  viewMode: params.get("view") === "1:1" ? "one" : "fit", // "fit" | "one" | "free"
  display: "light", // "light" | "normals" | "layer:N"
  tool: "light", // what a plain drag does: "light" | "pan"
  bundle: null,
  model: null,
  renderer: null,
  store: null,
  failed: null,
  isReady: false,
  canvasSize: [0, 0],
};
const stats = { frames: 0, draws: 0 };
let waiters = [];
let frameQueued = false;

const api = {
  ready,
  stats,
  setLight,
  getLight: () => state.light.slice(),
  setView,
  getView: () => ({ scale: state.view.s, x: -state.view.ox / state.view.s, y: -state.view.oy / state.view.s, mode: state.viewMode }),
  setMode,
  frame,
  get light() { return state.light.slice(); },
  get info() { return state.bundle && state.bundle.info; },
  get layout() { return state.bundle && state.bundle.layout; },
  get tileRequests() { return state.store ? state.store.requested : 0; },
};
window.rtiViewer = api;

// ------------------------------------------------------------------ frames

function frame() {
  if (state.failed) return Promise.reject(state.failed);
  return new Promise((resolve, reject) => {
    waiters.push({ resolve, reject });
    requestDraw();
  });
}

function requestDraw() {
  if (frameQueued || !state.renderer) return;
  frameQueued = true;
  requestAnimationFrame(drawFrame);
  setTimeout(drawFrame, 250); // background tabs get no animation frames
}

function visibleTiles(level) {
  const { layout } = state.bundle;
  const { w, h, cols, rows, factor } = layout.levels[level];
  const { s, ox, oy } = state.view;
  const [cw, ch] = state.canvasSize;
  const ix0 = Math.max(0, -ox / s), iy0 = Math.max(0, -oy / s);
  const ix1 = Math.min(layout.width, (cw - ox) / s), iy1 = Math.min(layout.height, (ch - oy) / s);
  if (ix1 <= ix0 || iy1 <= iy0) return [];
  const T = layout.kind === "image" ? Math.max(w, h) : layout.tileSize;
  const c0 = Math.max(0, Math.floor(ix0 / factor / T)), c1 = Math.min(cols - 1, Math.ceil(ix1 / factor / T) - 1);
  const r0 = Math.max(0, Math.floor(iy0 / factor / T)), r1 = Math.min(rows - 1, Math.ceil(iy1 / factor / T) - 1);
  const mx = (ix0 + ix1) / 2 / factor / T, my = (iy0 + iy1) / 2 / factor / T;
  const out = [];
  for (let r = r0; r <= r1; r++) for (let c = c0; c <= c1; c++) out.push([level, c, r]);
  out.sort((a, b) => Math.hypot(a[1] + 0.5 - mx, a[2] + 0.5 - my) - Math.hypot(b[1] + 0.5 - mx, b[2] + 0.5 - my));
  return out;
}

function chooseLevel() {
  const levels = state.bundle.layout.levels;
  const top = levels.length - 1;
  // The coarsest level whose pixels are no larger than a device pixel on screen.
  const drop = Math.floor(Math.log2(1 / state.view.s) + 1e-9);
  return Math.min(top, Math.max(0, top - Math.max(0, drop)));
}

function drawTile(tile, factor) {
  const { s, ox, oy } = state.view;
  const b = tile.box;
  const tw = b.x1 - b.x0, th = b.y1 - b.y0;
  const rect = [ox + b.cx0 * factor * s, oy + b.cy0 * factor * s, ox + b.cx1 * factor * s, oy + b.cy1 * factor * s];
  const uv = [(b.cx0 - b.x0) / tw, (b.cy0 - b.y0) / th, (b.cx1 - b.x0) / tw, (b.cy1 - b.y0) / th];
  state.renderer.draw(tile.tex, rect, uv, state.display);
}

function drawFrame() {
  if (!frameQueued) return;
  frameQueued = false;
  if (state.failed) return;
  resizeCanvas();
  const { layout } = state.bundle;
  const store = state.store;
  const level = chooseLevel();
  const wanted = visibleTiles(level);
  const needNormals = state.display === "normals";
  store.want(wanted, { normals: needNormals });
  const usable = (t) => t && t.ready && (!needNormals || t.normalsReady);
  state.renderer.begin();
  for (let l = 0; l < level; l++) { // coarser tiles already loaded stand in while finer ones load
    for (const [lv, c, r] of visibleTiles(l)) {
      const t = store.get(lv, c, r);
      if (usable(t)) drawTile(t, layout.levels[l].factor);
    }
  }
  let complete = true;
  for (const [lv, c, r] of wanted) {
    const t = store.get(lv, c, r);
    if (usable(t)) drawTile(t, layout.levels[level].factor);
    else complete = false;
  }
  stats.draws++;
  updateZoomLabel();
  if (!complete) {
    const total = wanted.length * state.model.njpegs;
    $("rti-status").textContent = state.isReady ? "Loading tiles…" : `Loading ${Math.min(store.loadedPlanes(), total)} of ${total} images…`;
    return;
  }
  state.renderer.gl.finish();
  stats.frames++;
  $("rti-status").textContent = "";
  const done = waiters;
  waiters = [];
  for (const w of done) w.resolve(api.getLight());
  if (!state.isReady) {
    state.isReady = true;
    resolveReady(api.getLight());
  }
}

function fail(err) {
  if (state.failed) return;
  state.failed = err instanceof Error ? err : new Error(String(err));
  const box = $("rti-error");
  box.textContent = state.failed.message;
  box.hidden = false;
  $("rti-status").textContent = "";
  for (const w of waiters) w.reject(state.failed);
  waiters = [];
  rejectReady(state.failed);
}

// ------------------------------------------------------------------ view

function fitScale() {
  const [cw, ch] = state.canvasSize;
  const { width, height } = state.bundle.info;
  return Math.min(cw / width, ch / height) || 1;
}

function applyViewMode() {
  const [cw, ch] = state.canvasSize;
  const { width, height } = state.bundle.info;
  if (state.viewMode === "one") {
    state.view = { s: 1, ox: 0, oy: 0 };
  } else if (state.viewMode === "fit") {
    const s = fitScale() * 0.96;
    state.view = { s, ox: (cw - width * s) / 2, oy: (ch - height * s) / 2 };
  }
}

function resizeCanvas() {
  const canvas = $("rti-canvas");
  const dpr = window.devicePixelRatio || 1;
  const cw = Math.max(1, Math.round(canvas.clientWidth * dpr)), ch = Math.max(1, Math.round(canvas.clientHeight * dpr));
  if (cw === state.canvasSize[0] && ch === state.canvasSize[1]) return;
  const [pw, ph] = state.canvasSize;
  canvas.width = cw;
  canvas.height = ch;
  state.canvasSize = [cw, ch];
  if (state.viewMode === "free") {
    state.view.ox += (cw - pw) / 2;
    state.view.oy += (ch - ph) / 2;
  } else {
    applyViewMode();
  }
}

function scaleLimits() {
  const fit = fitScale();
  return [Math.min(fit, 1) * 0.5, Math.max(fit * 2, 8)];
}

function clampPan() {
  const [cw, ch] = state.canvasSize;
  const { width, height } = state.bundle.info;
  const v = state.view;
  v.ox = Math.min(cw - (width * v.s) / 2, Math.max(-(width * v.s) / 2, v.ox));
  v.oy = Math.min(ch - (height * v.s) / 2, Math.max(-(height * v.s) / 2, v.oy));
}

function zoomAt(factor, cx, cy) {
  if (!state.bundle) return;
  const [lo, hi] = scaleLimits();
  const v = state.view;
  const s = Math.min(hi, Math.max(lo, v.s * factor));
  v.ox = cx - ((cx - v.ox) * s) / v.s;
  v.oy = cy - ((cy - v.oy) * s) / v.s;
  v.s = s;
  state.viewMode = "free";
  clampPan();
  requestDraw();
}

function zoomCentre(factor) {
  zoomAt(factor, state.canvasSize[0] / 2, state.canvasSize[1] / 2);
}

// setView("fit") | setView("1:1") | setView({scale, x, y}): scale in device pixels per image
// pixel, (x, y) the image point at the canvas's top-left corner.
function setView(view) {
  return ready.then(() => {
    if (view === "fit" || view === "1:1") {
      state.viewMode = view === "fit" ? "fit" : "one";
      applyViewMode();
    } else {
      const s = Number(view.scale);
      if (!(s > 0)) throw new Error("setView: scale must be positive");
      state.viewMode = "free";
      state.view = { s, ox: -Number(view.x || 0) * s, oy: -Number(view.y || 0) * s };
    }
    return frame();
  });
}

function updateZoomLabel() {
  $("rti-zoom-level").textContent = `${Math.round(state.view.s * 100)}%`;
}

// ------------------------------------------------------------------ light

function describeLight([x, y, z]) {
  const elevation = Math.round((Math.asin(Math.min(1, Math.max(-1, z))) * 180) / Math.PI);
  if (Math.hypot(x, y) < 0.05) return "light from the front";
  const names = ["right", "upper right", "top", "upper left", "left", "lower left", "bottom", "lower right"];
  const octant = Math.round(((Math.atan2(y, x) * 180) / Math.PI + 360) % 360 / 45) % 8;
  return `light from the ${names[octant]}, ${elevation}° above the surface`;
}

function updateLightWidget() {
  const [x, y] = state.light;
  const dot = $("rti-light-dot"), ray = $("rti-light-ray");
  dot.setAttribute("cx", String(50 + 44 * x));
  dot.setAttribute("cy", String(50 - 44 * y));
  ray.setAttribute("x2", String(50 + 44 * x));
  ray.setAttribute("y2", String(50 - 44 * y));
  $("rti-light").setAttribute("aria-valuetext", describeLight(state.light));
}

function setLightNow(x, y, z) {
  state.light = normalizeLight(x, y, z);
  updateLightWidget();
  if (state.renderer) {
    state.renderer.setLight(state.model.uniforms(...state.light));
    requestDraw();
  }
}

function setLight(x, y, z) {
  try {
    setLightNow(Number(x), Number(y), Number(z));
  } catch (err) {
    return Promise.reject(err);
  }
  return ready.then(frame);
}

// Map a point in an element to a light: the disc of radius R around the centre is the
// hemisphere seen from above (x to the right, y up), outside it the light is at the horizon.
function lightFromPoint(px, py, cx, cy, radius) {
  let x = (px - cx) / radius, y = -(py - cy) / radius;
  const r = Math.hypot(x, y);
  if (r > 1) { x /= r; y /= r; }
  const z = Math.sqrt(Math.max(0, 1 - x * x - y * y));
  setLightNow(x, y, Math.max(z, 1e-6));
}

function lightFromCanvasEvent(e) {
  const rect = $("rti-canvas").getBoundingClientRect();
  lightFromPoint(e.clientX - rect.left, e.clientY - rect.top, rect.width / 2, rect.height / 2, Math.min(rect.width, rect.height) / 2);
}

// ------------------------------------------------------------------ modes and tools

function setMode(mode) {
  if (mode === "normals" && !(state.bundle && "normals" in state.bundle.rasters)) {
    return Promise.reject(new Error("this bundle has no normals image"));
  }
  if (mode !== "light" && mode !== "normals" && !/^layer:\d+$/.test(mode)) {
    return Promise.reject(new Error(`unknown mode ${mode}`));
  }
  state.display = mode;
  $("rti-normals").setAttribute("aria-pressed", String(mode === "normals"));
  return ready.then(frame);
}

function setTool(tool) {
  state.tool = tool;
  $("rti-mode-light").setAttribute("aria-pressed", String(tool === "light"));
  $("rti-mode-pan").setAttribute("aria-pressed", String(tool === "pan"));
  $("rti-canvas").classList.toggle("rti-panning", tool === "pan");
}

function toggleInfo(show) {
  const panel = $("rti-info");
  const visible = show === undefined ? panel.hidden : show;
  panel.hidden = !visible;
  $("rti-info-button").setAttribute("aria-expanded", String(visible));
}

// ------------------------------------------------------------------ pointer input

function setupPointer() {
  const canvas = $("rti-canvas");
  const pointers = new Map();
  let action = null; // "light" | "pan" | "pinch"
  let pinch = null;
  const devicePoint = (e) => {
    const rect = canvas.getBoundingClientRect();
    const dpr = state.canvasSize[0] / Math.max(1, rect.width);
    return [(e.clientX - rect.left) * dpr, (e.clientY - rect.top) * dpr];
  };
  const pinchState = () => {
    const pts = [...pointers.values()];
    return {
      cx: (pts[0][0] + pts[1][0]) / 2, cy: (pts[0][1] + pts[1][1]) / 2,
      d: Math.hypot(pts[0][0] - pts[1][0], pts[0][1] - pts[1][1]) || 1,
    };
  };
  canvas.addEventListener("pointerdown", (e) => {
    if (!state.bundle) return;
    canvas.setPointerCapture(e.pointerId);
    canvas.focus({ preventScroll: true });
    pointers.set(e.pointerId, devicePoint(e));
    if (pointers.size === 2) {
      action = "pinch";
      pinch = pinchState();
    } else if (pointers.size === 1) {
      const pan = state.tool === "pan" || e.shiftKey || e.button === 1 || e.button === 2;
      action = pan ? "pan" : "light";
      if (action === "light") lightFromCanvasEvent(e);
      canvas.classList.toggle("rti-grabbing", pan);
    }
    e.preventDefault();
  });
  canvas.addEventListener("pointermove", (e) => {
    if (!pointers.has(e.pointerId)) return;
    const prev = pointers.get(e.pointerId);
    const now = devicePoint(e);
    pointers.set(e.pointerId, now);
    if (action === "pinch" && pointers.size >= 2) {
      const next = pinchState();
      state.view.ox += next.cx - pinch.cx;
      state.view.oy += next.cy - pinch.cy;
      zoomAt(next.d / pinch.d, next.cx, next.cy);
      pinch = next;
    } else if (action === "pan") {
      state.view.ox += now[0] - prev[0];
      state.view.oy += now[1] - prev[1];
      state.viewMode = "free";
      clampPan();
      requestDraw();
    } else if (action === "light") {
      lightFromCanvasEvent(e);
    }
  });
  const end = (e) => {
    pointers.delete(e.pointerId);
    if (pointers.size === 0) action = null;
    else if (action === "pinch") action = "pan";
    canvas.classList.remove("rti-grabbing");
  };
  canvas.addEventListener("pointerup", end);
  canvas.addEventListener("pointercancel", end);
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    const unit = e.deltaMode === 1 ? 16 : e.deltaMode === 2 ? 400 : 1;
    const [px, py] = devicePoint(e);
    zoomAt(Math.exp(-e.deltaY * unit * 0.0015), px, py);
  }, { passive: false });
  canvas.addEventListener("dblclick", (e) => {
    const [px, py] = devicePoint(e);
    zoomAt(e.shiftKey ? 0.5 : 2, px, py);
  });

  const widget = $("rti-light");
  let widgetDrag = false;
  const fromWidget = (e) => {
    const rect = widget.querySelector("svg").getBoundingClientRect();
    lightFromPoint(e.clientX - rect.left, e.clientY - rect.top, rect.width / 2, rect.height / 2, rect.width * 0.44);
  };
  widget.addEventListener("pointerdown", (e) => {
    widget.setPointerCapture(e.pointerId);
    widgetDrag = true;
    fromWidget(e);
    e.preventDefault();
  });
  widget.addEventListener("pointermove", (e) => { if (widgetDrag) fromWidget(e); });
  widget.addEventListener("pointerup", () => { widgetDrag = false; });
  widget.addEventListener("pointercancel", () => { widgetDrag = false; });
}

function nudgeLight(dx, dy) {
  let [x, y] = state.light;
  x += dx; y += dy;
  const r = Math.hypot(x, y);
  if (r > 1) { x /= r; y /= r; }
  setLightNow(x, y, Math.max(1e-6, Math.sqrt(Math.max(0, 1 - x * x - y * y))));
}

function setupKeys() {
  document.addEventListener("keydown", (e) => {
    if (e.ctrlKey || e.metaKey || e.altKey || !state.bundle) return;
    const step = e.shiftKey ? 0.2 : 0.05;
    const keys = {
      ArrowLeft: () => nudgeLight(-step, 0), ArrowRight: () => nudgeLight(step, 0),
      ArrowUp: () => nudgeLight(0, step), ArrowDown: () => nudgeLight(0, -step),
      "+": () => zoomCentre(1.25), "=": () => zoomCentre(1.25), "-": () => zoomCentre(0.8),
      0: () => setView("fit"), 1: () => setView("1:1"),
      l: () => setTool("light"), p: () => setTool("pan"), r: () => setLightNow(0, 0, 1),
      i: () => toggleInfo(), n: () => { if ("normals" in state.bundle.rasters) setMode(state.display === "normals" ? "light" : "normals"); },
      Escape: () => toggleInfo(false),
    };
    const action = keys[e.key];
    if (action) {
      action();
      e.preventDefault();
    }
  });
}

function setupButtons() {
  $("rti-mode-light").addEventListener("click", () => setTool("light"));
  $("rti-mode-pan").addEventListener("click", () => setTool("pan"));
  $("rti-zoom-in").addEventListener("click", () => zoomCentre(1.5));
  $("rti-zoom-out").addEventListener("click", () => zoomCentre(1 / 1.5));
  $("rti-fit").addEventListener("click", () => setView("fit"));
  $("rti-one").addEventListener("click", () => setView("1:1"));
  $("rti-reset").addEventListener("click", () => setLightNow(0, 0, 1));
  $("rti-normals").addEventListener("click", () => setMode(state.display === "normals" ? "light" : "normals"));
  $("rti-info-button").addEventListener("click", () => toggleInfo());
  $("rti-info-close").addEventListener("click", () => toggleInfo(false));
}

// ------------------------------------------------------------------ metadata (as text only)

const LABELS = [
  ["object", "Object"], ["institution", "Institution"], ["creator", "Creator"],
  ["capture_date", "Captured"], ["licence", "Licence"], ["credit", "Credit"], ["description", "Description"],
];

function addRow(list, label, value) {
  const dt = document.createElement("dt");
  const dd = document.createElement("dd");
  dt.textContent = label;
  dd.textContent = value;
  list.append(dt, dd);
}

function textOf(value) {
  return typeof value === "string" ? value : typeof value === "number" && Number.isFinite(value) ? String(value) : null;
}

function showMetadata(bundle, model) {
  const meta = bundle.metadata && typeof bundle.metadata === "object" ? bundle.metadata : {};
  const title = textOf(meta.title) || "Relightable image";
  $("rti-title").textContent = title;
  document.title = `${title} — relightable image`;
  $("rti-subtitle").textContent = [textOf(meta.object), textOf(meta.institution)].filter(Boolean).join(" · ");
  const list = $("rti-meta");
  list.replaceChildren();
  const known = new Set(["title", ...LABELS.map(([k]) => k)]);
  for (const [key, label] of LABELS) {
    const value = textOf(meta[key]);
    if (value) addRow(list, label, value);
  }
  for (const [key, raw] of Object.entries(meta)) {
    const value = textOf(raw);
    if (!known.has(key) && value) addRow(list, key.replace(/_/g, " "), value);
  }
  if (!list.children.length) addRow(list, "Object", title);
  const tech = $("rti-tech");
  tech.replaceChildren();
  const names = { ptm: "PTM", hsh: "HSH", sh: "SH", rbf: "RBF", bilinear: "Bilinear" };
  addRow(tech, "Encoding", `${names[model.type]} · ${model.colorspace.toUpperCase()} · ${model.nplanes} planes`);
  addRow(tech, "Size", `${model.width} × ${model.height} px`);
  addRow(tech, "Layout", bundle.layout.kind === "deepzoom" ? `DeepZoom, ${bundle.layout.levels.length} levels` : "single images");
  if (model.type === "rbf") {
    addRow(tech, "Light model", model.kernel === "sigma" ? `Gaussian, σ = ${bundle.info.sigma}` : "adaptive (OpenLIME)");
  }
}

// ------------------------------------------------------------------ start

function initialLight() {
  const raw = params.get("light");
  if (!raw) return [0, 0, 1];
  const v = raw.split(",").map(Number);
  if (v.length === 3 && v.every(Number.isFinite) && Math.hypot(...v) > 1e-9) return v;
  console.warn(`ignoring light=${raw}: expected three numbers X,Y,Z`);
  return [0, 0, 1];
}

async function start() {
  setupButtons();
  setupKeys();
  setupPointer();
  setLightNow(...initialLight());
  const bundle = await openBundle(params.get("bundle") || "./");
  const kernel = params.get("rbf") === "adaptive" ? "adaptive" : "sigma";
  const model = makeModel(bundle.info, { rbfKernel: kernel });
  const layerCount = model.njpegs + ("normals" in bundle.rasters ? 1 : 0);
  state.bundle = bundle;
  state.model = model;
  showMetadata(bundle, model);
  $("rti-normals").hidden = !("normals" in bundle.rasters);
  const mode = params.get("mode");
  if (mode === "normals" && "normals" in bundle.rasters) state.display = "normals";
  else if (mode && /^layer:\d+$/.test(mode) && Number(mode.slice(6)) < layerCount) state.display = mode;
  $("rti-normals").setAttribute("aria-pressed", String(state.display === "normals"));
  const canvas = $("rti-canvas");
  state.renderer = new Renderer(canvas, model, layerCount);
  state.renderer.setLight(model.uniforms(...state.light));
  state.store = new TileStore(state.renderer, bundle.layout, bundle.base, bundle.rasters, {
    onTile: () => requestDraw(),
    onError: fail,
  });
  canvas.addEventListener("webglcontextlost", (e) => {
    e.preventDefault();
    fail(new Error("The graphics context was lost; reload the page."));
  });
  new ResizeObserver(() => requestDraw()).observe(canvas);
  requestDraw();
}

start().catch(fail);
