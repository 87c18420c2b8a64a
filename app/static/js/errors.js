// Errors next to their controls: each problem+json answer is shown at the control it is about.

import { ProblemError } from "./api.js";
import { $ } from "./page.js";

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

export function showError(slot, message, problem = null) {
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

export function clearErrors(...slots) {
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

export function showProblem(err, fallback) {
  if (err instanceof ProblemError) {
    const slot = slotFor(err.problem, fallback);
    showError(slot, err.problem.detail, err.problem);
    return slot;
  }
  showError(fallback, `Unexpected error: ${err.message ?? err}`);
  console.error(err);
  return fallback;
}
