// The HTTP side of the page: requests with abort, one retry after a 503's Retry-After, and errors as
// problem+json objects that the page can place next to the control that caused them.

import { fetchWithKey } from "./apikey.js";

/** An error answer of the API (RFC 9457 problem details), or a transport failure shaped like one. */
export class ProblemError extends Error {
  constructor(problem) {
    super(problem.detail || problem.title || `HTTP ${problem.status}`);
    this.problem = problem;
  }
}

async function toProblem(resp) {
  let body = null;
  try {
    body = await resp.json();
  } catch {
    // Not JSON (a proxy's HTML page, say): fall back to the status line.
  }
  if (!body || typeof body !== "object") body = {};
  return new ProblemError({
    type: body.type ?? "about:blank",
    title: body.title ?? resp.statusText,
    status: body.status ?? resp.status,
    detail: body.detail ?? `the server answered ${resp.status} ${resp.statusText}`,
    errors: body.errors ?? null,
    request_id: body.request_id ?? resp.headers.get("X-Request-ID"),
  });
}

/** Seconds from a Retry-After header (delta-seconds or an HTTP date), at least 1, at most 60. */
export function retryAfterSeconds(header) {
  if (!header) return 1;
  let s = Number(header);
  if (!Number.isFinite(s)) s = (Date.parse(header) - Date.now()) / 1000;
  return Math.min(60, Math.max(1, Math.ceil(Number.isFinite(s) ? s : 1)));
}

function sleep(ms, signal) {
  return new Promise((resolve, reject) => {
    if (signal?.aborted) return reject(signal.reason ?? new DOMException("Aborted", "AbortError"));
    const t = setTimeout(() => { signal?.removeEventListener("abort", onAbort); resolve(); }, ms);
    function onAbort() { clearTimeout(t); reject(signal.reason ?? new DOMException("Aborted", "AbortError")); }
    signal?.addEventListener("abort", onAbort, { once: true });
  });
}

/**
 * fetch() that throws a ProblemError for any non-2xx answer. A 503 is retried once, after its
 * Retry-After; onBusy(secondsLeft) is called every second of that wait so the page can say so.
 */
export async function apiFetch(url, { method = "GET", body, headers, signal, onBusy } = {}) {
  for (let attempt = 0; ; attempt++) {
    let resp;
    try {
      resp = await fetchWithKey(url, { method, body, headers, signal }); // asks for an API key on a 401
    } catch (err) {
      if (err.name === "AbortError") throw err;
      throw new ProblemError({ type: "network", title: "Network error", status: 0,
        detail: `the server could not be reached (${err.message})` });
    }
    if (resp.ok) return resp;
    if (resp.status === 503 && attempt === 0) {
      const seconds = retryAfterSeconds(resp.headers.get("Retry-After"));
      resp.body?.cancel().catch(() => {});
      for (let left = seconds; left > 0; left--) {
        onBusy?.(left);
        await sleep(1000, signal);
      }
      onBusy?.(0);
      continue;
    }
    throw await toProblem(resp);
  }
}

/** Server-Timing "name;dur=12.3, other;dur=4" -> [{name, ms}], in the order sent. */
export function parseServerTiming(header) {
  if (!header) return [];
  return header.split(",").map((part) => {
    const [name, ...params] = part.trim().split(";");
    const dur = params.map((p) => p.trim()).find((p) => p.startsWith("dur="));
    return { name: name.trim(), ms: dur ? Number(dur.slice(4)) : NaN };
  }).filter((t) => t.name);
}

export async function getJson(url, signal) {
  const resp = await apiFetch(url, { signal });
  return resp.json();
}
