// What the service offers: its fusion modes and stereo sources (and why one is unavailable), and whether it
// is ready.

import { getJson } from "./api.js";
import { clearErrors, showProblem } from "./errors.js";
import { $, state } from "./page.js";

export async function loadModes() {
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

export function updateModeInfo() {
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

export async function pollReady() {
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
