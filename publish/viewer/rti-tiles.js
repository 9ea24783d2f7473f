// The tile store: loads the tiles a frame asks for, uploads them, and keeps a bounded cache.
//
// Each tile (the whole image for a flat bundle) is one TEXTURE_2D_ARRAY (rti-renderer.js). The
// cache holds at most `maxTiles` textures: the texture budget (bytes) divided by the estimated
// size of one tile's texture, (T + 2·overlap)² texels × layers × 4 bytes (RGB8 is stored as
// RGBX by most GPUs and by SwiftShader) × 4/3 (mip chain). When a texture is about to be made
// over that count, the least recently used tiles that the current frame does not protect (the
// tiles it shows and their stand-ins) and that have no load in flight are dropped: their
// textures deleted. A view that itself needs more tiles than the budget keeps them all (the
// budget is exceeded then, never a visible tile dropped). Decoded images are closed as soon as
// they are uploaded or rejected, so no image outlives its upload; queued requests for tiles
// that left the view are dropped before they start (docs/viewer.md "Tiles").

import { imageSize, loadImage } from "./rti-layout.js";

export const DEFAULT_BUDGET_MIB = 256;
export const MIN_BUDGET_MIB = 4;
export const MAX_BUDGET_MIB = 4096;

// The texture budget in bytes from a URL value in MiB ("cache=N"): clamped to
// MIN_BUDGET_MIB..MAX_BUDGET_MIB; a missing or non-finite value gives DEFAULT_BUDGET_MIB.
export function budgetBytes(raw) {
  const mib = raw === null || raw === undefined || raw === "" ? NaN : Number(raw);
  const value = Number.isFinite(mib) ? Math.min(MAX_BUDGET_MIB, Math.max(MIN_BUDGET_MIB, mib)) : DEFAULT_BUDGET_MIB;
  return Math.round(value * 1024 * 1024);
}

// Estimated GPU bytes of one tile texture of w × h texels and `layers` layers, with mipmaps.
export function textureBytes(w, h, layers) {
  return Math.ceil((w * h * layers * 4 * 4) / 3);
}

export class TileStore {
  // renderer may be null at first (set before any image arrives); layout: rti-layout.js;
  // rasters: {plane_0: file, …, normals: file}; budget: texture bytes (budgetBytes()).
  constructor(renderer, layout, base, rasters, { onTile, onError, budget = budgetBytes(null), layers = 1, concurrency = 4 } = {}) {
    this.renderer = renderer;
    this.layout = layout;
    this.base = base;
    this.planeRasters = Object.keys(rasters).filter((r) => r.startsWith("plane_"));
    this.hasNormals = "normals" in rasters;
    this.onTile = onTile;
    this.onError = onError;
    const side = layout.kind === "image" ? 0 : layout.tileSize + 2 * layout.overlap;
    this.tileBytes = layout.kind === "image" ? textureBytes(layout.width, layout.height, layers) : textureBytes(side, side, layers);
    this.budget = budget;
    this.maxTiles = Math.max(1, Math.floor(budget / this.tileBytes));
    this.concurrency = concurrency;
    this.tiles = new Map();
    this.protect = new Set(); // keys the current frame shows or stands in with
    this.queue = [];
    this.active = 0;
    this.clock = 0;
    this.requested = 0;
    this.textures = 0; // live tile textures
    this.counts = { created: 0, deleted: 0, evicted: 0, peakTextures: 0, closed: 0 };
    this.marks = { fetchMs: 0, decodeMs: 0 }; // performance.now() marks and summed times of loads
  }

  key(level, col, row) {
    return `${level}/${col}/${row}`;
  }

  get(level, col, row) {
    return this.tiles.get(this.key(level, col, row));
  }

  // Load these tiles, `list` first (in priority order: `fallback`, coarser stand-ins, before
  // `list` when given), keep `keep` (tiles drawn as stand-ins) from eviction, and drop queued
  // work for every other tile.
  want(list, { normals = false, fallback = [], keep = [] } = {}) {
    const now = ++this.clock;
    const wanted = new Set();
    for (const [level, col, row] of [...fallback, ...list]) {
      const key = this.key(level, col, row);
      wanted.add(key);
      let tile = this.tiles.get(key);
      if (!tile) {
        tile = { key, level, col, row, box: this.layout.tileBox(level, col, row), tex: null,
          loaded: new Set(), pending: new Set(), ready: false, normalsReady: false, failed: false };
        this.tiles.set(key, tile);
      }
      tile.used = now;
      const rasters = normals && this.hasNormals ? [...this.planeRasters, "normals"] : this.planeRasters;
      for (const raster of rasters) {
        if (!tile.loaded.has(raster) && !tile.pending.has(raster) && !tile.failed) {
          tile.pending.add(raster);
          this.queue.push({ tile, raster });
        }
      }
    }
    this.protect = new Set(wanted);
    for (const [level, col, row] of keep) {
      const tile = this.get(level, col, row);
      if (tile) {
        tile.used = now;
        this.protect.add(tile.key);
      }
    }
    // Queued (not started) jobs for tiles no longer wanted are dropped.
    this.queue = this.queue.filter((job) => {
      if (wanted.has(job.tile.key)) return true;
      job.tile.pending.delete(job.raster);
      return false;
    });
    this.queue.sort((a, b) => (b.tile.used - a.tile.used));
    this.forget();
    this.evict(0);
    this.pump();
  }

  pump() {
    while (this.active < this.concurrency * (this.planeRasters.length + 1) && this.queue.length) {
      const job = this.queue.shift();
      this.active++;
      this.load(job).finally(() => {
        this.active--;
        this.pump();
      });
    }
  }

  close(image) {
    if (image && typeof image.close === "function") {
      image.close();
      this.counts.closed++;
    }
  }

  async load({ tile, raster }) {
    const url = this.layout.tileUrl(this.base, raster, tile.level, tile.col, tile.row);
    this.requested++;
    const tm = this.marks;
    if (!tm.firstRequest) tm.firstRequest = performance.now();
    let image;
    try {
      image = await loadImage(url, { marks: tm });
    } catch (err) {
      tile.pending.delete(raster);
      tile.failed = true;
      this.onError(err);
      return;
    }
    tile.pending.delete(raster);
    if (this.tiles.get(tile.key) !== tile) { // forgotten meanwhile (cannot happen while pending; kept as a guard)
      this.close(image);
      return;
    }
    const { x0, y0, x1, y1 } = tile.box;
    const [iw, ih] = imageSize(image);
    if (iw !== x1 - x0 || ih !== y1 - y0) {
      this.close(image);
      tile.failed = true;
      this.onError(new Error(`${url} is ${iw}×${ih} pixels, expected ${x1 - x0}×${y1 - y0}`));
      return;
    }
    try {
      if (!tile.tex) {
        this.evict(1); // make room first: the count never passes the budget for tiles not shown
        tile.tex = this.renderer.createTexture(x1 - x0, y1 - y0);
        this.textures++;
        this.counts.created++;
        this.counts.peakTextures = Math.max(this.counts.peakTextures, this.textures);
      }
      // plane_J: plane image J; plane_J_C: channel C of it (a WebP/AVIF plane); normals: the last layer.
      const [, j, c] = raster === "normals" ? [null, this.renderer.layerCount - 1, undefined] : raster.match(/^plane_(\d+)(?:_(\d))?$/);
      const t0 = performance.now();
      if (c === undefined) this.renderer.upload(tile.tex, Number(j), image);
      else this.renderer.uploadChannel(tile.tex, Number(j), Number(c), image);
      this.uploadMs = (this.uploadMs || 0) + performance.now() - t0;
    } catch (err) {
      tile.failed = true;
      this.onError(err);
      return;
    } finally {
      this.close(image);
    }
    tile.loaded.add(raster);
    tm.lastUpload = performance.now();
    const planesDone = this.planeRasters.every((r) => tile.loaded.has(r));
    const becameReady = planesDone && (!tile.ready || raster === "normals");
    if (becameReady) {
      const t0 = performance.now();
      this.renderer.finish(tile.tex);
      this.mipmapMs = (this.mipmapMs || 0) + performance.now() - t0;
      tile.ready = true;
      tile.normalsReady = tile.loaded.has("normals");
    }
    this.onTile(tile, raster);
  }

  // Tiles that hold no texture, are not wanted and have nothing in flight are only bookkeeping:
  // forget them (a later want() makes them again).
  forget() {
    for (const tile of this.tiles.values()) {
      if (!tile.tex && tile.pending.size === 0 && !this.protect.has(tile.key)) this.tiles.delete(tile.key);
    }
  }

  // Delete the least recently used unprotected textures until `reserve` more fit the budget.
  evict(reserve) {
    if (this.textures + reserve <= this.maxTiles) return;
    const old = [...this.tiles.values()]
      .filter((t) => t.tex && !this.protect.has(t.key) && t.pending.size === 0)
      .sort((a, b) => a.used - b.used);
    for (const tile of old) {
      if (this.textures + reserve <= this.maxTiles) break;
      this.renderer.deleteTexture(tile.tex);
      tile.tex = null;
      this.tiles.delete(tile.key);
      this.textures--;
      this.counts.deleted++;
      this.counts.evicted++;
    }
  }

  loadedPlanes() {
    let n = 0;
    for (const tile of this.tiles.values()) n += [...tile.loaded].filter((r) => r !== "normals").length;
    return n;
  }

  // A read-only summary for tests and benchmarks (rtiViewer.tileStats).
  stats() {
    const byLevel = {};
    for (const tile of this.tiles.values()) if (tile.tex) byLevel[tile.level] = (byLevel[tile.level] || 0) + 1;
    return {
      textures: this.textures,
      textureBytes: this.textures * this.tileBytes,
      maxTiles: this.maxTiles,
      budgetBytes: this.budget,
      tileBytes: this.tileBytes,
      tracked: this.tiles.size,
      queued: this.queue.length,
      inFlight: this.active,
      requested: this.requested,
      byLevel,
      ...this.counts,
    };
  }

  // Keys ("level/col/row") of the tiles holding a texture.
  liveKeys() {
    return [...this.tiles.values()].filter((t) => t.tex).map((t) => t.key);
  }
}
