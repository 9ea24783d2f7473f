// The metadata panel and the light's description: every text from the bundle goes in with
// textContent, never as HTML, so markup in metadata is shown, not interpreted.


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

export function showMetadata(bundle, model, $) {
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

export function describeLight([x, y, z]) {
  const elevation = Math.round((Math.asin(Math.min(1, Math.max(-1, z))) * 180) / Math.PI);
  if (Math.hypot(x, y) < 0.05) return "light from the front";
  const names = ["right", "upper right", "top", "upper left", "left", "lower left", "bottom", "lower right"];
  const octant = Math.round(((Math.atan2(y, x) * 180) / Math.PI + 360) % 360 / 45) % 8;
  return `light from the ${names[octant]}, ${elevation}° above the surface`;
}
