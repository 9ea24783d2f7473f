// WebGL 2 renderer (the tile store that feeds it is rti-tiles.js).
//
// Every tile (the whole image for a flat bundle) is one TEXTURE_2D_ARRAY whose layer j is plane
// image j (three coefficient planes in R, G, B) and, when the bundle has one, a last layer for
// the normals image. A WebP or AVIF bundle has one greyscale image per coefficient plane
// (plane_J_C: channel C of plane image J); uploadChannel() writes it into channel C of layer J by
// drawing it into that layer with the other channels masked, so the layers and the shader stay
// the same for every format. Images are uploaded with UNPACK_COLORSPACE_CONVERSION_WEBGL = NONE and no
// premultiplication: they hold coefficients, so no colour management may touch them. The
// fragment shader evaluates   rgb = base + Σ_p ((t_p − bias_p)·scale_p)·W_p   (rti-weights.js).

import { imageSize } from "./rti-layout.js";
import { ptmGainKind } from "./rti-modes.js";

const VERTEX = `#version 300 es
uniform vec4 u_rect;   // x0, y0, x1, y1 in device pixels, origin top-left
uniform vec4 u_uv;     // u0, v0, u1, v1
uniform vec2 u_canvas; // drawing buffer size
out vec2 v_uv;
void main() {
  vec2 corner = vec2(float(gl_VertexID & 1), float((gl_VertexID >> 1) & 1));
  vec2 px = mix(u_rect.xy, u_rect.zw, corner);
  v_uv = mix(u_uv.xy, u_uv.zw, corner);
  gl_Position = vec4(px.x / u_canvas.x * 2.0 - 1.0, 1.0 - px.y / u_canvas.y * 2.0, 0.0, 1.0);
}`;

// The rendering modes (docs/viewer.md "Rendering modes"), applied to the relit colour
// rgb = clamp(Σ…, 0, 1) with n = normalize(2·t_normals − 1), l the normalised light:
//   1 specular   rgb + ks·max(0, n·h)^α, h = normalize(l + (0, 0, 1)), white
//   2 gain       rgb · clamp(max(0, n_g·l) / max(0.05, n·l), 0, 4), n_g = normalize(g·n.xy, n.z)
//   3 PTM gain   Malzbender: before the clamp, L(l) − (1 − g)·Q(l − p0) (Q the quadratic terms,
//                p0 the stationary point of the luminance quadratic, in the unit disc)
//   4 unsharp    rgb + amount·(max(0, n·l) − max(0, n_b·l)), n_b the normals blurred by a 3×3
//                [1 2 1]² kernel of taps r texels apart read at mip level log2(r)
//   5 relief     max(0, n·l), grey
// PTM_GAIN (compile time): 1 for ptm rgb 18 (JPEG j = term j), 2 for ptm lrgb 9 (JPEG 1, 2 =
// luminance terms 0–2, 3–5), 0 when the bundle has no second-degree PTM.
function fragmentSource(njpegs, ptmGain = 0) {
  return `#version 300 es
precision highp float;
precision highp sampler2DArray;
#define NJ ${njpegs}
#define PTM_GAIN ${ptmGain}
uniform sampler2DArray u_tex;
uniform vec3 u_base;
uniform vec3 u_w[3 * NJ];
uniform vec3 u_scale[NJ];
uniform vec3 u_bias[NJ];
uniform int u_mode;   // 0: relight, 1: relight lrgb, 2: show one layer as it is
uniform float u_layer;
uniform int u_effect; // 0: none, 1: specular, 2: gain (normals), 3: gain (PTM), 4: unsharp, 5: relief
uniform vec3 u_light; // normalised
uniform vec2 u_fx;    // (ks, α) | (g, –) | (amount, radius)
uniform float u_nlayer;
in vec2 v_uv;
out vec4 o_color;

vec3 unit(vec3 v, vec3 fallback) {
  float n = length(v);
  return n > 1e-6 ? v / n : fallback;
}

vec3 normalAt(vec2 uv) {
  return unit(texture(u_tex, vec3(uv, u_nlayer)).rgb * 2.0 - 1.0, vec3(0.0, 0.0, 1.0));
}

#if PTM_GAIN > 0
// Stationary point of a + a1·u + a2·v + a3·u² + a4·uv + a5·v², kept in the unit disc.
vec2 ptmPeak(float a1, float a2, float a3, float a4, float a5) {
  float d = 4.0 * a3 * a5 - a4 * a4;
  vec2 p = abs(d) > 1e-8 ? vec2(a4 * a2 - 2.0 * a5 * a1, a4 * a1 - 2.0 * a3 * a2) / d : vec2(0.0);
  float r = length(p);
  return r > 1.0 ? p / r : p;
}
#endif

void main() {
  if (u_mode == 2) {
    o_color = vec4(texture(u_tex, vec3(v_uv, u_layer)).rgb, 1.0);
    return;
  }
  vec3 l = u_light;
  if (u_effect == 5) {
    o_color = vec4(vec3(max(0.0, dot(normalAt(v_uv), l))), 1.0);
    return;
  }
  vec3 cs[NJ];
  vec3 acc = u_base;
  for (int j = 0; j < NJ; j++) {
    vec3 c = (texture(u_tex, vec3(v_uv, float(j))).rgb - u_bias[j]) * u_scale[j];
    cs[j] = c;
    acc += c.x * u_w[3 * j] + c.y * u_w[3 * j + 1] + c.z * u_w[3 * j + 2];
  }
#if PTM_GAIN > 0
  if (u_effect == 3) {
    vec2 d;
#if PTM_GAIN == 1
    const vec3 third = vec3(1.0 / 3.0);
    d = l.xy - ptmPeak(dot(cs[1], third), dot(cs[2], third), dot(cs[3], third), dot(cs[4], third), dot(cs[5], third));
    acc -= (1.0 - u_fx.x) * (cs[3] * (d.x * d.x) + cs[4] * (d.x * d.y) + cs[5] * (d.y * d.y));
#else
    d = l.xy - ptmPeak(cs[1].y, cs[1].z, cs[2].x, cs[2].y, cs[2].z);
    acc -= vec3((1.0 - u_fx.x) * (cs[2].x * d.x * d.x + cs[2].y * d.x * d.y + cs[2].z * d.y * d.y));
#endif
  }
#endif
  if (u_mode == 1) acc *= texture(u_tex, vec3(v_uv, 0.0)).rgb;
  vec3 rgb = clamp(acc, 0.0, 1.0);
  if (u_effect == 1) {
    vec3 h = unit(l + vec3(0.0, 0.0, 1.0), vec3(0.0, 0.0, 1.0));
    rgb += u_fx.x * pow(max(0.0, dot(normalAt(v_uv), h)), u_fx.y);
  } else if (u_effect == 2) {
    vec3 n = normalAt(v_uv);
    vec3 ng = unit(vec3(u_fx.x * n.xy, n.z), vec3(0.0, 0.0, 1.0));
    rgb *= clamp(max(0.0, dot(ng, l)) / max(0.05, dot(n, l)), 0.0, 4.0);
  } else if (u_effect == 4) {
    vec3 n = normalAt(v_uv);
    vec2 step = u_fx.y / vec2(textureSize(u_tex, 0).xy);
    float lod = log2(u_fx.y);
    vec3 sum = vec3(0.0);
    for (int a = -1; a <= 1; a++) {
      for (int b = -1; b <= 1; b++) {
        float w = float((2 - abs(a)) * (2 - abs(b))) / 16.0;
        sum += w * textureLod(u_tex, vec3(v_uv + vec2(float(a), float(b)) * step, u_nlayer), lod).rgb;
      }
    }
    vec3 nb = unit(sum * 2.0 - 1.0, vec3(0.0, 0.0, 1.0));
    rgb += u_fx.x * (max(0.0, dot(n, l)) - max(0.0, dot(nb, l)));
  }
  o_color = vec4(clamp(rgb, 0.0, 1.0), 1.0);
}`;
}

// Copies texel (x, y) of a greyscale image into every unmasked channel of the bound layer, exactly
// (texelFetch: no filtering, and an 8-bit value v/255 is written back as v).
const COPY_VERTEX = `#version 300 es
void main() {
  vec2 corner = vec2(float(gl_VertexID & 1), float((gl_VertexID >> 1) & 1));
  gl_Position = vec4(corner * 2.0 - 1.0, 0.0, 1.0);
}`;
const COPY_FRAGMENT = `#version 300 es
precision highp float;
uniform sampler2D u_src;
out vec4 o_color;
void main() {
  o_color = vec4(texelFetch(u_src, ivec2(gl_FragCoord.xy), 0).rrr, 1.0);
}`;

const EFFECTS = { specular: 1, gain: 2, unsharp: 4, relief: 5 };

export class Renderer {
  constructor(canvas, model, layerCount) {
    const gl = canvas.getContext("webgl2", {
      alpha: false, antialias: false, depth: false, stencil: false,
      premultipliedAlpha: false, preserveDrawingBuffer: true,
    });
    if (!gl) throw new Error("This viewer needs WebGL 2, which this browser does not provide.");
    this.gl = gl;
    this.canvas = canvas;
    this.model = model;
    this.layerCount = layerCount;
    // Compiling and linking are only queued here; the first status query (in link(), called
    // once the first images have been requested) waits for them, so they overlap the downloads.
    const program = gl.createProgram();
    this.shaders = [[gl.VERTEX_SHADER, VERTEX], [gl.FRAGMENT_SHADER, fragmentSource(model.njpegs, ptmGainKind(model))]].map(([type, source]) => {
      const shader = gl.createShader(type);
      gl.shaderSource(shader, source);
      gl.compileShader(shader);
      gl.attachShader(program, shader);
      return shader;
    });
    gl.linkProgram(program);
    this.program = program;
    this.loc = null;
    gl.pixelStorei(gl.UNPACK_COLORSPACE_CONVERSION_WEBGL, gl.NONE);
    gl.pixelStorei(gl.UNPACK_PREMULTIPLY_ALPHA_WEBGL, false);
    gl.pixelStorei(gl.UNPACK_FLIP_Y_WEBGL, false);
    gl.disable(gl.BLEND);
    this.maxTextureSize = gl.getParameter(gl.MAX_TEXTURE_SIZE);
    this.liveTextures = 0; // tile textures made by createTexture() and not yet deleted
  }

  // Check the program queued by the constructor and look its uniforms up (once).
  link() {
    if (this.loc) return;
    const gl = this.gl, program = this.program;
    if (!gl.getProgramParameter(program, gl.LINK_STATUS)) {
      for (const shader of this.shaders) {
        if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) {
          throw new Error(`shader does not compile: ${gl.getShaderInfoLog(shader)}`);
        }
      }
      throw new Error(`shader does not link: ${gl.getProgramInfoLog(program)}`);
    }
    const names = ["u_rect", "u_uv", "u_canvas", "u_tex", "u_base", "u_w", "u_scale", "u_bias", "u_mode", "u_layer",
      "u_effect", "u_light", "u_fx", "u_nlayer"];
    this.loc = Object.fromEntries(names.map((n) => [n, gl.getUniformLocation(program, n)]));
    gl.useProgram(program);
    gl.uniform1i(this.loc.u_tex, 0);
    gl.uniform3fv(this.loc.u_scale, this.model.scale);
    gl.uniform3fv(this.loc.u_bias, this.model.bias);
    gl.uniform1f(this.loc.u_nlayer, this.layerCount - 1);
    this.effect = { light: [0, 0, 1], values: {} };
  }

  setLight(uniforms) {
    this.link();
    const gl = this.gl;
    gl.useProgram(this.program);
    gl.uniform3fv(this.loc.u_base, uniforms.base);
    gl.uniform3fv(this.loc.u_w, uniforms.w);
  }

  createTexture(width, height) {
    const gl = this.gl;
    if (width > this.maxTextureSize || height > this.maxTextureSize) {
      throw new Error(`a ${width}×${height} image exceeds this GPU's texture limit (${this.maxTextureSize} px); publish it with tiles`);
    }
    const tex = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D_ARRAY, tex);
    const levels = Math.floor(Math.log2(Math.max(width, height))) + 1;
    gl.texStorage3D(gl.TEXTURE_2D_ARRAY, levels, gl.RGB8, width, height, this.layerCount);
    gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_MIN_FILTER, gl.LINEAR_MIPMAP_LINEAR);
    gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_MAG_FILTER, gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
    gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
    this.liveTextures++;
    return tex;
  }

  upload(tex, layer, image) {
    const gl = this.gl;
    gl.bindTexture(gl.TEXTURE_2D_ARRAY, tex);
    gl.pixelStorei(gl.UNPACK_COLORSPACE_CONVERSION_WEBGL, gl.NONE);
    gl.pixelStorei(gl.UNPACK_PREMULTIPLY_ALPHA_WEBGL, false);
    const [w, h] = imageSize(image);
    gl.texSubImage3D(gl.TEXTURE_2D_ARRAY, 0, 0, 0, layer, w, h, 1, gl.RGB, gl.UNSIGNED_BYTE, image);
  }

  // Write a greyscale image into channel `channel` (0..2) of layer `layer` of `tex`.
  uploadChannel(tex, layer, channel, image) {
    const gl = this.gl;
    if (!this.copier) {
      const program = gl.createProgram();
      for (const [type, source] of [[gl.VERTEX_SHADER, COPY_VERTEX], [gl.FRAGMENT_SHADER, COPY_FRAGMENT]]) {
        const shader = gl.createShader(type);
        gl.shaderSource(shader, source);
        gl.compileShader(shader);
        gl.attachShader(program, shader);
      }
      gl.linkProgram(program);
      if (!gl.getProgramParameter(program, gl.LINK_STATUS)) throw new Error(`copy shader does not link: ${gl.getProgramInfoLog(program)}`);
      this.copier = { program, src: gl.getUniformLocation(program, "u_src"), framebuffer: gl.createFramebuffer() };
    }
    const [w, h] = imageSize(image);
    const scratch = gl.createTexture();
    gl.activeTexture(gl.TEXTURE1);
    gl.bindTexture(gl.TEXTURE_2D, scratch);
    gl.pixelStorei(gl.UNPACK_COLORSPACE_CONVERSION_WEBGL, gl.NONE);
    gl.pixelStorei(gl.UNPACK_PREMULTIPLY_ALPHA_WEBGL, false);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.R8, w, h, 0, gl.RED, gl.UNSIGNED_BYTE, image);
    for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) gl.texParameteri(gl.TEXTURE_2D, p, gl.NEAREST);
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.copier.framebuffer);
    gl.framebufferTextureLayer(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, tex, 0, layer);
    gl.viewport(0, 0, w, h);
    gl.colorMask(channel === 0, channel === 1, channel === 2, false);
    gl.useProgram(this.copier.program);
    gl.uniform1i(this.copier.src, 1);
    gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
    gl.colorMask(true, true, true, true);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.deleteTexture(scratch);
    gl.activeTexture(gl.TEXTURE0);
    gl.useProgram(this.program);
    gl.viewport(0, 0, gl.drawingBufferWidth, gl.drawingBufferHeight);
  }

  finish(tex) {
    const gl = this.gl;
    gl.bindTexture(gl.TEXTURE_2D_ARRAY, tex);
    gl.generateMipmap(gl.TEXTURE_2D_ARRAY);
  }

  deleteTexture(tex) {
    this.gl.deleteTexture(tex);
    this.liveTextures--;
  }

  // effect: {light: [x, y, z] normalised, values: the modes' parameters (rti-modes.js)}.
  begin(effect) {
    this.link();
    if (effect) this.effect = effect;
    const gl = this.gl;
    gl.viewport(0, 0, gl.drawingBufferWidth, gl.drawingBufferHeight);
    gl.clearColor(0.102, 0.106, 0.114, 1);
    gl.clear(gl.COLOR_BUFFER_BIT);
    gl.useProgram(this.program);
    gl.uniform2f(this.loc.u_canvas, gl.drawingBufferWidth, gl.drawingBufferHeight);
  }

  // mode: "light" | "normals" | "layer:<n>" | "specular" | "gain" | "unsharp" | "relief"
  draw(tex, rect, uv, mode) {
    const gl = this.gl;
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D_ARRAY, tex);
    gl.uniform4f(this.loc.u_rect, rect[0], rect[1], rect[2], rect[3]);
    gl.uniform4f(this.loc.u_uv, uv[0], uv[1], uv[2], uv[3]);
    const effect = EFFECTS[mode];
    if (mode === "light" || effect !== undefined) {
      gl.uniform1i(this.loc.u_mode, this.model.lrgb ? 1 : 0);
      const v = this.effect.values || {};
      const ptm = mode === "gain" && ptmGainKind(this.model) > 0;
      gl.uniform1i(this.loc.u_effect, mode === "light" ? 0 : ptm ? 3 : effect);
      gl.uniform3fv(this.loc.u_light, this.effect.light);
      const fx = mode === "specular" ? [v.ks, v.exp] : mode === "gain" ? [v.gain, 0] : mode === "unsharp" ? [v.amount, v.radius] : [0, 0];
      gl.uniform2f(this.loc.u_fx, Number(fx[0]) || 0, Number(fx[1]) || 1);
    } else {
      gl.uniform1i(this.loc.u_mode, 2);
      gl.uniform1f(this.loc.u_layer, mode === "normals" ? this.layerCount - 1 : Number(mode.slice(6)));
    }
    gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
  }
}
