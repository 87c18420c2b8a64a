// Overlays on the images: the tele FOV (nominal and as rig=auto found it) and the focus point.

import { $, state } from "./page.js";
import { teleRect } from "./rig.js";

const SVG_NS = "http://www.w3.org/2000/svg";

export function currentRect() {
  const w = state.images.wide;
  if (!w?.width) return null;
  return teleRect(w.width, w.height, Number($("zoom").value), $("tele-rect").value);
}

function svgEl(tag, attrs) {
  const el = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, v);
  return el;
}

function drawOverlay(svg, width, height, { rect = null, quad = null, focus = null, rectLabel = false } = {}) {
  svg.replaceChildren();
  if (!width) return;
  svg.setAttribute("viewBox", `0 0 ${width} ${height}`);
  svg.setAttribute("preserveAspectRatio", "none");
  if (rect) {
    const [x0, y0, x1, y1] = rect;
    svg.append(svgEl("rect", { x: x0, y: y0, width: x1 - x0, height: y1 - y0, class: "tele-rect-halo" }));
    svg.append(svgEl("rect", { x: x0, y: y0, width: x1 - x0, height: y1 - y0, class: "tele-rect" }));
    if (rectLabel) {
      // Above the rectangle's top-left corner, or just inside it when there is no room above.
      const fs = Math.max(10, Math.round(width / 55));
      const ty = y0 > fs * 1.3 ? y0 - fs * 0.35 : y0 + fs * 1.1;
      const t = svgEl("text", { x: x0 + 2, y: ty, class: "tele-label", "font-size": fs });
      t.textContent = "tele FOV";
      svg.append(t);
    }
  }
  if (quad) {
    // Where rig=auto found the tele: its (rolled) outline, solid, over the nominal dashed rectangle.
    const points = quad.map(([x, y]) => `${x},${y}`).join(" ");
    svg.append(svgEl("polygon", { points, class: "tele-rect-halo" }));
    svg.append(svgEl("polygon", { points, class: "tele-estimated" }));
    if (rectLabel) {
      const fs = Math.max(10, Math.round(width / 55));
      const [bx, by] = quad[3];
      const t = svgEl("text", { x: bx + 2, y: by + fs * 1.1 < height ? by + fs * 1.1 : by - fs * 0.35,
        class: "tele-label tele-estimated-label", "font-size": fs });
      t.textContent = "tele found (rig=auto)";
      svg.append(t);
    }
  }
  if (focus) {
    const [fx, fy] = focus;
    const r = Math.max(6, width / 70);
    svg.append(svgEl("circle", { cx: fx + 0.5, cy: fy + 0.5, r, class: "focus-halo" }));
    svg.append(svgEl("circle", { cx: fx + 0.5, cy: fy + 0.5, r, class: "focus-ring" }));
    svg.append(svgEl("circle", { cx: fx + 0.5, cy: fy + 0.5, r: r / 5, class: "focus-dot" }));
  }
}

export function drawOverlays() {
  const w = state.images.wide;
  const rect = currentRect();
  const r = state.result;
  // The estimate belongs to the pair it was found on: drawn while that result is shown.
  const quad = r?.teleRig?.source === "auto" ? r.teleRig.corners_px : null;
  drawOverlay($("overlay-wide"), w?.width, w?.height, { rect, quad, focus: state.focus, rectLabel: true });
  drawOverlay($("overlay-map"), r?.width, r?.height, { rect: r?.rect, quad, focus: state.focus });
  drawOverlay($("overlay-bokeh"), r?.width, r?.height, { focus: state.bokeh?.focus });
}

/** Wide-image pixel under a pointer event on an element that shows the whole image. */
export function pixelAt(e, el, width, height) {
  const b = el.getBoundingClientRect();
  const x = Math.floor(((e.clientX - b.left) / b.width) * width);
  const y = Math.floor(((e.clientY - b.top) / b.height) * height);
  if (x < 0 || y < 0 || x >= width || y >= height) return null;
  return [x, y];
}
