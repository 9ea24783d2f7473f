// The conservator's rendering modes (docs/viewer.md "Rendering modes"): which modes a bundle
// allows, their parameters (URL, panel sliders, keyboard), and the mode panel. The formulas
// themselves are in the fragment shader of rti-renderer.js.
//
// Every parameter has a documented range; a value from the URL, a slider or a key is clamped
// to it, and anything that is not a finite number gives the default. Nothing here throws on
// user input, and every text goes into the page with textContent.

export const PARAMS = {
  ks: { label: "Highlight", min: 0, max: 2, value: 0.6, step: 0.05, key: 0.1 },
  exp: { label: "Exponent", min: 1, max: 200, value: 30, step: 1, mult: 1.25 },
  gain: { label: "Gain", min: 0, max: 10, value: 2, step: 0.1, key: 0.25 },
  amount: { label: "Amount", min: 0, max: 10, value: 2, step: 0.1, key: 0.25 },
  radius: { label: "Radius (px)", min: 1, max: 32, value: 4, step: 0.5, mult: 1.25 },
};

export const NEEDS_NORMALS = "needs normals: encode with --normals";

// id, label, shortcut, parameters, and whether it needs the bundle's normals image.
export const MODES = [
  { id: "light", label: "Relight", key: null, params: [], normals: false, title: "The relit image" },
  { id: "normals", label: "Normals", key: "n", params: [], normals: true, title: "The surface normals as colours" },
  { id: "specular", label: "Specular", key: "s", params: ["ks", "exp"], normals: true, title: "Specular enhancement" },
  { id: "gain", label: "Gain", key: "g", params: ["gain"], normals: true, title: "Diffuse gain" },
  { id: "unsharp", label: "Unsharp", key: "u", params: ["amount", "radius"], normals: true, title: "Normal unsharp masking" },
  { id: "relief", label: "Relief", key: "h", params: [], normals: true, title: "Shaded relief: the normals alone, grey" },
];
const BY_ID = Object.fromEntries(MODES.map((m) => [m.id, m]));

// A second-degree PTM (rgb 18 or lrgb 9) has the luminance quadratic Malzbender's diffuse gain
// works on: 1 for rgb, 2 for lrgb, 0 otherwise (those go through the normals).
export function ptmGainKind(model) {
  if (!model || model.type !== "ptm") return 0;
  if (model.colorspace === "rgb" && model.nplanes === 18) return 1;
  if (model.colorspace === "lrgb" && model.nplanes === 9) return 2;
  return 0;
}

export function clampParam(name, raw) {
  const p = PARAMS[name];
  const v = typeof raw === "number" ? raw : typeof raw === "string" && raw.trim() !== "" ? Number(raw) : NaN;
  if (!Number.isFinite(v)) return p.value;
  return Math.min(p.max, Math.max(p.min, v));
}

// Why `mode` cannot be shown for this bundle, or null when it can. Unknown names are refused.
export function modeProblem(mode, hasNormals, model, layerCount) {
  if (typeof mode !== "string") return "unknown mode";
  const layer = /^layer:(\d{1,4})$/.exec(mode);
  if (layer) return Number(layer[1]) < layerCount ? null : `no layer ${layer[1]}`;
  const def = Object.prototype.hasOwnProperty.call(BY_ID, mode) ? BY_ID[mode] : null;
  if (!def) return "unknown mode";
  if (mode === "gain" && ptmGainKind(model)) return null;
  if (def.normals && !hasNormals) return NEEDS_NORMALS;
  return null;
}

// Whether drawing `mode` needs the normals layer (for this model).
export function modeUsesNormals(mode, model) {
  if (mode === "gain") return !ptmGainKind(model);
  const def = Object.prototype.hasOwnProperty.call(BY_ID, mode) ? BY_ID[mode] : null;
  return !!(def && def.normals);
}

// Parameters of the modes, from the URL first (clamped), then from the panel and keys.
export class ModeSettings {
  constructor(params) {
    this.values = {};
    for (const name of Object.keys(PARAMS)) this.values[name] = clampParam(name, params ? params.get(name) : null);
    this.listeners = [];
  }

  set(values) {
    if (values && typeof values === "object") {
      for (const name of Object.keys(PARAMS)) {
        if (Object.prototype.hasOwnProperty.call(values, name)) this.values[name] = clampParam(name, values[name]);
      }
    }
    for (const f of this.listeners) f();
    return { ...this.values };
  }

  // One key press up (+1) or down (−1).
  nudge(name, dir) {
    const p = PARAMS[name], v = this.values[name];
    return this.set({ [name]: p.mult ? v * p.mult ** dir : Math.round((v + dir * p.key) * 1e6) / 1e6 });
  }
}

function format(value, p) {
  const digits = p.step >= 1 ? 0 : p.step >= 0.1 ? 1 : 2;
  return value.toFixed(digits);
}

// Build the mode panel in `root`: one button per mode (disabled, with the reason as its title,
// when the bundle cannot show it) and the sliders of the current mode. Returns update(mode).
export function setupModePanel(root, { settings, hasNormals, model, layerCount, setMode, getMode }) {
  const buttons = root.querySelector(".rti-mode-buttons");
  const sliders = root.querySelector(".rti-mode-params");
  buttons.replaceChildren();
  const byMode = {};
  for (const def of MODES) {
    const button = document.createElement("button");
    button.type = "button";
    button.className = "rti-button rti-mode";
    button.dataset.mode = def.id;
    button.textContent = def.label;
    const problem = modeProblem(def.id, hasNormals, model, layerCount);
    button.disabled = !!problem;
    button.title = problem ? `${def.title}: ${problem}` : def.key ? `${def.title} (${def.key.toUpperCase()})` : `${def.title} (press a mode's key again)`;
    button.setAttribute("aria-pressed", "false");
    button.addEventListener("click", () => {
      const next = getMode() === def.id && def.id !== "light" ? "light" : def.id;
      setMode(next).catch(() => {});
    });
    buttons.append(button);
    byMode[def.id] = button;
  }
  const inputs = {};
  function buildSliders(mode) {
    sliders.replaceChildren();
    for (const k of Object.keys(inputs)) delete inputs[k];
    const def = Object.prototype.hasOwnProperty.call(BY_ID, mode) ? BY_ID[mode] : null;
    const names = def ? def.params : [];
    sliders.hidden = names.length === 0;
    for (const name of names) {
      const p = PARAMS[name];
      const label = document.createElement("label");
      label.className = "rti-param";
      const text = document.createElement("span");
      text.textContent = p.label;
      const input = document.createElement("input");
      input.type = "range";
      input.min = String(p.min);
      input.max = String(p.max);
      input.step = String(p.step);
      input.value = String(settings.values[name]);
      input.id = `rti-param-${name}`;
      input.name = name;
      const out = document.createElement("output");
      out.htmlFor = input.id;
      out.textContent = format(settings.values[name], p);
      input.addEventListener("input", () => settings.set({ [name]: input.value }));
      // Arrow keys on a slider move the slider, not the light.
      input.addEventListener("keydown", (e) => e.stopPropagation());
      label.append(text, input, out);
      sliders.append(label);
      inputs[name] = { input, out, p };
    }
  }
  let shown = null;
  function update(mode) {
    for (const [id, button] of Object.entries(byMode)) button.setAttribute("aria-pressed", String(id === mode));
    if (mode !== shown) {
      buildSliders(mode);
      shown = mode;
    }
    for (const [name, { input, out, p }] of Object.entries(inputs)) {
      if (Number(input.value) !== settings.values[name]) input.value = String(settings.values[name]);
      out.textContent = format(settings.values[name], p);
    }
  }
  settings.listeners.push(() => update(getMode()));
  update(getMode());
  return update;
}

// Mode shortcuts (S, G, U, H; N is the viewer's own), [ ] for the mode's first parameter and
// { } for its second. Pressing a mode's key again returns to the relit image.
export function setupModeKeys({ settings, setMode, getMode, active }) {
  document.addEventListener("keydown", (e) => {
    if (e.ctrlKey || e.metaKey || e.altKey || !active()) return;
    if (e.target && e.target.tagName === "INPUT") return;
    const mode = getMode();
    const def = MODES.find((m) => m.key && m.key !== "n" && m.key === e.key.toLowerCase() && !e.shiftKey);
    if (def) {
      setMode(mode === def.id ? "light" : def.id).catch(() => {});
      e.preventDefault();
      return;
    }
    const current = Object.prototype.hasOwnProperty.call(BY_ID, mode) ? BY_ID[mode] : null;
    const slot = { "[": [0, -1], "]": [0, 1], "{": [1, -1], "}": [1, 1] }[e.key];
    if (slot && current && current.params[slot[0]]) {
      settings.nudge(current.params[slot[0]], slot[1]);
      e.preventDefault();
    }
  });
}
