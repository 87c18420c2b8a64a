// File formats, read and written in the browser. Each writer produces the same bytes layout as its
// counterpart in app/formats.py, so a file downloaded here reads back with the server's decoders:
// .npy (float32, little-endian, NaN = invalid; the .npz bundles of them the service sends are read too),
// KITTI 16-bit PNG (uint16 = round(d * 256), 0 = invalid),
// PFM (Pf, little-endian, rows bottom-to-top) and binary PLY (float x y z, uchar r g b).

const NPY_MAGIC = [0x93, 0x4e, 0x55, 0x4d, 0x50, 0x59]; // \x93NUMPY

/** Parses a 2-D numeric .npy: returns {shape: [H, W], data: Float32Array}. Throws with a reason. */
export function parseNpy(buffer) {
  const bytes = new Uint8Array(buffer);
  if (bytes.length < 10 || NPY_MAGIC.some((b, i) => bytes[i] !== b)) throw new Error("not a .npy file");
  const major = bytes[6];
  const view = new DataView(buffer);
  const headerLen = major === 1 ? view.getUint16(8, true) : view.getUint32(8, true);
  const start = major === 1 ? 10 : 12;
  const header = new TextDecoder("latin1").decode(bytes.subarray(start, start + headerLen));
  const descr = /'descr':\s*'([^']+)'/.exec(header)?.[1];
  const fortran = /'fortran_order':\s*True/.test(header);
  const shape = (/'shape':\s*\(([^)]*)\)/.exec(header)?.[1] ?? "")
    .split(",").map((s) => s.trim()).filter(Boolean).map(Number);
  if (!descr || shape.length !== 2 || fortran) {
    throw new Error(`expected a C-order (H, W) array, got descr=${descr} shape=(${shape}) fortran=${fortran}`);
  }
  const [h, w] = shape;
  const offset = start + headerLen;
  const n = h * w;
  const readers = {
    "<f4": (i) => view.getFloat32(offset + 4 * i, true),
    "<f8": (i) => view.getFloat64(offset + 8 * i, true),
    ">f4": (i) => view.getFloat32(offset + 4 * i, false),
    "<u2": (i) => view.getUint16(offset + 2 * i, true),
  };
  const read = readers[descr];
  if (!read) throw new Error(`unsupported .npy dtype ${descr}`);
  let data;
  if (descr === "<f4" && offset % 4 === 0) {
    data = new Float32Array(buffer.slice(offset, offset + 4 * n)); // little-endian hosts: a copy
  } else {
    data = new Float32Array(n);
    for (let i = 0; i < n; i++) data[i] = read(i);
  }
  if (data.length !== n) throw new Error(`the .npy is truncated: ${data.length} of ${n} values`);
  return { shape: [h, w], data };
}

/** Parses an .npz as app.formats.encode_npz writes it (stored members, plain zip headers): returns
 *  {name: {shape, data, bytes}} (bytes: the member's own .npy) with the ".npy" suffix dropped. Deflated or zip64 members are refused. */
export function parseNpz(buffer) {
  const view = new DataView(buffer);
  const out = {};
  let at = 0;
  while (at + 30 <= buffer.byteLength && view.getUint32(at, true) === 0x04034b50) {
    const flags = view.getUint16(at + 6, true);
    const method = view.getUint16(at + 8, true);
    const size = view.getUint32(at + 18, true);
    const nameLen = view.getUint16(at + 26, true);
    const extraLen = view.getUint16(at + 28, true);
    const name = new TextDecoder().decode(new Uint8Array(buffer, at + 30, nameLen));
    if (method !== 0 || flags & 0x08 || size === 0xffffffff) {
      throw new Error(`npz member ${name} is compressed or zip64; expected the service's stored members`);
    }
    const start = at + 30 + nameLen + extraLen;
    if (start + size > buffer.byteLength) throw new Error(`the .npz is truncated in member ${name}`);
    const bytes = buffer.slice(start, start + size);
    out[name.replace(/\.npy$/, "")] = { ...parseNpy(bytes), bytes };
    at = start + size;
  }
  if (!Object.keys(out).length) throw new Error("not an .npz file");
  return out;
}

/** A float32 (H, W) .npy, version 1.0, as numpy writes it (header padded to a multiple of 64). */
export function encodeNpy(data, width, height) {
  let header = `{'descr': '<f4', 'fortran_order': False, 'shape': (${height}, ${width}), }`;
  const pad = 64 - ((10 + header.length + 1) % 64);
  header += " ".repeat(pad % 64) + "\n";
  const out = new Uint8Array(10 + header.length + 4 * width * height);
  out.set(NPY_MAGIC, 0);
  out[6] = 1; out[7] = 0;
  new DataView(out.buffer).setUint16(8, header.length, true);
  for (let i = 0; i < header.length; i++) out[10 + i] = header.charCodeAt(i);
  out.set(new Uint8Array(Float32Array.from(data).buffer), 10 + header.length);
  return out;
}

/** Single-channel PFM: "Pf", width height, -1.0 (little-endian), rows stored bottom-to-top. */
export function encodePfm(data, width, height) {
  const header = new TextEncoder().encode(`Pf\n${width} ${height}\n-1.0\n`);
  const out = new Uint8Array(header.length + 4 * width * height);
  out.set(header, 0);
  const view = new DataView(out.buffer, header.length);
  for (let y = 0; y < height; y++) {
    const src = (height - 1 - y) * width;
    for (let x = 0; x < width; x++) view.setFloat32(4 * (y * width + x), data[src + x], true);
  }
  return out;
}

/** Round half to even, as numpy's np.round (and Python's round) do. */
export function roundHalfEven(v) {
  const r = Math.round(v);
  return Math.abs(v % 1) === 0.5 && r % 2 !== 0 ? r - 1 : r;
}

let crcTable = null;
function crc32(bytes) {
  if (!crcTable) {
    crcTable = new Uint32Array(256);
    for (let n = 0; n < 256; n++) {
      let c = n;
      for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
      crcTable[n] = c >>> 0;
    }
  }
  let c = 0xffffffff;
  for (let i = 0; i < bytes.length; i++) c = crcTable[(c ^ bytes[i]) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}

function pngChunk(type, data) {
  const out = new Uint8Array(12 + data.length);
  const view = new DataView(out.buffer);
  view.setUint32(0, data.length);
  for (let i = 0; i < 4; i++) out[4 + i] = type.charCodeAt(i);
  out.set(data, 8);
  view.setUint32(8 + data.length, crc32(out.subarray(4, 8 + data.length)));
  return out;
}

async function zlib(bytes) {
  // CompressionStream("deflate") is the zlib format (RFC 1950) that PNG's IDAT holds.
  const stream = new Blob([bytes]).stream().pipeThrough(new CompressionStream("deflate"));
  return new Uint8Array(await new Response(stream).arrayBuffer());
}

/** KITTI's 16-bit grayscale PNG of a disparity: uint16 = round(d * 256) clipped to [1, 65535] where
 *  d is finite and > 0, else 0 (as app.formats.encode_kitti_png). Returns a Promise of the bytes. */
export async function encodeKittiPng(disparity, width, height) {
  const stride = 1 + 2 * width;
  const raw = new Uint8Array(stride * height);
  const row = new Uint8Array(2 * width);
  for (let y = 0; y < height; y++) {
    for (let x = 0; x < width; x++) {
      const d = disparity[y * width + x];
      const q = Number.isFinite(d) && d > 0 ? Math.min(65535, Math.max(1, roundHalfEven(d * 256))) : 0;
      row[2 * x] = q >>> 8; row[2 * x + 1] = q & 0xff;
    }
    // Filter "Sub" (1): each byte minus the byte one sample (2 bytes) to its left; smooth maps pack well.
    const o = y * stride;
    raw[o] = 1;
    for (let i = 0; i < row.length; i++) raw[o + 1 + i] = (row[i] - (i >= 2 ? row[i - 2] : 0)) & 0xff;
  }
  const ihdr = new Uint8Array(13);
  const iv = new DataView(ihdr.buffer);
  iv.setUint32(0, width); iv.setUint32(4, height);
  ihdr[8] = 16; ihdr[9] = 0; // 16-bit, grayscale; compression, filter and interlace 0
  const parts = [Uint8Array.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]), pngChunk("IHDR", ihdr),
    pngChunk("IDAT", await zlib(raw)), pngChunk("IEND", new Uint8Array(0))];
  const out = new Uint8Array(parts.reduce((n, p) => n + p.length, 0));
  let at = 0;
  for (const p of parts) { out.set(p, at); at += p.length; }
  return out;
}

/** Depth in metres from disparity in wide pixels: f * B / d where d > 0, NaN elsewhere
 *  (app.geometry.disparity_to_depth_m). */
export function disparityToDepthM(disparity, focalPx, baselineM) {
  const out = new Float32Array(disparity.length);
  const fb = focalPx * baselineM;
  for (let i = 0; i < disparity.length; i++) {
    const d = disparity[i];
    out[i] = d > 0 ? fb / d : NaN;
  }
  return out;
}

/** Binary little-endian PLY of the valid depth pixels back-projected through the wide camera
 *  (pinhole, principal point at the image centre, x right, y down, z forward, metres), coloured by
 *  the wide image's RGBA pixels (app.formats.depth_to_points + encode_ply). */
export function encodePly(depthM, rgba, width, height, focalPx) {
  const cx = (width - 1) / 2, cy = (height - 1) / 2;
  let n = 0;
  for (let i = 0; i < depthM.length; i++) if (Number.isFinite(depthM[i]) && depthM[i] > 0) n++;
  const header = new TextEncoder().encode("ply\nformat binary_little_endian 1.0\n" +
    `element vertex ${n}\nproperty float x\nproperty float y\nproperty float z\n` +
    "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n");
  const out = new Uint8Array(header.length + 15 * n);
  out.set(header, 0);
  const view = new DataView(out.buffer, header.length);
  let o = 0;
  for (let y = 0; y < height; y++) {
    for (let x = 0; x < width; x++) {
      const i = y * width + x;
      const z = depthM[i];
      if (!(Number.isFinite(z) && z > 0)) continue;
      view.setFloat32(o, ((x - cx) * z) / focalPx, true);
      view.setFloat32(o + 4, ((y - cy) * z) / focalPx, true);
      view.setFloat32(o + 8, z, true);
      view.setUint8(o + 12, rgba[4 * i]);
      view.setUint8(o + 13, rgba[4 * i + 1]);
      view.setUint8(o + 14, rgba[4 * i + 2]);
      o += 15;
    }
  }
  return out;
}
