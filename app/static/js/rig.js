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
