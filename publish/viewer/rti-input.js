// Pointer input: drag to move the light (or pan with the Pan tool, shift, middle or right
// button), wheel and double-click to zoom about the pointer, two fingers to pinch-zoom and pan,
// and the light-direction disc. Everything acts through the callbacks in `controls`.

// The lowest light a drag gives, in degrees above the object's plane. Below it the bundles
// only extrapolate (no dome has a light there) and the image goes dark; the disc shows the limit
// as a ring, and a drag past it keeps the light on the ring.
export const MIN_ELEVATION_DEG = 15;

// Wheel zoom: the zoom factor is exp(-deltaY · k), proportional to how far the wheel or the
// trackpad moved (one 100-pixel notch is ×1.22), at most ×1.5 per event whatever the device
// reports; the events of one animation frame are applied together, about the pointer, so a
// trackpad's stream of small deltas zooms smoothly and a view read after the frame is final.
export const WHEEL_ZOOM = { perPixel: 0.002, pinchPerPixel: 0.01, maxStepLog: Math.log(1.5) };

// The light whose projection on the object's plane is (x, y), held at MIN_ELEVATION_DEG or
// above: a point beyond that ring is pulled back onto it, toward the centre.
export function lightAbove(x, y, minElevationDeg = MIN_ELEVATION_DEG) {
  const r = Math.hypot(x, y), rMax = Math.cos((minElevationDeg * Math.PI) / 180);
  if (r > rMax) { x *= rMax / r; y *= rMax / r; }
  return [x, y, Math.sqrt(Math.max(0, 1 - x * x - y * y))];
}

// The light for a point of a disc of radius R about (cx, cy), seen from above (x to the right,
// y up): the hemisphere's orthographic projection, held at MIN_ELEVATION_DEG or above.
export function lightOnDisc(px, py, cx, cy, radius, minElevationDeg = MIN_ELEVATION_DEG) {
  return lightAbove((px - cx) / radius, -(py - cy) / radius, minElevationDeg);
}

// The ring of the lowest light on the disc's SVG (viewBox 100 × 100, the hemisphere's radius 44).
function drawElevationLimit(widget) {
  const svg = widget.querySelector("svg");
  const dot = svg && svg.querySelector("#rti-light-ray");
  if (!svg || svg.querySelector(".rti-light-limit")) return;
  const ns = "http://www.w3.org/2000/svg";
  const ring = document.createElementNS(ns, "circle");
  ring.setAttribute("class", "rti-light-limit");
  ring.setAttribute("cx", "50");
  ring.setAttribute("cy", "50");
  ring.setAttribute("r", String(44 * Math.cos((MIN_ELEVATION_DEG * Math.PI) / 180)));
  const title = document.createElementNS(ns, "title");
  title.textContent = `lowest light: ${MIN_ELEVATION_DEG}° above the surface`;
  ring.appendChild(title);
  svg.insertBefore(ring, dot);
  widget.setAttribute("aria-description", `The light stays at least ${MIN_ELEVATION_DEG}° above the surface.`);
}

export function setupPointer(canvas, widget, controls) {
  drawElevationLimit(widget);
  const lightFromCanvas = (e) => {
    const rect = canvas.getBoundingClientRect();
    controls.setLight(...lightOnDisc(e.clientX - rect.left, e.clientY - rect.top, rect.width / 2, rect.height / 2,
      Math.min(rect.width, rect.height) / 2));
  };
  const pointers = new Map();
  let action = null; // "light" | "pan" | "pinch"
  let pinch = null;
  let lightBefore = null;
  const devicePoint = (e) => {
    const rect = canvas.getBoundingClientRect();
    const dpr = controls.deviceScale(rect.width);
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
    if (!controls.active()) return;
    canvas.setPointerCapture(e.pointerId);
    canvas.focus({ preventScroll: true });
    pointers.set(e.pointerId, devicePoint(e));
    if (pointers.size === 2) {
      // A second finger makes it a pinch: undo what the first finger did to the light.
      if (action === "light" && lightBefore) controls.setLight(...lightBefore);
      action = "pinch";
      pinch = pinchState();
    } else if (pointers.size === 1) {
      lightBefore = controls.getLight();
      const pan = controls.tool() === "pan" || e.shiftKey || e.button === 1 || e.button === 2;
      action = pan ? "pan" : "light";
      if (action === "light") lightFromCanvas(e);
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
      controls.panBy(next.cx - pinch.cx, next.cy - pinch.cy);
      controls.zoomAt(next.d / pinch.d, next.cx, next.cy);
      pinch = next;
    } else if (action === "pan") {
      controls.panBy(now[0] - prev[0], now[1] - prev[1]);
    } else if (action === "light") {
      lightFromCanvas(e);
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
  // Wheel and trackpad: the log-zoom gathered since the last animation frame.
  let pendingLog = 0, anchor = [0, 0], easing = false;
  const ease = () => {
    const part = pendingLog;
    pendingLog = 0;
    easing = false;
    controls.zoomAt(Math.exp(part), anchor[0], anchor[1]);
  };
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    if (!controls.active()) return;
    const unit = e.deltaMode === 1 ? 16 : e.deltaMode === 2 ? 400 : 1;
    // A pinch on a trackpad arrives as a wheel event with ctrlKey and small deltas.
    const k = e.ctrlKey ? WHEEL_ZOOM.pinchPerPixel : WHEEL_ZOOM.perPixel;
    const step = Math.max(-WHEEL_ZOOM.maxStepLog, Math.min(WHEEL_ZOOM.maxStepLog, -e.deltaY * unit * k));
    if (!Number.isFinite(step) || step === 0) return;
    pendingLog += step;
    anchor = devicePoint(e);
    if (!easing) {
      easing = true;
      requestAnimationFrame(ease);
    }
  }, { passive: false });
  canvas.addEventListener("dblclick", (e) => {
    const [px, py] = devicePoint(e);
    if (controls.active()) controls.zoomAt(e.shiftKey ? 0.5 : 2, px, py);
  });

  let widgetDrag = false;
  const fromWidget = (e) => {
    const rect = widget.querySelector("svg").getBoundingClientRect();
    controls.setLight(...lightOnDisc(e.clientX - rect.left, e.clientY - rect.top, rect.width / 2, rect.height / 2,
      rect.width * 0.44));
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
