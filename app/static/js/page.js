// The page's shared parts: the element lookup, the page's state, and how numbers and query strings are
// written.

export const $ = (id) => document.getElementById(id);

export const state = {
  images: { wide: null, tele: null }, // {blob, name, url, width, height} (width null: not decodable)
  modes: [], defaultMode: null,
  examples: [],
  result: null, // {width, height, disparity, npy, range, confidence, confNpy, timings, ...}
  view: "disparity",
  focus: null, // [x, y] wide pixels
  bokeh: null, // {blob, url, focus}
  busy: null, // {controller, label, t0, timer}
  hover: null, // [x, y]
};

export function fmt(v, digits = 2) {
  return Number.isFinite(v) ? v.toFixed(digits) : "invalid";
}

export function query(params) {
  const q = new URLSearchParams();
  for (const [k, v] of Object.entries(params)) if (v !== null && v !== undefined && v !== "") q.set(k, String(v));
  return q.toString();
}
