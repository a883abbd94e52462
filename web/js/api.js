/**
 * The REST API client: JSON in and out, the session cookie sent by the browser, the CSRF
 * token (returned by the login) sent as `X-CSRF-Token` on every state-changing request, and
 * errors turned into plain words.
 */

const CSRF_KEY = "marsyard.csrf";
const SAFE_METHODS = new Set(["GET", "HEAD", "OPTIONS"]);

/** An error answer from the API, or no answer at all (status 0). */
export class ApiError extends Error {
  /**
   * @param {number} status HTTP status, 0 when the server could not be reached
   * @param {any} detail the answer's `detail` (a string, a list of field errors, or an object)
   * @param {string} method
   * @param {string} path
   */
  constructor(status, detail, method, path) {
    super(typeof detail === "string" ? detail : `HTTP ${status}`);
    this.status = status;
    this.detail = detail;
    this.method = method;
    this.path = path;
  }

  /** True when the server has no such endpoint (yet): a route-level 404 or 405. */
  get missingEndpoint() {
    return (this.status === 404 && this.detail === "Not Found") || this.status === 405;
  }
}

/** @type {((error: ApiError) => void) | null} */
let sessionEndedHandler = null;

/** Called when a request finds the session gone (401, or a CSRF token that is no longer valid). */
export function onSessionEnded(/** @type {(error: ApiError) => void} */ handler) {
  sessionEndedHandler = handler;
}

export function setCsrfToken(/** @type {string | null} */ token) {
  if (token) localStorage.setItem(CSRF_KEY, token);
  else localStorage.removeItem(CSRF_KEY);
}

/**
 * Call the API.
 * @param {string} method
 * @param {string} path e.g. "/api/classes"
 * @param {any} [body] sent as JSON when given
 * @returns {Promise<any>} the parsed JSON answer (null for 204)
 */
export async function api(method, path, body) {
  /** @type {Record<string, string>} */
  const headers = { Accept: "application/json" };
  if (body !== undefined) headers["Content-Type"] = "application/json";
  if (!SAFE_METHODS.has(method)) {
    const token = localStorage.getItem(CSRF_KEY);
    if (token) headers["X-CSRF-Token"] = token;
  }
  let response;
  try {
    response = await fetch(path, {
      method,
      headers,
      credentials: "same-origin",
      body: body === undefined ? undefined : JSON.stringify(body),
    });
  } catch {
    throw new ApiError(0, null, method, path);
  }
  if (response.status === 204) return null;
  const text = await response.text();
  let data = null;
  try {
    data = text ? JSON.parse(text) : null;
  } catch {
    data = text;
  }
  if (!response.ok) {
    const detail = data && typeof data === "object" && "detail" in data ? data.detail : data;
    const error = new ApiError(response.status, detail, method, path);
    const csrfGone = response.status === 403 && /CSRF/i.test(String(detail));
    if ((response.status === 401 || csrfGone) && !path.startsWith("/api/auth/") && sessionEndedHandler) {
      sessionEndedHandler(error);
    }
    throw error;
  }
  return data;
}

export const get = (/** @type {string} */ path) => api("GET", path);
export const post = (/** @type {string} */ path, /** @type {any} */ body) => api("POST", path, body ?? {});
export const patch = (/** @type {string} */ path, /** @type {any} */ body) => api("PATCH", path, body);
export const del = (/** @type {string} */ path) => api("DELETE", path);

/**
 * Every item of a paginated list (`{"items", "total", "offset", "limit"}`), page by page.
 * @param {string} path
 * @param {number} [max] stop after this many
 * @returns {Promise<any[]>}
 */
export async function getAll(path, max = 2000) {
  const items = [];
  const sep = path.includes("?") ? "&" : "?";
  for (let offset = 0; offset < max; ) {
    const page = await get(`${path}${sep}offset=${offset}&limit=500`);
    if (Array.isArray(page)) return page; // a plain list
    items.push(...page.items);
    offset += page.items.length;
    if (!page.items.length || offset >= page.total) break;
  }
  return items;
}

/** Field names people see instead of the API's. */
const FIELD_NAMES = {
  username: "Username",
  password: "Password",
  display_name: "Display name",
  role: "Role",
  name: "Name",
  title: "Title",
  description: "Description",
  yard_id: "Yard",
  rover_id: "Rover",
  kind: "Kind",
  uplink_delay_s: "Uplink delay",
  downlink_delay_s: "Downlink delay",
  windows: "Windows",
  up: "uplink",
  down: "downlink",
  class_ids: "Classes",
  user_id: "Member",
  text: "Script",
};

/** "Uplink delay", "Windows › uplink › period_s", from a pydantic `loc`. @param {any[]} loc */
export function fieldName(loc) {
  const parts = loc.filter((part, i) => !(i === 0 && ["body", "query", "path"].includes(part)));
  return parts
    .filter((part, i) => typeof part !== "number" && part !== parts[i - 1]) // a union's tag repeats the field
    .map((part) => /** @type {Record<string, string>} */ (FIELD_NAMES)[part] || String(part))
    .join(" › ");
}

/**
 * An error in plain words for the person at the page.
 * @param {unknown} error
 * @param {string} [doing] what was being attempted, e.g. "load the classes"
 */
export function describeError(error, doing) {
  const prefix = doing ? `Could not ${doing}: ` : "";
  if (!(error instanceof ApiError)) {
    return `${prefix}${error instanceof Error ? error.message : String(error)}`;
  }
  const { status, detail } = error;
  if (status === 0) return `${prefix}the server could not be reached. Check the connection and try again.`;
  if (error.missingEndpoint) {
    return `${prefix}this server does not offer it yet (${error.method} ${error.path.split("?")[0]} is not available).`;
  }
  if (status >= 500) return `${prefix}the server failed (HTTP ${status}). Try again; if it keeps failing, tell an administrator.`;
  if (status === 422 && Array.isArray(detail)) {
    const lines = detail.map((item) => {
      if (item && typeof item === "object" && "line" in item) return `line ${item.line}, column ${item.column}: ${item.message}`;
      const name = item && Array.isArray(item.loc) ? fieldName(item.loc) : "";
      const msg = String(item?.msg ?? item).replace(/^Value error, /, "");
      return name ? `${name}: ${msg}` : msg;
    });
    return `${prefix}${lines.join("; ")}.`.replace(/\.\.$/, ".");
  }
  if (detail && typeof detail === "object" && Array.isArray(detail.issues)) {
    return `${prefix}${detail.issues.map((i) => `line ${i.line}, column ${i.column}: ${i.message}`).join("; ")}`;
  }
  if (typeof detail === "string" && detail) {
    if (status === 401) return `${prefix}${detail}.`.replace(/\.\.$/, ".");
    return `${prefix}${detail}`;
  }
  if (status === 401) return `${prefix}you are not logged in.`;
  if (status === 403) return `${prefix}you are not allowed to do that.`;
  if (status === 404) return `${prefix}it was not found (it may have been deleted).`;
  return `${prefix}the server answered HTTP ${status}.`;
}
