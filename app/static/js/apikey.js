// The client API key, for a server started with TW_API_KEYS: the page asks for it when an API answer
// is 401, keeps it in sessionStorage (this tab only; gone when the tab closes) and sends it as X-API-Key
// on every request to /v1/. A server without keys never answers 401, so the field never shows.

const STORAGE_KEY = "tw-api-key";
const API_PREFIX = "/v1/";

let memoryKey = null; // the key when sessionStorage is unavailable (then it lasts as long as the page)
let waiting = null;   // the prompt on screen: every request refused meanwhile waits for the same key

function currentKey() {
  try {
    return sessionStorage.getItem(STORAGE_KEY) ?? memoryKey;
  } catch {
    return memoryKey;
  }
}

function keepKey(key) {
  memoryKey = key;
  try {
    if (key) sessionStorage.setItem(STORAGE_KEY, key);
    else sessionStorage.removeItem(STORAGE_KEY);
  } catch {
    // storage disabled: memoryKey holds it
  }
}

async function detailOf(resp) {
  try {
    const body = await resp.clone().json();
    if (body && typeof body.detail === "string") return body.detail;
  } catch {
    // not problem+json: the generic text below
  }
  return "this server needs an API key";
}

function onSubmit(event) {
  event.preventDefault();
  const key = document.getElementById("api-key").value.trim();
  if (!key) return;
  keepKey(key);
  event.target.hidden = true;
  const w = waiting;
  waiting = null;
  w?.resolve(true);
}

/** Shows the key form with the server's reason; resolves true once a key is entered, false when
 *  ``signal`` aborts first (the form stays, for the next request). */
function askForKey(reason, signal) {
  const form = document.getElementById("api-key-form");
  if (!form) return Promise.resolve(false);
  document.getElementById("api-key-reason").textContent = reason;
  if (!waiting) {
    if (!form.dataset.wired) {
      form.addEventListener("submit", onSubmit);
      form.dataset.wired = "1";
    }
    let resolve;
    waiting = { promise: new Promise((r) => { resolve = r; }), resolve };
    form.hidden = false;
    const input = document.getElementById("api-key");
    input.value = "";
    input.focus();
  }
  if (!signal) return waiting.promise;
  return Promise.race([waiting.promise, new Promise((resolve) => {
    if (signal.aborted) resolve(false);
    signal.addEventListener("abort", () => resolve(false), { once: true });
  })]);
}

/**
 * fetch() that sends the key to /v1/ routes and, on a 401 from one, forgets the key the server refused,
 * asks for one and sends the request again with it. Returns the last answer (a 401 when the wait for a
 * key was aborted).
 */
export async function fetchWithKey(url, init = {}) {
  const api = String(url).startsWith(API_PREFIX);
  for (;;) {
    const sent = api ? currentKey() : null;
    const headers = sent ? { ...init.headers, "X-API-Key": sent } : init.headers;
    const resp = await fetch(url, { ...init, headers });
    if (!api || resp.status !== 401) return resp;
    const now = currentKey();
    if (now && now !== sent) continue; // a key was entered meanwhile: try that one
    if (sent) keepKey(null);
    if (!(await askForKey(await detailOf(resp), init.signal))) return resp;
  }
}
