// Running: POST /v1/disparity with the form's settings, its npz answer read into the result.

import { apiFetch, parseServerTiming } from "./api.js";
import { renderBokeh } from "./bokeh.js";
import { robustRange } from "./colormap.js";
import { begin, checkCamera, end, onBusy } from "./controls.js";
import { clearErrors, showError, showProblem } from "./errors.js";
import { parseNpz } from "./formats.js";
import { currentRect } from "./overlays.js";
import { $, query, state } from "./page.js";
import { clearResult, renderResult } from "./result.js";
import { parseTeleRig } from "./rig.js";

function rigParams() {
  return { mode: $("mode").value, stereo: $("stereo").value, zoom: $("zoom").value.trim(),
    tele_rect: $("tele-rect").value.trim(), rig: $("rig").value };
}

export async function runDisparity() {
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
