// rtiflow viewer: user interface and glue (see docs/viewer.md).
//
// URL parameters: light=X,Y,Z (initial light), view=1:1|fit, bundle=<folder> (same origin;
// default: this page's folder), rbf=sigma|adaptive, mode=light|normals|layer:N, cache=MiB
// (the tile texture budget, rti-tiles.js), fallback=N (coarser tiles first on a pan; 0: off).
// Test hooks on window.rtiViewer: ready (Promise of the first complete frame), setLight(x, y, z)
// and setView(...) (Promises of the frame that shows them), getLight(), getView(), stats,
// tileRequests, tileStats and liveTiles() (the tile cache).
// Frames are drawn on demand only: after a light or view change, a resize or a tile arriving.

import { makeModel, normalizeLight } from "./rti-weights.js";
import { openBundle } from "./rti-layout.js";
import { Renderer } from "./rti-renderer.js";
import { TileStore, budgetBytes } from "./rti-tiles.js";
import { describeLight, showMetadata } from "./rti-panel.js";
import { lightAbove, lightOnDisc, setupPointer } from "./rti-input.js";
import { ModeSettings, modeProblem, modeUsesNormals, setupModeKeys, setupModePanel } from "./rti-modes.js";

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
const stats = { frames: 0, draws: 0, drawMs: 0 };
const marks = {}; // performance.now() of the steps of the first frame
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
  // The tile cache (rti-tiles.js): textures, maxTiles, budgetBytes, evicted, peakTextures, …;
  // gpuTextures counts the renderer's own createTexture/deleteTexture calls.
  get tileStats() {
    if (!state.store) return null;
    return { ...state.store.stats(), gpuTextures: state.renderer ? state.renderer.liveTextures : 0 };
  },
  liveTiles: () => (state.store ? state.store.liveKeys() : []),
  get timing() {
    const st = state.store || {};
    return { ...marks, ...(st.marks || {}), uploadMs: st.uploadMs || 0, mipmapMs: st.mipmapMs || 0, drawMs: stats.drawMs };
  },
};
// The rendering modes' parameters (rti-modes.js: ks, exp, gain, amount, radius; URL values clamped).
const modeSettings = new ModeSettings(params);
modeSettings.listeners.push(() => requestDraw());
api.setModeParams = (values) => { modeSettings.set(values); return ready.then(frame); };
api.getModeParams = () => ({ ...modeSettings.values });
api.getMode = () => state.display;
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

// fallback=N in the URL (0..4; default 0, none): on a pan, first ask for the ancestors N levels
// coarser of the tiles not loaded yet. Off by default: with software GL every partial frame
// stalls the loading (its compositor readback waits for the queued uploads), and the earlier,
// more numerous partial frames made a tour at 100 % two to three times slower
// (benchmarks/results/viewer_gigapixel.md). A site on real GPUs may want fallback=2.
const FALLBACK_DROP = (() => {
  const raw = params.get("fallback");
  const n = raw === null || raw === "" ? NaN : Number(raw);
  return Number.isInteger(n) ? Math.min(4, Math.max(0, n)) : 0;
})();

// The tiles FALLBACK_DROP levels coarser than `level` (level 0 at least) that cover the wanted
// tiles not loaded yet, unless loaded already: a DeepZoom tile (c, r) of level ℓ lies inside
// tile (c >> d, r >> d) of level ℓ − d.
function fallbackTiles(level, wanted, usable) {
  const target = Math.max(0, level - FALLBACK_DROP);
  if (target === level || state.bundle.layout.kind === "image") return [];
  const d = level - target;
  const out = new Map();
  for (const [lv, c, r] of wanted) {
    if (usable(state.store.get(lv, c, r))) continue;
    const parent = [target, c >> d, r >> d];
    const key = state.store.key(...parent);
    if (!out.has(key) && !usable(state.store.get(...parent))) out.set(key, parent);
  }
  return [...out.values()];
}

// For each wanted tile not loaded, the finest loaded ancestor and the part of the image it must
// fill there: [ancestor tile, [x0, y0, x1, y1] in image pixels]. Each stand-in is drawn only
// over the missing tile's area, so a partial frame shades every pixel once (with software GL
// a stand-in drawn whole, or several levels of them, cost a full canvas each).
function standIns(wanted, missing, usable) {
  if (!missing.size) return [];
  const { levels } = state.bundle.layout;
  const out = [];
  for (const [lv, c, r] of wanted) {
    if (!missing.has(state.store.key(lv, c, r))) continue;
    for (let d = 1; d <= lv; d++) {
      const t = state.store.get(lv - d, c >> d, r >> d);
      if (!usable(t)) continue;
      const f = levels[lv].factor, T = state.bundle.layout.tileSize;
      const { w, h } = levels[lv];
      out.push([t, [c * T * f, r * T * f, Math.min(w, (c + 1) * T) * f, Math.min(h, (r + 1) * T) * f]]);
      break;
    }
  }
  return out;
}

// Draw the part of `tile` it owns (of level `factor`), or only its part inside `clip`
// ([x0, y0, x1, y1] in image pixels).
function drawTile(tile, factor, clip = null) {
  const { s, ox, oy } = state.view;
  const b = tile.box;
  const tw = b.x1 - b.x0, th = b.y1 - b.y0;
  let [x0, y0, x1, y1] = [b.cx0, b.cy0, b.cx1, b.cy1]; // level pixels
  if (clip) {
    x0 = Math.max(x0, clip[0] / factor); y0 = Math.max(y0, clip[1] / factor);
    x1 = Math.min(x1, clip[2] / factor); y1 = Math.min(y1, clip[3] / factor);
    if (x1 <= x0 || y1 <= y0) return;
  }
  const rect = [ox + x0 * factor * s, oy + y0 * factor * s, ox + x1 * factor * s, oy + y1 * factor * s];
  const uv = [(x0 - b.x0) / tw, (y0 - b.y0) / th, (x1 - b.x0) / tw, (y1 - b.y0) / th];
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
  const needNormals = modeUsesNormals(state.display, state.model);
  const usable = (t) => t && t.ready && (!needNormals || t.normalsReady);
  const missing = new Set();
  for (const [lv, c, r] of wanted) if (!usable(store.get(lv, c, r))) missing.add(store.key(lv, c, r));
  // Coarser tiles already loaded stand in while finer ones load (kept from eviction). With
  // fallback=N, after the first frame, on a pan (the level of the last complete frame: a zoom in
  // has the tiles it zooms into as stand-ins, a zoom out asks for no more than its own level),
  // the ancestors N levels coarser of the missing tiles are fetched first.
  const patches = standIns(wanted, missing, usable);
  const fallback = state.isReady && level === state.shownLevel ? fallbackTiles(level, wanted, usable) : [];
  store.want(wanted, { normals: needNormals, fallback, keep: patches.map(([t]) => [t.level, t.col, t.row]) });
  const complete = missing.size === 0;
  state.missing = missing;
  state.needNormals = needNormals;
  updateZoomLabel();
  if (!complete) {
    const total = wanted.length * state.model.njpegs;
    $("rti-status").textContent = state.isReady ? "Loading tiles…" : `Loading ${Math.min(store.loadedPlanes(), total)} of ${total} images…`;
    // Until the first complete frame, nothing is drawn for FIRST_PARTIAL_MS: every frame shown
    // is read back by the compositor (with preserveDrawingBuffer), which waits for all queued
    // uploads and so stalls the loading; a fast load shows its first frame complete.
    const early = FIRST_PARTIAL_MS - (performance.now() - marks.start);
    if (!state.isReady && early > 0) {
      if (!state.partialTimer) state.partialTimer = setTimeout(partialDue, early);
      return;
    }
  }
  const drawStart = performance.now();
  state.renderer.begin({ light: state.light, values: modeSettings.values });
  for (const [t, box] of patches) drawTile(t, layout.levels[t.level].factor, box);
  for (const [lv, c, r] of wanted) {
    const t = store.get(lv, c, r);
    if (usable(t)) drawTile(t, layout.levels[level].factor);
  }
  $("rti-canvas").classList.remove("rti-unpainted");
  state.lastDraw = performance.now();
  stats.draws++;
  if (!complete) return;
  state.shownLevel = level;
  clearTimeout(state.partialTimer); // a complete frame needs no pending partial one
  state.partialTimer = null;
  if (!state.isReady) marks.drawn = performance.now();
  state.renderer.gl.finish();
  stats.drawMs += performance.now() - drawStart;
  stats.frames++;
  $("rti-status").textContent = "";
  const done = waiters;
  waiters = [];
  for (const w of done) w.resolve(api.getLight());
  if (!state.isReady) {
    marks.ready = performance.now();
    state.isReady = true;
    resolveReady(api.getLight());
  }
}

// A tile arrived. Redraw at once when it completes the frame; otherwise show the progress at
// most every PARTIAL_MS, so that (with software GL) drawing does not starve image decoding.
// Before the first complete frame, the first partial frame waits FIRST_PARTIAL_MS (drawFrame).
const PARTIAL_MS = 400;
const FIRST_PARTIAL_MS = 1000;
function partialDue() {
  state.partialTimer = null;
  requestDraw();
}

function onTileArrived(tile) {
  if (!tile.ready || (state.needNormals && !tile.normalsReady)) return;
  if (!state.missing) return requestDraw();
  state.missing.delete(tile.key);
  if (state.missing.size === 0) return requestDraw();
  if (state.partialTimer) return;
  const wait = PARTIAL_MS - (performance.now() - (state.lastDraw || 0));
  if (wait <= 0) return requestDraw();
  state.partialTimer = setTimeout(partialDue, wait);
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
// hemisphere seen from above (x to the right, y up), held at the pointer's lowest elevation
// (MIN_ELEVATION_DEG in rti-input.js: a point past that ring gives the light on it).
function lightFromPoint(px, py, cx, cy, radius) {
  setLightNow(...lightOnDisc(px, py, cx, cy, radius));
}

function lightFromCanvasEvent(e) {
  const rect = $("rti-canvas").getBoundingClientRect();
  lightFromPoint(e.clientX - rect.left, e.clientY - rect.top, rect.width / 2, rect.height / 2, Math.min(rect.width, rect.height) / 2);
}

// ------------------------------------------------------------------ modes and tools

// mode: light | normals | specular | gain | unsharp | relief | layer:N (rti-modes.js).
function setMode(mode) {
  if (!state.bundle) return Promise.reject(new Error("the bundle is not open yet"));
  const problem = modeProblem(mode, "normals" in state.bundle.rasters, state.model, state.layerCount);
  if (problem) return Promise.reject(new Error(`mode ${String(mode).slice(0, 40)}: ${problem}`));
  state.display = mode;
  $("rti-normals").setAttribute("aria-pressed", String(mode === "normals"));
  if (state.modePanel) state.modePanel(mode);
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

// ------------------------------------------------------------------ input

const controls = {
  active: () => !!state.bundle,
  tool: () => state.tool,
  deviceScale: (cssWidth) => state.canvasSize[0] / Math.max(1, cssWidth),
  lightAt: (e) => lightFromCanvasEvent(e),
  getLight: () => state.light.slice(),
  setLight: (x, y, z) => setLightNow(x, y, z),
  lightFromPoint,
  zoomAt,
  panBy(dx, dy) {
    state.view.ox += dx;
    state.view.oy += dy;
    state.viewMode = "free";
    clampPan();
    requestDraw();
  },
};

// An arrow key moves the light's projection by (dx, dy), never below the lowest elevation a
// drag gives (a nudge past that ring leaves the light on it).
function nudgeLight(dx, dy) {
  const [x, y] = state.light;
  setLightNow(...lightAbove(x + dx, y + dy));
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
  setupPointer($("rti-canvas"), $("rti-light"), controls);
  setLightNow(...initialLight());
  marks.start = performance.now();
  const bundle = await openBundle(params.get("bundle") || "./");
  marks.opened = performance.now();
  const kernel = params.get("rbf") === "adaptive" ? "adaptive" : "sigma";
  const model = makeModel(bundle.info, { rbfKernel: kernel });
  const layerCount = model.njpegs + ("normals" in bundle.rasters ? 1 : 0);
  state.bundle = bundle;
  state.model = model;
  state.layerCount = layerCount;
  const mode = params.get("mode");
  if (mode && !modeProblem(mode, "normals" in bundle.rasters, model, layerCount)) state.display = mode;
  else if (mode) console.warn(`ignoring mode=${mode.slice(0, 40)}: ${modeProblem(mode, "normals" in bundle.rasters, model, layerCount)}`);
  const canvas = $("rti-canvas");
  // The first frame's images are asked for before the WebGL context exists (creating it waits
  // for the GPU process): images only reach the renderer after it is set, in a later task.
  state.store = new TileStore(null, bundle.layout, bundle.base, bundle.rasters, {
    onTile: onTileArrived,
    onError: fail,
    budget: budgetBytes(params.get("cache")),
    layers: layerCount,
  });
  resizeCanvas();
  state.store.want(visibleTiles(chooseLevel()), { normals: modeUsesNormals(state.display, model) });
  marks.requested = performance.now();
  showMetadata(bundle, model, $);
  $("rti-normals").hidden = !("normals" in bundle.rasters);
  $("rti-normals").setAttribute("aria-pressed", String(state.display === "normals"));
  const modeHooks = { settings: modeSettings, setMode, getMode: () => state.display, active: () => !!state.bundle };
  state.modePanel = setupModePanel($("rti-modes"), { ...modeHooks, hasNormals: "normals" in bundle.rasters, model, layerCount });
  setupModeKeys(modeHooks);
  marks.glStart = performance.now();
  state.renderer = new Renderer(canvas, model, layerCount);
  state.store.renderer = state.renderer;
  // Compilation was only queued; link() waits for it, overlapping the downloads.
  state.renderer.link();
  marks.glDone = performance.now();
  state.renderer.setLight(model.uniforms(...state.light));
  canvas.addEventListener("webglcontextlost", (e) => {
    e.preventDefault();
    fail(new Error("The graphics context was lost; reload the page."));
  });
  new ResizeObserver(() => requestDraw()).observe(canvas);
  requestDraw();
}

start().catch(fail);
