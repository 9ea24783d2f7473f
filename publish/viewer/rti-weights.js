// Light-dependent weights of every relight bundle type (reference relight-format.md §3).
//
// A bundle renders as   rgb = base + Σ_p c_p · W_p   with c_p = (t_p − bias_p)·scale_p the
// dequantised plane p (t_p = texel/255) and W_p an RGB weight that depends on the light only.
// This module computes base and W_p on the CPU once per light; the fragment shader does the sum.
//   ptm/hsh/sh rgb : W_p = w_{p/3} in channel p%3, base = 0
//   lrgb           : W_p = w_{p−3} in every channel (p ≥ 3); the shader multiplies the sum by the
//                    raw base colour t_0..2 (relight's C++ convention, scale/bias ignored)
//   rbf/bilinear   : λ = basis interpolated at the light (Gaussian kernel with the bundle's sigma
//                    and relight's 0.001 cut-off, or OpenLIME's adaptive kernel; bilinear on the
//                    octahedral grid); base = λ_0 (mean), W_p = λ_{p+1}
//   mycc           : as above in (Y, Co, Cg), each plane only in its own channel, then the linear
//                    YCoCg→RGB matrix is folded into base and W_p.

const HSH_MAX_THETA = Math.PI / 2 - 0.01;

export const TYPES = {
  ptm: { rgb: [9, 18], lrgb: [6, 9] },
  hsh: { rgb: [12, 27], lrgb: [7, 12] },
  sh: { rgb: [12, 27] },
  rbf: { mrgb: null, mycc: null },
  bilinear: { mrgb: null, mycc: null },
};

export function normalizeLight(x, y, z) {
  const n = Math.hypot(x, y, z);
  if (!(n > 1e-9) || !Number.isFinite(n)) throw new Error(`bad light (${x}, ${y}, ${z})`);
  return [x / n, y / n, z / n];
}

export function ptmWeights([lx, ly], nterms) {
  return [1, lx, ly, lx * lx, lx * ly, ly * ly].slice(0, nterms);
}

export function hshWeights([lx, ly, lz], nterms) {
  let phi = Math.atan2(ly, lx);
  if (phi < 0) phi += 2 * Math.PI;
  const theta = Math.min(Math.acos(Math.max(-1, Math.min(1, lz))), HSH_MAX_THETA);
  const ct = Math.cos(theta), cp = Math.cos(phi), sp = Math.sin(phi), ct2 = ct * ct;
  const k = Math.sqrt(Math.max(ct - ct2, 0));
  const pi = Math.PI;
  return [
    1 / Math.sqrt(2 * pi),
    Math.sqrt(6 / pi) * cp * k,
    Math.sqrt(3 / (2 * pi)) * (2 * ct - 1),
    Math.sqrt(6 / pi) * k * sp,
    Math.sqrt(30 / pi) * Math.cos(2 * phi) * (ct2 - ct),
    Math.sqrt(30 / pi) * cp * (2 * ct - 1) * k,
    Math.sqrt(5 / (2 * pi)) * (1 - 6 * ct + 6 * ct2),
    Math.sqrt(30 / pi) * (2 * ct - 1) * k * sp,
    Math.sqrt(30 / pi) * (ct2 - ct) * Math.sin(2 * phi),
  ].slice(0, nterms);
}

// relight's C++ real spherical harmonics (OpenLIME's differ, reference §3.2.3).
export function shWeights([x, y, z], nterms) {
  const a = 0.5 * Math.sqrt(3 / Math.PI), b = 0.5 * Math.sqrt(15 / Math.PI);
  return [
    0.5 / Math.sqrt(Math.PI), a * y, a * z, a * x, b * x * y, b * y * z,
    0.25 * Math.sqrt(5 / Math.PI) * (3 * z * z - 1), b * x * z,
    0.25 * Math.sqrt(15 / Math.PI) * (x * x - y * y),
  ].slice(0, nterms);
}

export function octahedralCoords([lx, ly, lz], res) {
  const s = Math.abs(lx) + Math.abs(ly) + Math.abs(lz);
  const u = (lx + ly) / s, v = (ly - lx) / s;
  return [((u + 1) / 2) * (res - 1), ((v + 1) / 2) * (res - 1)];
}

// Sparse bilinear weights on the octahedral grid: [[node, weight], ...].
export function bilinearWeights(light, res) {
  const [gx, gy] = octahedralCoords(light, res);
  const sx = Math.min(Math.max(Math.floor(gx), 0), res - 2);
  const sy = Math.min(Math.max(Math.floor(gy), 0), res - 2);
  const dx = gx - sx, dy = gy - sy;
  return [
    [sx + sy * res, (1 - dx) * (1 - dy)],
    [sx + 1 + sy * res, dx * (1 - dy)],
    [sx + (sy + 1) * res, (1 - dx) * dy],
    [sx + 1 + (sy + 1) * res, dx * dy],
  ];
}

function squaredDistances(light, lights) {
  const n = lights.length / 3;
  const d2 = new Float64Array(n);
  for (let i = 0; i < n; i++) {
    const ex = light[0] - lights[3 * i], ey = light[1] - lights[3 * i + 1], ez = light[2] - lights[3 * i + 2];
    d2[i] = ex * ex + ey * ey + ez * ez;
  }
  return d2;
}

// relight (C++ and relight.js): w = exp(−d²/σ²), normalised, weights ≤ cutoff dropped, renormalised.
export function rbfWeights(light, lights, sigma, cutoff = 0.001) {
  const d2 = squaredDistances(light, lights);
  let min = Infinity;
  for (const v of d2) min = Math.min(min, v);
  const w = d2.map((v) => Math.exp(-(v - min) / (sigma * sigma)));
  let sum = w.reduce((a, b) => a + b, 0);
  for (let i = 0; i < w.length; i++) w[i] = w[i] / sum <= cutoff ? 0 : w[i] / sum;
  sum = w.reduce((a, b) => a + b, 0);
  const out = [];
  for (let i = 0; i < w.length; i++) if (w[i] > 0) out.push([i, w[i] / sum]);
  return out;
}

// OpenLIME's adaptive RBF (ignores sigma): ε = 8/m with m a soft mean distance, no cut-off.
export function adaptiveRbfWeights(light, lights, alpha = 8) {
  const d2 = squaredDistances(light, lights);
  let num = 0, den = 0, min = Infinity;
  for (const v of d2) {
    const d = Math.sqrt(v), e = Math.exp(-2 * d);
    num += d * e; den += e; min = Math.min(min, v);
  }
  const eps = alpha / Math.max(num / den, 1e-12);
  const w = d2.map((v) => Math.exp(-eps * (v - min)));
  const sum = w.reduce((a, b) => a + b, 0);
  return Array.from(w, (v, i) => [i, v / sum]);
}

function fail(message) {
  throw new Error(`info.json: ${message}`);
}

function numberList(value, length, name) {
  if (!Array.isArray(value) || value.length !== length || !value.every(Number.isFinite)) {
    fail(`${name} must be a list of ${length} numbers`);
  }
  return value;
}

// YCoCg → RGB (t = Y − Cg/2, G = Cg + t, B = t − Co/2, R = B + Co), linear.
function yccToRgb(y, co, cg) {
  const t = y - cg / 2, b = t - co / 2;
  return [b + co, cg + t, b];
}

// Build the model of a bundle from its parsed info.json.
export function makeModel(info, { rbfKernel = "sigma" } = {}) {
  const type = info.type, colorspace = info.colorspace;
  if (!TYPES[type]) fail(`type ${JSON.stringify(type)} is not supported`);
  if (!(colorspace in TYPES[type])) fail(`colorspace ${JSON.stringify(colorspace)} is not valid for ${type}`);
  const ycc = colorspace === "mycc" ? info.yccplanes : null;
  if (ycc && !(Array.isArray(ycc) && ycc.length === 3)) fail("yccplanes must be [ny, nc, nc]");
  const nplanes = ycc ? ycc[0] + ycc[1] + ycc[2] : info.nplanes;
  if (!Number.isInteger(nplanes) || nplanes < 1) fail("nplanes must be a positive integer");
  const allowed = TYPES[type][colorspace];
  if (allowed && !allowed.includes(nplanes)) fail(`${type}/${colorspace} needs ${allowed.join(" or ")} planes`);
  const njpegs = Math.ceil(nplanes / 3);
  const material = (info.materials || [])[0] || fail("materials[0] is missing");
  const scale = new Float32Array(3 * njpegs), bias = new Float32Array(3 * njpegs);
  scale.set(numberList(material.scale, nplanes, "materials[0].scale"));
  bias.set(numberList(material.bias, nplanes, "materials[0].bias"));
  const lrgb = colorspace === "lrgb";
  if (lrgb) {
    // The base colour (JPEG 0) is read raw, as relight's C++ renderer does.
    scale.set([1, 1, 1], 0);
    bias.set([0, 0, 0], 0);
  }
  const model = { type, colorspace, nplanes, njpegs, width: info.width, height: info.height, scale, bias, lrgb };

  let basis = null, ndim = 0, lights = null, kernel = null;
  if (type === "rbf" || type === "bilinear") {
    const range = numberList(material.range, nplanes, "materials[0].range");
    lights = info.lights || [];
    ndim = type === "rbf" ? lights.length / 3 : info.resolution * info.resolution;
    if (!Number.isInteger(ndim) || ndim < 1) fail(type === "rbf" ? "rbf needs lights" : "bilinear needs resolution");
    const raw = info.basis;
    if (!Array.isArray(raw) || raw.length !== (nplanes + 1) * ndim * 3) fail("basis is missing or has the wrong length");
    basis = new Float64Array(raw.length);
    for (let i = 0; i < ndim * 3; i++) basis[i] = raw[i] / 255;
    for (let p = 1; p <= nplanes; p++) {
      for (let i = 0; i < ndim * 3; i++) {
        const o = (p * ndim) * 3 + i;
        basis[o] = (raw[o] - 127) / range[p - 1];
      }
    }
    if (type === "rbf") {
      kernel = rbfKernel === "adaptive" || !(info.sigma > 0) ? "adaptive" : "sigma";
    } else {
      kernel = "bilinear";
    }
  }
  model.kernel = kernel;

  // Returns {base: Float32Array(3), w: Float32Array(9·njpegs)} for a light (any length).
  model.uniforms = (x, y, z) => {
    const light = normalizeLight(x, y, z);
    const base = new Float32Array(3);
    const w = new Float32Array(9 * njpegs);
    if (!basis) {
      const weigh = type === "ptm" ? ptmWeights : type === "hsh" ? hshWeights : shWeights;
      if (lrgb) {
        const terms = weigh(light, nplanes - 3);
        for (let p = 3; p < nplanes; p++) w.fill(terms[p - 3], 3 * p, 3 * p + 3);
      } else {
        const terms = weigh(light, nplanes / 3);
        for (let p = 0; p < nplanes; p++) w[3 * p + (p % 3)] = terms[Math.floor(p / 3)];
      }
      return { base, w };
    }
    let samples;
    if (kernel === "bilinear") samples = bilinearWeights(light, info.resolution);
    else if (kernel === "sigma") samples = rbfWeights(light, lights, info.sigma);
    else samples = adaptiveRbfWeights(light, lights);
    const lambda = new Float64Array((nplanes + 1) * 3);
    for (let p = 0; p <= nplanes; p++) {
      for (const [d, wd] of samples) {
        const o = (p * ndim + d) * 3;
        lambda[3 * p] += wd * basis[o];
        lambda[3 * p + 1] += wd * basis[o + 1];
        lambda[3 * p + 2] += wd * basis[o + 2];
      }
    }
    if (colorspace === "mrgb") {
      base.set(lambda.subarray(0, 3));
      w.set(lambda.subarray(3, 3 + 3 * nplanes));
      return { base, w };
    }
    const nc = ycc[1];
    base.set(yccToRgb(lambda[0], lambda[1], lambda[2]));
    for (let p = 0; p < nplanes; p++) {
      const k = p < 3 * nc ? p % 3 : 0;
      const v = [0, 0, 0];
      v[k] = lambda[3 * (p + 1) + k];
      w.set(yccToRgb(v[0], v[1], v[2]), 3 * p);
    }
    return { base, w };
  };
  return model;
}
