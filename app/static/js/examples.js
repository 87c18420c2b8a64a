// The bundled example pairs: listed from examples.json, loaded and run with the rig they were made with.

import { apiFetch, getJson } from "./api.js";
import { setFocus } from "./bokeh.js";
import { refreshControls, setStatus } from "./controls.js";
import { clearErrors, showProblem } from "./errors.js";
import { setImage } from "./images.js";
import { drawOverlays } from "./overlays.js";
import { $, state } from "./page.js";
import { runDisparity } from "./run.js";

export async function loadExamples() {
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
