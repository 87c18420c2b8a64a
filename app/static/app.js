// The demo page: pick a wide/tele pair, compute the full-FOV disparity (POST /v1/disparity, format=npy,
// with the confidence map alongside), colourise it here with an exact colour bar, then refocus with
// POST /v1/bokeh from that cached disparity. No build step, no third-party code.
//
// The page's parts are ES modules in js/, each one concern, importing one way (page, errors, controls and
// overlays at the bottom); this module wires their controls and starts the page.

import { applySplit, renderBokeh, setFocus } from "./js/bokeh.js";
import { checkCamera, refreshControls } from "./js/controls.js";
import { wireDownloads } from "./js/downloads.js";
import { clearErrors } from "./js/errors.js";
import { loadExamples } from "./js/examples.js";
import { wireDrop } from "./js/images.js";
import { drawOverlays, pixelAt } from "./js/overlays.js";
import { $, state } from "./js/page.js";
import { renderColorbar, renderMap, updateReadout } from "./js/result.js";
import { runDisparity } from "./js/run.js";
import { loadModes, pollReady, updateModeInfo } from "./js/service.js";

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
