// The result: the disparity (or depth, or confidence) map with its colour bar, the run's details and timings,
// and the read-out under the cursor.

import { clearBokeh } from "./bokeh.js";
import { drawColorbar } from "./colorbar.js";
import { colorize, INFERNO, VIRIDIS } from "./colormap.js";
import { camera, refreshControls } from "./controls.js";
import { drawOverlays } from "./overlays.js";
import { $, fmt, state } from "./page.js";
import { describeTeleRig } from "./rig.js";

export function clearResult() {
  state.result = null;
  state.hover = null;
  clearBokeh();
  const canvas = $("map");
  canvas.width = 0;
  canvas.height = 0;
  canvas.setAttribute("aria-label", "No disparity computed yet");
  $("ph-map").hidden = false;
  $("colorbar-wrap").hidden = true;
  $("view-disparity").checked = true;
  state.view = "disparity";
  $("run-info").replaceChildren(Object.assign(document.createElement("dt"), { textContent: "Mode" }),
    Object.assign(document.createElement("dd"), { textContent: "–" }));
  $("timings").tBodies[0].replaceChildren(row("–", ""));
  $("render").disabled = true;
  $("readout").textContent = "Hover over an image to read the value under the cursor.";
  drawOverlays();
  refreshControls();
}

function row(name, value, cls = "") {
  const tr = document.createElement("tr");
  if (cls) tr.className = cls;
  tr.append(Object.assign(document.createElement("th"), { scope: "row", textContent: name }),
    Object.assign(document.createElement("td"), { textContent: value }));
  return tr;
}

export function renderResult() {
  const r = state.result;
  if (!r) return;
  const canvas = $("map");
  if (canvas.width !== r.width || canvas.height !== r.height) {
    canvas.width = r.width;
    canvas.height = r.height;
  }
  $("ph-map").hidden = true;
  renderMap();
  // Run details and timings.
  const info = $("run-info");
  info.replaceChildren();
  const kv = (k, v) => info.append(Object.assign(document.createElement("dt"), { textContent: k }),
    Object.assign(document.createElement("dd"), { textContent: v }));
  kv("Mode", r.mode ?? "?");
  kv("Stereo", r.stereo ?? "?");
  kv("Models", r.models || "none (classical)");
  kv("Rig", describeTeleRig(r.teleRig));
  kv("Size", `${r.width}×${r.height} px`);
  kv("Valid", r.range ? `${(100 * r.range.validFraction).toFixed(1)} %` : "0 %");
  const body = $("timings").tBodies[0];
  body.replaceChildren();
  for (const t of r.timings) body.append(row(t.name, `${fmt(t.ms, 1)} ms`, ["queue", "inference"].includes(t.name) ? "" : "stage"));
  body.append(row("round trip", `${fmt(r.roundTripMs, 0)} ms`, "total"));
  $("render").disabled = false;
  drawOverlays();
  refreshControls();
}

function mapSpec() {
  const r = state.result;
  if (state.view === "confidence" && r.confidence) {
    return { values: r.confidence, lut: VIRIDIS, vmin: 0, vmax: 1, kind: "conf" };
  }
  const cam = camera();
  const range = r.range ?? { vmin: 0, vmax: 1 };
  return { values: r.disparity, lut: INFERNO, vmin: range.vmin, vmax: range.vmax, kind: cam ? "m" : "px",
    fb: cam ? cam.f * cam.b : null };
}

export function renderMap() {
  const r = state.result;
  const spec = mapSpec();
  const ctx = $("map").getContext("2d");
  ctx.putImageData(colorize(spec.values, r.width, r.height, spec.lut, spec.vmin, spec.vmax), 0, 0);
  const what = spec.kind === "conf" ? "Confidence map" : "Full-FOV disparity map";
  $("map").setAttribute("aria-label", `${what}, ${r.width} by ${r.height} pixels` + (spec.kind === "conf" ? ", 0 to 1"
    : `, ${fmt(spec.vmin)} to ${fmt(spec.vmax)} pixels of disparity`));
  $("colorbar-wrap").hidden = false;
  renderColorbar();
}

export function renderColorbar() {
  const r = state.result;
  if (!r) return;
  const spec = mapSpec();
  let marker = null;
  if (state.hover) {
    const i = state.hover[1] * r.width + state.hover[0];
    marker = spec.values[i];
  }
  drawColorbar($("colorbar"), spec.lut, spec.vmin, spec.vmax, { kind: spec.kind, fb: spec.fb, marker });
  $("colorbar").setAttribute("aria-label", spec.kind === "conf" ? "Colour bar: confidence from 0 to 1" :
    `Colour bar: disparity from ${fmt(spec.vmin)} to ${fmt(spec.vmax)} wide pixels` +
    (spec.fb ? `, depth ${fmt(spec.fb / spec.vmax)} to ${fmt(spec.fb / spec.vmin)} m` : ""));
}

export function updateReadout(px) {
  state.hover = px;
  const out = $("readout");
  const r = state.result;
  if (!px) {
    out.textContent = r ? "Hover over an image to read the value under the cursor." : out.textContent;
    renderColorbar();
    return;
  }
  const [x, y] = px;
  if (!r) {
    out.textContent = `x ${x}, y ${y}`;
    return;
  }
  const i = y * r.width + x;
  const d = r.disparity[i];
  const parts = [`x ${x}, y ${y}`, `disparity ${Number.isFinite(d) ? `${d.toFixed(2)} px` : "invalid"}`];
  const cam = camera();
  if (cam && Number.isFinite(d)) parts.push(`depth ${d > 0 ? `${(cam.f * cam.b / d).toFixed(2)} m` : "∞"}`);
  if (r.confidence) parts.push(`confidence ${fmt(r.confidence[i])}`);
  out.textContent = parts.join(" · ");
  renderColorbar();
}
