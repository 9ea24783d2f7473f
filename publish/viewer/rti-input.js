// Pointer input: drag to move the light (or pan with the Pan tool, shift, middle or right
// button), wheel and double-click to zoom about the pointer, two fingers to pinch-zoom and pan,
// and the light-direction disc. Everything acts through the callbacks in `controls`.

export function setupPointer(canvas, widget, controls) {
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
      if (action === "light") controls.lightAt(e);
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
      controls.lightAt(e);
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
    if (controls.active()) controls.zoomAt(Math.exp(-e.deltaY * unit * 0.0015), px, py);
  }, { passive: false });
  canvas.addEventListener("dblclick", (e) => {
    const [px, py] = devicePoint(e);
    if (controls.active()) controls.zoomAt(e.shiftKey ? 0.5 : 2, px, py);
  });

  let widgetDrag = false;
  const fromWidget = (e) => {
    const rect = widget.querySelector("svg").getBoundingClientRect();
    controls.lightFromPoint(e.clientX - rect.left, e.clientY - rect.top, rect.width / 2, rect.height / 2, rect.width * 0.44);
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
