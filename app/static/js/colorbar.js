// The colour bar under the map. It is drawn from the same lookup table and the same [vmin, vmax] as the
// map, so every colour on it is exactly a colour of the map. Ticks are in the quantity's unit: wide
// pixels of disparity, metres of depth (placed at d = f * B / z, so they are uneven), or confidence.

const PAD_X = 28;
const STRIP_H = 14;
const HEIGHT = 54;

function niceStep(span, maxTicks) {
  const raw = span / Math.max(1, maxTicks);
  const mag = 10 ** Math.floor(Math.log10(raw));
  for (const m of [1, 2, 2.5, 5, 10]) if (m * mag >= raw) return m * mag;
  return 10 * mag;
}

function decimals(step) {
  return Math.max(0, Math.min(4, -Math.floor(Math.log10(step) + 1e-9)));
}

/** Ticks of a linear quantity: [{t in [0, 1], label}]. */
function linearTicks(vmin, vmax, widthPx) {
  const step = niceStep(vmax - vmin, Math.max(2, Math.floor(widthPx / 70)));
  const out = [];
  const digits = decimals(step);
  for (let v = Math.ceil(vmin / step) * step; v <= vmax + step * 1e-6; v += step) {
    out.push({ t: (v - vmin) / (vmax - vmin), label: v.toFixed(digits) });
  }
  return out;
}

/** Ticks in metres on a disparity bar: depth z sits where the disparity is f * B / z. */
function depthTicks(vmin, vmax, fb, widthPx) {
  const zNear = fb / vmax;
  // Far depths crowd the bar's low end (d -> 0 is z -> infinity); ticks stop at 30x the nearest depth.
  const zFar = Math.min(vmin > 0 ? fb / vmin : Infinity, 30 * zNear);
  const candidates = [];
  const lo = Math.floor(Math.log10(zNear)), hi = Math.ceil(Math.log10(zFar));
  for (let k = lo; k <= hi; k++) {
    for (const m of [1, 1.5, 2, 3, 4, 5, 7]) candidates.push(m * 10 ** k);
  }
  const minGap = 56 / Math.max(1, widthPx);
  const ticks = [];
  // Coarse values first (1, 2, 5 x 10^k), then fill in where there is room.
  const rank = (z) => { const m = z / 10 ** Math.floor(Math.log10(z) + 1e-9); return [1, 5, 2, 3, 1.5, 4, 7].indexOf(Math.round(m * 10) / 10); };
  candidates.sort((a, b) => rank(a) - rank(b) || a - b);
  for (const z of candidates) {
    if (z < zNear || z > zFar) continue;
    const t = (fb / z - vmin) / (vmax - vmin);
    if (t < 0 || t > 1 || ticks.some((o) => Math.abs(o.t - t) < minGap)) continue;
    ticks.push({ t, label: z >= 10 ? z.toFixed(0) : z >= 1 ? String(+z.toFixed(1)) : String(+z.toFixed(2)) });
  }
  return ticks.sort((a, b) => a.t - b.t);
}

/**
 * Draws the bar into ``canvas`` (which takes its CSS width). ``kind``: "px" (disparity), "m" (depth:
 * give ``fb`` = focal_px * baseline_m) or "conf". ``marker``: a value of the bar's quantity to point
 * at (the hover read-out), or null.
 */
export function drawColorbar(canvas, lut, vmin, vmax, { kind = "px", fb = null, marker = null } = {}) {
  const cssW = canvas.clientWidth || canvas.parentElement.clientWidth || 600;
  const dpr = window.devicePixelRatio || 1;
  canvas.width = Math.round(cssW * dpr);
  canvas.height = Math.round(HEIGHT * dpr);
  canvas.style.height = `${HEIGHT}px`;
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, cssW, HEIGHT);
  const x0 = PAD_X, w = Math.max(10, cssW - 2 * PAD_X), y0 = 16;
  for (let i = 0; i < 256; i++) {
    ctx.fillStyle = `rgb(${lut[3 * i]},${lut[3 * i + 1]},${lut[3 * i + 2]})`;
    ctx.fillRect(x0 + (i / 256) * w, y0, w / 256 + 0.6, STRIP_H);
  }
  const styles = getComputedStyle(canvas);
  const ink = styles.getPropertyValue("--ink").trim() || "#1f2430";
  const muted = styles.getPropertyValue("--muted").trim() || "#5d6677";
  ctx.strokeStyle = muted;
  ctx.lineWidth = 1;
  ctx.strokeRect(x0 + 0.5, y0 + 0.5, w - 1, STRIP_H - 1);
  ctx.font = "11px system-ui, -apple-system, 'Segoe UI', Roboto, sans-serif";
  ctx.textBaseline = "top";
  ctx.textAlign = "center";
  ctx.fillStyle = ink;
  const ticks = kind === "m" && fb ? depthTicks(vmin, vmax, fb, w) : linearTicks(vmin, vmax, w);
  for (const { t, label } of ticks) {
    const x = x0 + t * w;
    ctx.fillRect(Math.round(x) - 0.5, y0 + STRIP_H, 1, 4);
    ctx.fillText(label, x, y0 + STRIP_H + 6);
  }
  ctx.textAlign = "left";
  ctx.fillStyle = muted;
  const unit = { px: "disparity, wide px (near = bright)", m: "depth, m (near = bright; ticks at d = f·B / z)", conf: "confidence" }[kind];
  ctx.fillText(unit, x0, 1);
  ctx.textAlign = "right";
  ctx.fillText(kind === "conf" ? "0 – 1" : "1st–99th percentile; clipped outside", x0 + w, 1);
  if (marker !== null && Number.isFinite(marker)) {
    const t = Math.min(1, Math.max(0, (marker - vmin) / (vmax - vmin)));
    const x = x0 + t * w;
    ctx.fillStyle = ink;
    ctx.beginPath();
    ctx.moveTo(x, y0 + STRIP_H - 1);
    ctx.lineTo(x - 5, y0 - 5);
    ctx.lineTo(x + 5, y0 - 5);
    ctx.closePath();
    ctx.fill();
    ctx.strokeStyle = "#fff";
    ctx.stroke();
  }
}
