// The demo page: pick a wide/tele pair, compute the full-FOV disparity (POST /v1/disparity, format=npy,
// with the confidence map alongside), colourise it here with an exact colour bar, then refocus with
// POST /v1/bokeh from that cached disparity. No build step, no third-party code.

import { apiFetch, getJson, parseServerTiming, ProblemError } from "./js/api.js";
import { colorize, INFERNO, robustRange, VIRIDIS } from "./js/colormap.js";
import { drawColorbar } from "./js/colorbar.js";
import { disparityToDepthM, encodeKittiPng, encodeNpy, encodePfm, encodePly, parseNpz } from "./js/formats.js";
import { describeTeleRig, parseTeleRig, teleRect } from "./js/rig.js";

const $ = (id) => document.getElementById(id);
const SVG_NS = "http://www.w3.org/2000/svg";

const state = {
  images: { wide: null, tele: null }, // {blob, name, url, width, height} (width null: not decodable)
  modes: [], defaultMode: null,
  examples: [],
  result: null, // {width, height, disparity, npy, range, confidence, confNpy, timings, ...}
  view: "disparity",
  focus: null, // [x, y] wide pixels
  bokeh: null, // {blob, url, focus}
  busy: null, // {controller, label, t0, timer}
  hover: null, // [x, y]
};

// -- errors next to their controls -----------------------------------------------------------------
// Each error slot (p#err-KEY) and the controls it describes.
const ERROR_CONTROLS = {
  wide: ["file-wide"], tele: ["file-tele"], mode: ["mode"], stereo: ["stereo"], zoom: ["zoom"],
  tele_rect: ["tele-rect"], rig: ["rig"], camera: ["focal", "baseline"], run: [], focus: ["focus-x", "focus-y"],
  strength: ["strength"], max_radius: ["max-radius"], bokeh: [],
};
// Query and form field names of the API -> error slot.
const FIELD_SLOTS = {
  wide: "wide", tele: "tele", mode: "mode", stereo: "stereo", zoom: "zoom", tele_rect: "tele_rect",
  rig: "rig", tele_x0: "rig", focal_px: "camera", baseline_m: "camera", focus_x: "focus", focus_y: "focus", strength: "strength",
  max_radius: "max_radius", disparity: "bokeh",
};

function showError(slot, message, problem = null) {
  const el = $(`err-${slot}`);
  el.replaceChildren();
  const text = document.createElement("span");
  text.className = "detail";
  text.textContent = message;
  el.append(text);
  if (problem && problem.status) {
    const meta = document.createElement("span");
    meta.className = "problem-meta";
    meta.textContent = ` ${problem.status} ${problem.title ?? ""}`.trimEnd();
    el.append(meta);
  }
  el.hidden = false;
  for (const id of ERROR_CONTROLS[slot]) $(id).setAttribute("aria-invalid", "true");
}

function clearErrors(...slots) {
  for (const slot of slots.length ? slots : Object.keys(ERROR_CONTROLS)) {
    const el = $(`err-${slot}`);
    el.hidden = true;
    el.replaceChildren();
    for (const id of ERROR_CONTROLS[slot]) $(id).removeAttribute("aria-invalid");
  }
}

/** The error slot of a problem: the field a validation error names, else what its detail is about. */
function slotFor(problem, fallback) {
  const loc = problem.errors?.[0]?.loc;
  if (Array.isArray(loc) && loc.length >= 2 && FIELD_SLOTS[loc[1]]) return FIELD_SLOTS[loc[1]];
  const d = (problem.detail ?? "").toLowerCase();
  if (d.startsWith("the wide image")) return "wide";
  if (d.startsWith("the tele image")) return "tele";
  if (d.startsWith("the disparity")) return "bokeh";
  // rig=auto could not find the tele (its detail suggests tele_rect): said at the rig control.
  if (d.startsWith("rig=auto") || d.includes("tele_x0")) return "rig";
  // A tele image that does not fit the rig is a mismatched pair: said at the tele image.
  if (d.includes("tele image aspect") || /tele image of \d+x\d+/.test(d)) return "tele";
  if (d.includes("tele rectangle") || d.includes("tele_rect")) return "tele_rect";
  if (d.includes("zoom")) return "zoom";
  if (d.includes("wide image of")) return "wide";
  if (d.includes("focus")) return "focus";
  if (d.includes("max_radius")) return "max_radius";
  if (d.includes("strength")) return "strength";
  if (d.includes("stereo")) return "stereo";
  if (problem.status === 409 || d.includes("mode")) return "mode";
  return fallback;
}

function showProblem(err, fallback) {
  if (err instanceof ProblemError) {
    const slot = slotFor(err.problem, fallback);
    showError(slot, err.problem.detail, err.problem);
    return slot;
  }
  showError(fallback, `Unexpected error: ${err.message ?? err}`);
  console.error(err);
  return fallback;
}

// -- busy state ----------------------------------------------------------------------------------------
function begin(label) {
  const controller = new AbortController();
  state.busy = { controller, label, t0: performance.now(), timer: null, note: "" };
  const tick = () => {
    const s = ((performance.now() - state.busy.t0) / 1000).toFixed(1);
    setStatus(state.busy.note || `${state.busy.label} ${s} s`);
  };
  tick();
  state.busy.timer = setInterval(tick, 200);
  $("activity").hidden = false;
  document.body.classList.add("is-busy");
  $("result-card").setAttribute("aria-busy", "true");
  refreshControls();
  return controller;
}

function end(message) {
  if (!state.busy) return;
  clearInterval(state.busy.timer);
  state.busy = null;
  $("activity").hidden = true;
  document.body.classList.remove("is-busy");
  $("result-card").removeAttribute("aria-busy");
  setStatus(message ?? "");
  refreshControls();
}

function onBusy(secondsLeft) {
  if (!state.busy) return;
  state.busy.note = secondsLeft > 0 ? `Service busy, retrying in ${secondsLeft} s…` : "";
  if (state.busy.note) setStatus(state.busy.note);
}

function setStatus(text) {
  $("status").textContent = text;
  $("activity-text").textContent = text;
}

function refreshControls() {
  const busy = state.busy !== null;
  const r = state.result;
  const needs = {
    result: Boolean(r), confidence: Boolean(r?.confidence), depth: Boolean(r && camera()),
    bokeh: Boolean(state.bokeh),
  };
  for (const el of document.querySelectorAll("[data-busy-disable], [data-needs], .example-buttons button")) {
    const need = el.dataset.needs;
    el.disabled = (busy && (el.hasAttribute("data-busy-disable") || el.closest(".example-buttons")))
      || (need !== undefined && !needs[need]);
  }
  for (const id of ["file-wide", "file-tele"]) $(id).closest(".input-col").classList.toggle("disabled", busy);
  $("cancel").disabled = !busy;
  $("view-confidence").disabled = !r?.confidence;
  $("split").disabled = !state.bokeh;
  $("dl-hint").hidden = needs.depth || !r;
}

// -- images ----------------------------------------------------------------------------------------------
async function setImage(which, blob, name) {
  clearErrors(which);
  const old = state.images[which];
  if (old) URL.revokeObjectURL(old.url);
  const entry = { blob, name, url: URL.createObjectURL(blob), width: null, height: null };
  state.images[which] = entry;
  const img = $(`img-${which}`);
  const ph = $(`ph-${which}`);
  try {
    const bmp = await createImageBitmap(blob);
    entry.width = bmp.width;
    entry.height = bmp.height;
    bmp.close();
    img.src = entry.url;
    await img.decode().catch(() => {});
    img.alt = which === "wide"
      ? `Wide image ${name}, ${entry.width} by ${entry.height} pixels, with the tele field of view outlined`
      : `Tele image ${name}, ${entry.width} by ${entry.height} pixels`;
    img.hidden = false;
    ph.hidden = true;
  } catch {
    img.hidden = true;
    img.removeAttribute("src");
    ph.hidden = false;
    ph.replaceChildren(Object.assign(document.createElement("strong"), { textContent: `Cannot preview ${name}` }),
      Object.assign(document.createElement("span"), { textContent: "The browser cannot read it as an image; the server will say why." }));
  }
  const kb = (blob.size / 1024).toFixed(0);
  $(`meta-${which}`).textContent = entry.width
    ? `${name} · ${entry.width}×${entry.height} px · ${kb} KB` : `${name} · ${kb} KB`;
  clearResult();
  drawOverlays();
}

function wireDrop(which) {
  const zone = $(`drop-${which}`);
  const input = $(`file-${which}`);
  input.addEventListener("change", () => {
    const f = input.files?.[0];
    if (f) setImage(which, f, f.name);
    input.value = ""; // choosing the same file again fires change again
  });
  zone.addEventListener("dragover", (e) => {
    e.preventDefault();
    zone.classList.toggle("dragging", !state.busy);
    e.dataTransfer.dropEffect = state.busy ? "none" : "copy";
  });
  zone.addEventListener("dragleave", () => zone.classList.remove("dragging"));
  zone.addEventListener("drop", (e) => {
    e.preventDefault();
    zone.classList.remove("dragging");
    if (state.busy) return;
    const f = e.dataTransfer.files?.[0];
    if (f) setImage(which, f, f.name);
  });
}

// -- overlays: the tele FOV and the focus point ----------------------------------------------------------
function currentRect() {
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

function drawOverlays() {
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
function pixelAt(e, el, width, height) {
  const b = el.getBoundingClientRect();
  const x = Math.floor(((e.clientX - b.left) / b.width) * width);
  const y = Math.floor(((e.clientY - b.top) / b.height) * height);
  if (x < 0 || y < 0 || x >= width || y >= height) return null;
  return [x, y];
}

// -- fusion modes ----------------------------------------------------------------------------------------
async function loadModes() {
  try {
    const data = await getJson("/v1/fusion-modes");
    state.modes = data.modes;
    state.defaultMode = data.default;
    clearErrors("mode");
  } catch (err) {
    showProblem(err, "mode");
    setTimeout(loadModes, 3000);
    return;
  }
  const sel = $("mode");
  const keep = sel.value;
  sel.replaceChildren();
  for (const m of state.modes) {
    const opt = new Option(m.available ? m.name : `${m.name} (unavailable)`, m.name);
    opt.disabled = !m.available;
    opt.title = m.available ? m.description : m.reason;
    if (m.name === state.defaultMode) opt.textContent += " — default";
    sel.append(opt);
  }
  const pick = [keep, state.defaultMode].find((n) => state.modes.some((m) => m.name === n && m.available));
  sel.value = pick ?? state.modes.find((m) => m.available)?.name ?? "";
  updateModeInfo();
}

function updateModeInfo() {
  const m = state.modes.find((x) => x.name === $("mode").value);
  const desc = $("mode-desc");
  desc.replaceChildren();
  if (m) desc.append(`${m.description} `, Object.assign(document.createElement("span"),
    { className: "muted", textContent: `Paper: ${m.paper_row}.` }));
  renderUnavailable();
  // Stereo sources of this mode.
  const sel = $("stereo");
  const keep = sel.value;
  sel.replaceChildren(new Option("auto", ""));
  const reasons = [];
  for (const s of ["learned", "classical"]) {
    const a = m?.stereo?.[s];
    const opt = new Option(a && !a.available ? `${s} (unavailable)` : s, s);
    opt.disabled = Boolean(a && !a.available);
    if (opt.disabled) reasons.push(`${s} ${shortReason(a.reason)}`);
    sel.append(opt);
  }
  sel.value = [...sel.options].some((o) => o.value === keep && !o.disabled) ? keep : "";
  $("stereo-desc").textContent = reasons.length ? `Not with this mode: ${reasons.join("; ")}.` :
    "auto: classical (OpenCV SGBM, no model) when the mode can run with it, else learned (MT-TW-SMNet).";
}

// The server's reasons name the missing models, then list the modes that do work; that list is the
// same for every mode, so the page shows it once and each reason without it.
const WORKING_MODES = /;\s*modes that work with the loaded models:\s*(.*)$/;

function shortReason(reason) {
  return (reason ?? "").replace(WORKING_MODES, "").replace(/^mode '[^']+' with stereo=\w+\s*/, "");
}

function renderUnavailable() {
  const holder = $("unavailable");
  holder.replaceChildren();
  const off = state.modes.filter((x) => !x.available);
  holder.hidden = off.length === 0;
  if (!off.length) return;
  const details = document.createElement("details");
  details.className = "unavailable";
  details.append(Object.assign(document.createElement("summary"),
    { textContent: `${off.length} of ${state.modes.length} modes cannot run with the loaded models` }));
  const table = document.createElement("table");
  table.className = "reasons";
  const head = table.createTHead().insertRow();
  for (const t of ["Mode", "stereo=learned", "stereo=classical"]) {
    head.append(Object.assign(document.createElement("th"), { scope: "col", textContent: t }));
  }
  const body = table.createTBody();
  for (const m of off) {
    const tr = body.insertRow();
    tr.append(Object.assign(document.createElement("th"), { scope: "row" }));
    tr.cells[0].append(Object.assign(document.createElement("code"), { textContent: m.name }));
    for (const s of ["learned", "classical"]) {
      const a = m.stereo?.[s];
      tr.insertCell().textContent = !a ? "–" : a.available ? "available" : shortReason(a.reason);
    }
  }
  details.append(table);
  const working = off.flatMap((m) => Object.values(m.stereo ?? {}))
    .map((a) => WORKING_MODES.exec(a.reason ?? "")?.[1]).find(Boolean);
  if (working) {
    details.append(Object.assign(document.createElement("p"),
      { className: "hint", textContent: `Modes that work with the loaded models: ${working}` }));
  }
  holder.append(details);
}

// -- running -----------------------------------------------------------------------------------------------
function camera() {
  const f = Number($("focal").value), b = Number($("baseline").value);
  if ($("focal").value === "" || $("baseline").value === "") return null;
  return f > 0 && b > 0 && Number.isFinite(f * b) ? { f, b } : null;
}

function checkCamera() {
  clearErrors("camera");
  const fs = $("focal").value.trim(), bs = $("baseline").value.trim();
  if ((fs === "") !== (bs === "")) {
    showError("camera", "Give both the focal length and the baseline for depth in metres, or neither.");
    return false;
  }
  if (fs !== "" && !camera()) {
    showError("camera", "The focal length and the baseline must be positive numbers.");
    return false;
  }
  return true;
}

function query(params) {
  const q = new URLSearchParams();
  for (const [k, v] of Object.entries(params)) if (v !== null && v !== undefined && v !== "") q.set(k, String(v));
  return q.toString();
}

function rigParams() {
  return { mode: $("mode").value, stereo: $("stereo").value, zoom: $("zoom").value.trim(),
    tele_rect: $("tele-rect").value.trim(), rig: $("rig").value };
}

async function runDisparity() {
  if (state.busy) return;
  clearErrors();
  const { wide, tele } = state.images;
  if (!wide || !tele) {
    showError(!wide ? "wide" : "tele", `Choose a ${!wide ? "wide" : "tele"} image first, or try an example.`);
    return;
  }
  if (!checkCamera()) return;
  const params = rigParams();
  const form = () => {
    const f = new FormData();
    f.append("wide", wide.blob, wide.name);
    f.append("tele", tele.blob, tele.name);
    return f;
  };
  const controller = begin("Computing disparity…");
  const { signal } = controller;
  const t0 = performance.now();
  try {
    // One request: the npz holds the disparity and its confidence, computed by one pipeline run.
    const resp = await apiFetch(`/v1/disparity?${query({ ...params, format: "npz" })}`,
      { method: "POST", body: form(), signal, onBusy });
    const bundle = await resp.arrayBuffer();
    const ms = performance.now() - t0;
    const { disparity: disp, confidence: conf } = parseNpz(bundle);
    if (!disp || !conf) throw new Error("the service's npz lacks the disparity or the confidence");
    const [h, w] = disp.shape;
    if (wide.width && (w !== wide.width || h !== wide.height)) {
      throw new Error(`the disparity is ${w}×${h}, the wide image ${wide.width}×${wide.height}`);
    }
    clearResult();
    // The rig the answer was computed with (for rig=auto, the estimated one): its rectangle is the map's.
    const teleRig = parseTeleRig(resp.headers.get("X-Tele-Rig"));
    state.result = {
      width: w, height: h, disparity: disp.data, npy: disp.bytes, range: robustRange(disp.data),
      rect: teleRig?.rect ?? currentRect(), teleRig, confidence: conf.data, confNpy: conf.bytes, wideName: wide.name,
      timings: parseServerTiming(resp.headers.get("Server-Timing")), roundTripMs: ms,
      mode: resp.headers.get("X-Fusion-Mode"), stereo: resp.headers.get("X-Stereo-Source"),
      models: resp.headers.get("X-Models"), requestId: resp.headers.get("X-Request-ID"),
    };
    renderResult();
    end(`Done in ${((performance.now() - t0) / 1000).toFixed(1)} s.`);
    if (state.focus && inImage(state.focus)) renderBokeh();
  } catch (err) {
    controller.abort();
    if (err.name === "AbortError") {
      end("Cancelled.");
    } else {
      end("");
      showProblem(err, "run");
    }
    if (state.result) renderResult();
  }
}

function inImage([x, y]) {
  const r = state.result;
  return r && x >= 0 && y >= 0 && x <= r.width - 1 && y <= r.height - 1;
}

// -- the result -------------------------------------------------------------------------------------
function clearResult() {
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

function fmt(v, digits = 2) {
  return Number.isFinite(v) ? v.toFixed(digits) : "invalid";
}

function renderResult() {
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

function renderMap() {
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

function renderColorbar() {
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

function updateReadout(px) {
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

// -- bokeh ------------------------------------------------------------------------------------------
function clearBokeh() {
  if (state.bokeh) URL.revokeObjectURL(state.bokeh.url);
  state.bokeh = null;
  $("img-after").hidden = true;
  $("img-after").removeAttribute("src");
  $("img-before").hidden = true;
  $("divider").hidden = true;
  $("ph-bokeh").hidden = false;
  $("bokeh-info").textContent = "";
  $("compare").classList.remove("ready");
}

function setFocus(px, render = true) {
  state.focus = px;
  $("focus-x").value = px ? px[0] : "";
  $("focus-y").value = px ? px[1] : "";
  clearErrors("focus", "bokeh");
  drawOverlays();
  if (!render) return;
  if (!state.result) {
    showError("focus", "Compute the disparity first: the bokeh is rendered from it.");
    return;
  }
  renderBokeh();
}

async function renderBokeh() {
  if (state.busy) return;
  const r = state.result;
  clearErrors("focus", "strength", "max_radius", "bokeh", "wide");
  if (!r) {
    showError("focus", "Compute the disparity first: the bokeh is rendered from it.");
    return;
  }
  const fx = $("focus-x").value.trim(), fy = $("focus-y").value.trim();
  if (fx === "" || fy === "") {
    showError("focus", "Click the wide image or the disparity map, or type x and y.");
    return;
  }
  const wide = state.images.wide;
  const form = new FormData();
  form.append("wide", wide.blob, wide.name);
  form.append("disparity", new Blob([r.npy], { type: "application/x-npy" }), "disparity.npy");
  const params = { focus_x: fx, focus_y: fy, strength: $("strength").value, max_radius: $("max-radius").value,
    format: "png" };
  const controller = begin("Rendering bokeh…");
  const t0 = performance.now();
  try {
    const resp = await apiFetch(`/v1/bokeh?${query(params)}`, { method: "POST", body: form, signal: controller.signal, onBusy });
    const blob = await resp.blob();
    const url = URL.createObjectURL(blob);
    const after = $("img-after");
    after.src = url;
    await after.decode();
    if (state.bokeh) URL.revokeObjectURL(state.bokeh.url);
    const focus = [Math.round(Number(fx)), Math.round(Number(fy))];
    state.bokeh = { blob, url, focus, strength: params.strength, maxRadius: params.max_radius };
    const before = $("img-before");
    before.src = wide.url;
    before.alt = `Wide image ${wide.name} before the bokeh`;
    after.alt = `Bokeh render of ${wide.name} focused at x ${focus[0]}, y ${focus[1]}, strength ${params.strength}, ` +
      `maximum radius ${params.max_radius} px`;
    before.hidden = false;
    after.hidden = false;
    $("divider").hidden = false;
    $("ph-bokeh").hidden = true;
    $("compare").classList.add("ready");
    applySplit();
    const timings = parseServerTiming(resp.headers.get("Server-Timing"));
    const inf = timings.find((t) => t.name === "inference");
    $("bokeh-info").textContent = `Focused at (${focus[0]}, ${focus[1]}); rendered in ${fmt(inf?.ms ?? NaN, 0)} ms ` +
      `(round trip ${fmt(performance.now() - t0, 0)} ms), from the cached disparity.`;
    drawOverlays();
    end(`Bokeh rendered in ${((performance.now() - t0) / 1000).toFixed(1)} s.`);
  } catch (err) {
    if (err.name === "AbortError") {
      end("Cancelled.");
    } else {
      end("");
      showProblem(err, "bokeh");
    }
  }
}

function applySplit() {
  const v = Number($("split").value);
  $("img-after").style.clipPath = `inset(0 0 0 ${v}%)`;
  $("divider").style.left = `${v}%`;
}

// -- downloads ----------------------------------------------------------------------------------------
function save(bytes, filename, type) {
  const blob = bytes instanceof Blob ? bytes : new Blob([bytes], { type });
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob);
  a.download = filename;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 30000);
}

function stem() {
  const n = state.result?.wideName ?? "wide";
  return n.replace(/\.[^.]+$/, "").replace(/[^A-Za-z0-9._-]+/g, "_") || "wide";
}

async function wideRgba() {
  const w = state.images.wide;
  const bmp = await createImageBitmap(w.blob);
  const c = new OffscreenCanvas(bmp.width, bmp.height);
  const ctx = c.getContext("2d");
  ctx.drawImage(bmp, 0, 0);
  bmp.close();
  return ctx.getImageData(0, 0, c.width, c.height).data;
}

function wireDownloads() {
  $("dl-png").addEventListener("click", async () => {
    const r = state.result;
    save(await encodeKittiPng(r.disparity, r.width, r.height), `${stem()}_disparity.png`, "image/png");
  });
  $("dl-npy").addEventListener("click", () => save(state.result.npy, `${stem()}_disparity.npy`, "application/x-npy"));
  $("dl-pfm").addEventListener("click", () => {
    const r = state.result;
    save(encodePfm(r.disparity, r.width, r.height), `${stem()}_disparity.pfm`, "application/x-pfm");
  });
  $("dl-conf").addEventListener("click", () => save(state.result.confNpy, `${stem()}_confidence.npy`, "application/x-npy"));
  $("dl-depth").addEventListener("click", () => {
    const r = state.result, cam = camera();
    save(encodeNpy(disparityToDepthM(r.disparity, cam.f, cam.b), r.width, r.height), `${stem()}_depth.npy`,
      "application/x-npy");
  });
  $("dl-ply").addEventListener("click", async () => {
    const r = state.result, cam = camera();
    const depth = disparityToDepthM(r.disparity, cam.f, cam.b);
    save(encodePly(depth, await wideRgba(), r.width, r.height, cam.f), `${stem()}_depth.ply`, "application/x-ply");
  });
  $("dl-bokeh").addEventListener("click", () => save(state.bokeh.blob, `${stem()}_bokeh.png`, "image/png"));
}

// -- examples and service status -------------------------------------------------------------------------
async function loadExamples() {
  let data;
  try {
    data = await getJson("/static/examples/examples.json");
  } catch {
    $("examples-label").textContent = "Examples unavailable.";
    return;
  }
  state.examples = data.examples;
  const holder = $("example-buttons");
  for (const ex of data.examples) {
    const b = document.createElement("button");
    b.type = "button";
    b.className = "button example";
    b.dataset.example = ex.key;
    b.textContent = ex.title;
    b.title = ex.caption;
    b.setAttribute("aria-label", `Load and run the example: ${ex.title}. ${ex.caption}`);
    b.addEventListener("click", () => runExample(ex));
    holder.append(b);
  }
  refreshControls();
}

async function runExample(ex) {
  if (state.busy) return;
  clearErrors();
  setStatus(`Loading ${ex.title}…`);
  try {
    const [wide, tele] = await Promise.all([ex.wide, ex.tele].map(async (f) => {
      const resp = await apiFetch(`/static/examples/${f}`);
      return resp.blob();
    }));
    setFocus(null, false);
    await Promise.all([setImage("wide", wide, ex.wide), setImage("tele", tele, ex.tele)]);
  } catch (err) {
    setStatus("");
    showProblem(err, "run");
    return;
  }
  // The rig the pair was made with: zoom 2 with the tele's own pixel count (see app/demo_examples.py).
  $("zoom").value = ex.zoom;
  $("tele-rect").value = "";
  $("focal").value = ex.focal_px ?? "";
  $("baseline").value = ex.baseline_m ?? "";
  drawOverlays();
  await runDisparity();
}

async function pollReady() {
  const chip = $("service-status");
  try {
    const resp = await fetch("/readyz");
    const body = await resp.json();
    const n = body.workers?.length ?? 0;
    chip.textContent = body.ready ? `Ready · ${n} worker${n === 1 ? "" : "s"}` : "Starting: workers loading models…";
    chip.className = `chip ${body.ready ? "ok" : "warn"}`;
    setTimeout(pollReady, body.ready ? 15000 : 2000);
  } catch {
    chip.textContent = "Service unreachable";
    chip.className = "chip bad";
    setTimeout(pollReady, 5000);
  }
}

// -- wiring ------------------------------------------------------------------------------------------------
/** Hover read-out and click-to-focus on a stage; pixels are measured on ``picture`` (the img or canvas
 *  inside it, which shows the whole image), not on the stage's border box. */
function wireHover(el, picture, getSize, clickToFocus) {
  el.addEventListener("pointermove", (e) => {
    const size = getSize();
    if (size) updateReadout(pixelAt(e, picture, size[0], size[1]));
  });
  el.addEventListener("pointerleave", () => updateReadout(null));
  if (clickToFocus) {
    el.addEventListener("click", (e) => {
      const size = getSize();
      if (!size || state.busy) return;
      const px = pixelAt(e, picture, size[0], size[1]);
      if (px) setFocus(px);
    });
  }
}

function init() {
  wireDrop("wide");
  wireDrop("tele");
  wireDownloads();
  $("settings").addEventListener("submit", (e) => { e.preventDefault(); runDisparity(); });
  $("cancel").addEventListener("click", () => state.busy?.controller.abort());
  $("mode").addEventListener("change", () => { clearErrors("mode", "stereo"); updateModeInfo(); });
  $("stereo").addEventListener("change", () => clearErrors("stereo"));
  for (const id of ["zoom", "tele-rect"]) {
    $(id).addEventListener("input", () => { clearErrors(id === "zoom" ? "zoom" : "tele_rect", "tele"); drawOverlays(); });
  }
  $("rig").addEventListener("change", () => clearErrors("rig"));
  for (const id of ["focal", "baseline"]) {
    $(id).addEventListener("input", () => {
      clearErrors("camera");
      if (state.result) renderMap();
      refreshControls();
    });
    $(id).addEventListener("change", checkCamera);
  }
  document.querySelectorAll('input[name="view"]').forEach((el) => el.addEventListener("change", () => {
    state.view = el.value;
    if (state.result) renderMap();
  }));
  const wideSize = () => (state.images.wide?.width ? [state.images.wide.width, state.images.wide.height] : null);
  const resultSize = () => (state.result ? [state.result.width, state.result.height] : null);
  wireHover($("stage-wide"), $("img-wide"), wideSize, true);
  wireHover($("stage-map"), $("map"), resultSize, true);
  wireHover($("compare"), $("img-before"), resultSize, true);
  for (const id of ["focus-x", "focus-y"]) {
    $(id).addEventListener("keydown", (e) => { if (e.key === "Enter") { e.preventDefault(); renderFromFields(); } });
  }
  $("render").addEventListener("click", renderFromFields);
  const sliders = [["strength", (v) => Number(v).toFixed(2)], ["max-radius", (v) => `${v} px`]];
  for (const [id, show] of sliders) {
    const out = $(`${id}-out`);
    $(id).addEventListener("input", () => { out.textContent = show($(id).value); });
    // "change" fires on release (and per key press), so a drag renders once.
    $(id).addEventListener("change", () => { if (state.result && state.focus) renderBokeh(); });
  }
  $("split").addEventListener("input", applySplit);
  new ResizeObserver(() => renderColorbar()).observe($("colorbar-wrap"));
  refreshControls();
  loadModes();
  loadExamples();
  pollReady();
}

function renderFromFields() {
  const x = Number($("focus-x").value), y = Number($("focus-y").value);
  state.focus = $("focus-x").value !== "" && $("focus-y").value !== "" ? [x, y] : null;
  drawOverlays();
  renderBokeh();
}

init();
