// Downloads of the result: KITTI PNG, npy, PFM, confidence, depth, PLY point cloud and the bokeh.

import { camera } from "./controls.js";
import { disparityToDepthM, encodeKittiPng, encodeNpy, encodePfm, encodePly } from "./formats.js";
import { $, state } from "./page.js";

function save(bytes, filename, type) {
  const blob = bytes instanceof Blob ? bytes : new Blob([bytes], { type });
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob);
  a.download = filename;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 30000);
}

function stem() {
  const n = state.result?.wideName ?? "wide";
  return n.replace(/\.[^.]+$/, "").replace(/[^A-Za-z0-9._-]+/g, "_") || "wide";
}

async function wideRgba() {
  const w = state.images.wide;
  const bmp = await createImageBitmap(w.blob);
  const c = new OffscreenCanvas(bmp.width, bmp.height);
  const ctx = c.getContext("2d");
  ctx.drawImage(bmp, 0, 0);
  bmp.close();
  return ctx.getImageData(0, 0, c.width, c.height).data;
}

export function wireDownloads() {
  $("dl-png").addEventListener("click", async () => {
    const r = state.result;
    save(await encodeKittiPng(r.disparity, r.width, r.height), `${stem()}_disparity.png`, "image/png");
  });
  $("dl-npy").addEventListener("click", () => save(state.result.npy, `${stem()}_disparity.npy`, "application/x-npy"));
  $("dl-pfm").addEventListener("click", () => {
    const r = state.result;
    save(encodePfm(r.disparity, r.width, r.height), `${stem()}_disparity.pfm`, "application/x-pfm");
  });
  $("dl-conf").addEventListener("click", () => save(state.result.confNpy, `${stem()}_confidence.npy`, "application/x-npy"));
  $("dl-depth").addEventListener("click", () => {
    const r = state.result, cam = camera();
    save(encodeNpy(disparityToDepthM(r.disparity, cam.f, cam.b), r.width, r.height), `${stem()}_depth.npy`,
      "application/x-npy");
  });
  $("dl-ply").addEventListener("click", async () => {
    const r = state.result, cam = camera();
    const depth = disparityToDepthM(r.disparity, cam.f, cam.b);
    save(encodePly(depth, await wideRgba(), r.width, r.height, cam.f), `${stem()}_depth.ply`, "application/x-ply");
  });
  $("dl-bokeh").addEventListener("click", () => save(state.bokeh.blob, `${stem()}_bokeh.png`, "image/png"));
}
