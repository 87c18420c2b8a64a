// The bokeh: rendered by POST /v1/bokeh from the cached disparity at the focus point, and compared with the
// wide image.

import { apiFetch, parseServerTiming } from "./api.js";
import { begin, end, onBusy } from "./controls.js";
import { clearErrors, showError, showProblem } from "./errors.js";
import { drawOverlays } from "./overlays.js";
import { $, fmt, query, state } from "./page.js";

export function clearBokeh() {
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

export function setFocus(px, render = true) {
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

export async function renderBokeh() {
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

export function applySplit() {
  const v = Number($("split").value);
  $("img-after").style.clipPath = `inset(0 0 0 ${v}%)`;
  $("divider").style.left = `${v}%`;
}
