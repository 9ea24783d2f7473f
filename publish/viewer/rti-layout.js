// Opening a bundle: info.json, optional manifest.json and metadata.json, and the raster layout
// (flat plane_N.jpg, or DeepZoom plane_N.dzi pyramids, reference relight-format.md §6.2).

export const FETCH_TIMEOUT_MS = 30000;

export class LoadError extends Error {
  constructor(url, detail) {
    super(`Could not load ${url}: ${detail}`);
    this.name = "LoadError";
    this.url = url;
  }
}

// fetch() that rejects with a LoadError naming the URL on HTTP errors, network errors and
// timeouts (so a missing plane never leaves the viewer waiting).
export async function fetchChecked(url, { as = "json", timeout = FETCH_TIMEOUT_MS, optional = false } = {}) {
  const controller = new AbortController();
  const timer = setTimeout(() => controller.abort(), timeout);
  let response;
  try {
    response = await fetch(url, { signal: controller.signal, credentials: "same-origin" });
  } catch (err) {
    clearTimeout(timer);
    if (optional) return null;
    throw new LoadError(url, controller.signal.aborted ? `no answer after ${timeout / 1000} s` : "network error");
  }
  try {
    if (!response.ok) {
      if (optional) return null;
      throw new LoadError(url, `HTTP ${response.status}${response.statusText ? " " + response.statusText : ""}`);
    }
    if (as === "json") {
      const text = await response.text();
      try {
        return JSON.parse(text);
      } catch (err) {
        if (optional) return null;
        throw new LoadError(url, "not valid JSON");
      }
    }
    if (as === "text") return await response.text();
    return await response.blob();
  } catch (err) {
    if (err instanceof LoadError) throw err;
    if (optional) return null;
    throw new LoadError(url, controller.signal.aborted ? `no answer after ${timeout / 1000} s` : String(err));
  } finally {
    clearTimeout(timer);
  }
}

// Decode an image without any colour conversion: the texels are coefficients, not colours.
// createImageBitmap decodes off the main thread with colour conversion and premultiplication
// off (the same contract as UNPACK_COLORSPACE_CONVERSION_WEBGL = NONE, which the renderer also
// sets for the <img> fallback).
export async function loadImage(url, { timeout = FETCH_TIMEOUT_MS, marks = null } = {}) {
  const t0 = performance.now();
  const blob = await fetchChecked(url, { as: "blob", timeout });
  const t1 = performance.now();
  if (marks) {
    marks.fetchMs += t1 - t0;
    marks.lastFetched = t1;
  }
  if (typeof createImageBitmap === "function") {
    try {
      // A JPEG has no alpha, so premultiplication cannot change its texels, and Chromium's
      // premultiplyAlpha: "none" path costs about half as much again as the decode: ask for it
      // only for other formats (a PNG normals image may carry alpha).
      const opaque = blob.type === "image/jpeg" || /\.jpe?g$/i.test(url);
      const bitmap = await createImageBitmap(blob, opaque
        ? { colorSpaceConversion: "none", imageOrientation: "from-image" }
        : { colorSpaceConversion: "none", premultiplyAlpha: "none", imageOrientation: "from-image" });
      if (marks) {
        const t2 = performance.now();
        marks.decodeMs += t2 - t1;
        marks.lastDecoded = t2;
      }
      return bitmap;
    } catch (err) {
      // fall through to <img>
    }
  }
  const objectUrl = URL.createObjectURL(blob);
  try {
    const img = new Image();
    img.decoding = "async";
    img.src = objectUrl;
    try {
      await img.decode();
    } catch (err) {
      throw new LoadError(url, "not a decodable image");
    }
    return img;
  } finally {
    // The decoded image stays usable after the blob URL is revoked.
    setTimeout(() => URL.revokeObjectURL(objectUrl), 0);
  }
}

export function imageSize(image) {
  return [image.naturalWidth || image.width, image.naturalHeight || image.height];
}

export function parseDzi(text, url) {
  const doc = new DOMParser().parseFromString(text, "application/xml");
  const image = doc.documentElement;
  const size = image && image.getElementsByTagNameNS("*", "Size")[0];
  const out = {
    width: parseInt(size && size.getAttribute("Width"), 10),
    height: parseInt(size && size.getAttribute("Height"), 10),
    tileSize: parseInt(image.getAttribute("TileSize"), 10),
    overlap: parseInt(image.getAttribute("Overlap") || "0", 10),
    format: image.getAttribute("Format") || "jpg",
  };
  if (!(out.width > 0 && out.height > 0 && out.tileSize > 0 && out.overlap >= 0) || !/^[a-z0-9]+$/i.test(out.format)) {
    throw new LoadError(url, "not a DeepZoom descriptor");
  }
  return out;
}

// OpenLIME's level count ⌈log₂(max(W,H)/T)⌉ + 1, at least 1; level ℓ is W >> (L−1−ℓ).
export function deepzoomLevels(width, height, tileSize) {
  let k = 0;
  while (Math.max(width, height) > tileSize * 2 ** k) k++;
  const levels = [];
  for (let level = 0; level <= k; level++) {
    const shift = k - level;
    const w = Math.max(1, Math.floor(width / 2 ** shift)), h = Math.max(1, Math.floor(height / 2 ** shift));
    levels.push({ w, h, cols: Math.ceil(w / tileSize), rows: Math.ceil(h / tileSize), factor: 2 ** shift });
  }
  return levels;
}

// A raster layout: every raster (plane_0 … plane_{J−1}, normals) shares its tile geometry.
export function makeLayout(kind, width, height, dzi, rasterFiles) {
  if (kind === "image") {
    return {
      kind, width, height, overlap: 0, tileSize: Math.max(width, height),
      levels: [{ w: width, h: height, cols: 1, rows: 1, factor: 1 }],
      tileUrl: (base, raster) => base + rasterFiles[raster],
      tileBox: () => ({ x0: 0, y0: 0, x1: width, y1: height, cx0: 0, cy0: 0, cx1: width, cy1: height }),
    };
  }
  const levels = deepzoomLevels(width, height, dzi.tileSize);
  const T = dzi.tileSize, o = dzi.overlap;
  return {
    kind, width, height, overlap: o, tileSize: T, levels,
    tileUrl: (base, raster, level, col, row) =>
      `${base}${rasterFiles[raster].replace(/\.dzi$/, "")}_files/${level}/${col}_${row}.${dzi.format}`,
    // Level pixels the tile image holds (x0..x1, with overlap) and the part it owns (cx0..cx1).
    tileBox: (level, col, row) => {
      const { w, h } = levels[level];
      const cx0 = col * T, cy0 = row * T, cx1 = Math.min(w, cx0 + T), cy1 = Math.min(h, cy0 + T);
      return {
        x0: Math.max(0, cx0 - o), y0: Math.max(0, cy0 - o), x1: Math.min(w, cx1 + o), y1: Math.min(h, cy1 + o),
        cx0, cy0, cx1, cy1,
      };
    },
  };
}

function versionedBase(manifest) {
  // A published object folder is a symlink to _versions/<id>/<version>/. Loading every file
  // from that version's own folder keeps one page on one version even if a newer one is
  // published while it loads (reference: docs/viewer.md, "Atomic publication").
  if (!manifest || typeof manifest.object !== "string" || typeof manifest.version !== "string") return null;
  if (!/^[A-Za-z0-9][A-Za-z0-9._-]*$/.test(manifest.object) || !/^v[0-9]+$/.test(manifest.version)) return null;
  if (location.pathname.includes("/_versions/")) return null;
  return `../_versions/${manifest.object}/${manifest.version}/`;
}

function sameOrigin(base) {
  const url = new URL(base, location.href);
  if (url.origin !== location.origin) throw new LoadError(base, "bundles are only read from this site");
  return url.href.endsWith("/") ? url.href : url.href + "/";
}

// Open the bundle at base (a folder URL). Returns {base, info, manifest, metadata, layout, rasters}.
export async function openBundle(baseUrl) {
  let base = sameOrigin(baseUrl);
  // Round trips are the cost here: the files that do not depend on each other are asked for
  // together (the pinned version's manifest with its info.json, metadata.json and plane_0.dzi).
  const describe = (folder, kind) => Promise.all([
    fetchChecked(folder + "info.json").then((v) => ({ ok: true, v }), (err) => ({ ok: false, err })),
    fetchChecked(folder + "metadata.json", { optional: true }),
    kind === "image" ? Promise.resolve(null) : fetchChecked(folder + "plane_0.dzi", { as: "text", optional: true }),
  ]);
  let manifest = await fetchChecked(base + "manifest.json", { optional: true });
  const pinned = versionedBase(manifest);
  let described = null;
  if (pinned) {
    const pinnedBase = new URL(pinned, base).href;
    const [again, guess] = await Promise.all([
      fetchChecked(pinnedBase + "manifest.json", { optional: true }),
      describe(pinnedBase, manifest.layout),
    ]);
    if (again && again.version === manifest.version) {
      base = pinnedBase;
      manifest = again;
      described = guess;
    }
  }
  let kind = manifest && (manifest.layout === "deepzoom" || manifest.layout === "image") ? manifest.layout : null;
  const [infoResult, metadata, dziGuess] = described || await describe(base, kind);
  if (!infoResult.ok) throw infoResult.err;
  const info = infoResult.v;
  if (!info || typeof info !== "object") throw new LoadError(base + "info.json", "not a bundle description");
  const nplanes = info.colorspace === "mycc" && Array.isArray(info.yccplanes)
    ? info.yccplanes.reduce((a, b) => a + b, 0) : info.nplanes;
  const njpegs = Math.ceil(nplanes / 3);
  let dzi = null;
  if (kind !== "image" && (info.format === undefined || info.format === "jpg")) {
    const text = dziGuess;
    if (text === null && kind === "deepzoom") throw new LoadError(base + "plane_0.dzi", "missing (manifest.json says deepzoom)");
    if (text !== null) {
      dzi = parseDzi(text, base + "plane_0.dzi");
      if (dzi.width !== info.width || dzi.height !== info.height) {
        throw new LoadError(base + "plane_0.dzi", `is ${dzi.width}×${dzi.height}, info.json says ${info.width}×${info.height}`);
      }
      kind = "deepzoom";
    } else {
      kind = "image";
    }
  }
  if (kind === null) kind = "image"; // a webp/avif bundle without a manifest: flat
  // info.json's format: "jpg" (relight's three planes per JPEG) or "webp"/"avif", one greyscale
  // image plane_J_C per plane (channel C of plane image J), flat only (formats/bundle.py).
  const format = info.format === undefined ? "jpg" : info.format;
  if (!["jpg", "webp", "avif"].includes(format)) throw new LoadError(base + "info.json", `unknown plane format ${JSON.stringify(format).slice(0, 20)}`);
  if (format !== "jpg" && kind !== "image") throw new LoadError(base + "plane_0.dzi", `DeepZoom pyramids of ${format} planes are not supported`);
  const ext = kind === "image" ? "." + format : ".dzi";
  const rasters = {};
  if (format === "jpg") {
    for (let j = 0; j < njpegs; j++) rasters[`plane_${j}`] = `plane_${j}${ext}`;
  } else {
    for (let p = 0; p < nplanes; p++) rasters[`plane_${Math.floor(p / 3)}_${p % 3}`] = `plane_${Math.floor(p / 3)}_${p % 3}${ext}`;
  }
  const normalsName = manifest && typeof manifest.normals === "string" ? manifest.normals : null;
  if (normalsName && /^normals\.(jpg|png|dzi)$/.test(normalsName) && (kind === "deepzoom") === normalsName.endsWith(".dzi")) {
    rasters.normals = normalsName;
  }
  const layout = makeLayout(kind, info.width, info.height, dzi, rasters);
  return { base, info, manifest, metadata, layout, rasters, njpegs };
}
