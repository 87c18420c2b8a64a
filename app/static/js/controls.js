// The controls' state: the camera the form describes, what is enabled, and the busy state of a request.

import { clearErrors, showError } from "./errors.js";
import { $, state } from "./page.js";

export function begin(label) {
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

export function end(message) {
  if (!state.busy) return;
  clearInterval(state.busy.timer);
  state.busy = null;
  $("activity").hidden = true;
  document.body.classList.remove("is-busy");
  $("result-card").removeAttribute("aria-busy");
  setStatus(message ?? "");
  refreshControls();
}

export function onBusy(secondsLeft) {
  if (!state.busy) return;
  state.busy.note = secondsLeft > 0 ? `Service busy, retrying in ${secondsLeft} s…` : "";
  if (state.busy.note) setStatus(state.busy.note);
}

export function setStatus(text) {
  $("status").textContent = text;
  $("activity-text").textContent = text;
}

export function refreshControls() {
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

export function camera() {
  const f = Number($("focal").value), b = Number($("baseline").value);
  if ($("focal").value === "" || $("baseline").value === "") return null;
  return f > 0 && b > 0 && Number.isFinite(f * b) ? { f, b } : null;
}

export function checkCamera() {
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
