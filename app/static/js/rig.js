// Where the tele FOV lies in the wide image, computed as the server does (app/geometry/rig.py), so the
// rectangle drawn on the wide image is the one the server will use.

import { roundHalfEven } from "./formats.js";

/** "x0,y0,x1,y1" -> [x0, y0, x1, y1] integers, null for an empty field, or undefined when malformed
 *  (the server then refuses it with a detail; the page shows that). */
export function parseTeleRect(text) {
  const t = (text ?? "").trim();
  if (t === "") return null;
  const parts = t.split(",").map((p) => p.trim());
  if (parts.length !== 4 || !parts.every((p) => /^-?\d+$/.test(p))) return undefined;
  return parts.map(Number);
}

/** The centred W/zoom x H/zoom rectangle (TeleWideRig.centred), or null when the zoom cannot work. */
export function centredRect(width, height, zoom) {
  if (!(Number.isFinite(zoom) && zoom > 1)) return null;
  const rw = Math.max(1, roundHalfEven(width / zoom));
  const rh = Math.max(1, roundHalfEven(height / zoom));
  const x0 = Math.floor((width - rw) / 2), y0 = Math.floor((height - rh) / 2);
  return [x0, y0, x0 + rw, y0 + rh];
}

/** The tele rectangle a request with this zoom and tele_rect text gets: the explicit rectangle wins. */
export function teleRect(width, height, zoom, rectText) {
  const rect = parseTeleRect(rectText);
  if (rect === undefined) return null;
  return rect ?? centredRect(width, height, zoom);
}

/** The X-Tele-Rig header (compact JSON, the API's TeleRig schema) -> an object with at least `source`,
 *  `rect` and `corners_px`, or null when it is absent or malformed (the page then draws no estimate). */
export function parseTeleRig(header) {
  if (!header) return null;
  let rig;
  try {
    rig = JSON.parse(header);
  } catch {
    return null;
  }
  const isQuad = Array.isArray(rig?.corners_px) && rig.corners_px.length === 4
    && rig.corners_px.every((p) => Array.isArray(p) && p.length === 2 && p.every(Number.isFinite));
  const isRect = Array.isArray(rig?.rect) && rig.rect.length === 4 && rig.rect.every(Number.isInteger);
  return typeof rig?.source === "string" && isQuad && isRect ? rig : null;
}

/** One line about a rig for the run details, e.g. "auto: zoom 2.031, roll 0.62°, 412 inliers, residual 0.14 px". */
export function describeTeleRig(rig) {
  if (!rig) return "?";
  const zoom = `zoom ${Number(rig.zoom).toFixed(3)}`;
  if (rig.source !== "auto") return `${rig.source}: ${rig.rect.join(",")} (${zoom})`;
  const x = rig.x_source === "nominal" ? "" : `, x from ${rig.x_source}`;
  const model = rig.model === "similarity" ? "" : `, ${rig.model}`;
  return `auto: ${rig.rect.join(",")} (${zoom}, roll ${Number(rig.rotation_deg).toFixed(2)}°, `
    + `${rig.inliers} inliers, residual ${Number(rig.residual_px).toFixed(2)} px${model}${x})`;
}
