// The wide and tele images: chosen, dropped or loaded from an example, and previewed.

import { clearErrors } from "./errors.js";
import { drawOverlays } from "./overlays.js";
import { $, state } from "./page.js";
import { clearResult } from "./result.js";

export async function setImage(which, blob, name) {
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

export function wireDrop(which) {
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
