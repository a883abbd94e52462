/**
 * The page shell: who is logged in, the navigation, and a hash router (`#/classes/3`) that
 * loads one view module per page. A view is `render(ctx)` and may return a cleanup function
 * (the run page closes its websocket when the user leaves it).
 */

import { ApiError, describeError, get, onSessionEnded, post, setCsrfToken } from "./api.js";
import { h, replace } from "./dom.js";
import { linksFor } from "./roles.js";
import { deskLinks } from "./views/desk-links.js";
// static, so that a run's data and live link are asked for before its view's modules
import { loadRunData } from "./console/run-data.js";

/** @typedef {{id: number, username: string, display_name: string, role: string, school_id: number, may_own_rovers: boolean}} User */

/**
 * @typedef {object} ViewContext
 * @property {HTMLElement} main where the view draws
 * @property {User} user the logged-in user
 * @property {string[]} params the route's captured parts
 * @property {URLSearchParams} query
 * @property {(hash: string) => void} navigate
 * @property {(text: string) => void} notify a polite notice at the top of the page
 * @property {(title: string) => void} setTitle the document's title
 * @property {any} [prefetched] what the route asked for while the view loaded
 */

const ROUTES = [
  { pattern: /^$/, load: () => import("./views/home.js") },
  { pattern: /^classes$/, load: () => import("./views/classes.js") },
  { pattern: /^classes\/(\d+)$/, load: () => import("./views/class-detail.js") },
  { pattern: /^students$/, load: () => import("./views/students.js") },
  { pattern: /^rovers$/, load: () => import("./views/rovers.js") },
  { pattern: /^missions$/, load: () => import("./views/missions.js") },
  { pattern: /^missions\/new$/, load: () => import("./views/mission-form.js") },
  { pattern: /^missions\/(\d+)\/edit$/, load: () => import("./views/mission-form.js") },
  { pattern: /^overview$/, load: () => import("./views/overview.js") },
  { pattern: /^admin$/, load: () => import("./views/admin.js") },
  { pattern: /^runs$/, load: () => import("./views/runs.js") },
  // the run's data and live link are asked for while its modules load
  {
    pattern: /^runs\/(\d+)$/,
    load: () => import("./views/run.js"),
    prefetch: (/** @type {string[]} */ params) => loadRunData(Number(params[0])),
  },
];

const main = /** @type {HTMLElement} */ (document.getElementById("main"));
const nav = /** @type {HTMLElement} */ (document.getElementById("nav"));
const who = /** @type {HTMLElement} */ (document.getElementById("who"));
const notice = /** @type {HTMLElement} */ (document.getElementById("notice"));

/** @type {User | null} */
let user = null;
/** @type {(() => void) | null} */
let cleanup = null;
let renderCount = 0;

/** @param {string} text */
function notify(text) {
  notice.textContent = text;
}

/** @param {string} hash */
function navigate(hash) {
  if (location.hash === hash) route();
  else location.hash = hash;
}

/** @param {string} title */
function setTitle(title) {
  document.title = title ? `${title} · Mars Yard` : "Mars Yard";
}

function parseHash() {
  const raw = location.hash.replace(/^#\/?/, "");
  const [path, search = ""] = raw.split("?");
  return { path: path.replace(/\/$/, ""), query: new URLSearchParams(search) };
}

function drawShell() {
  if (!user) {
    replace(nav);
    replace(who);
    return;
  }
  const current = parseHash().path.split("/")[0];
  replace(
    nav,
    h(
      "ul",
      null,
      [...linksFor(user), ...deskLinks(user)].map((link) =>
        h("li", null, h("a", { href: `#/${link.path}`, "aria-current": link.path === current ? "page" : null }, link.label)),
      ),
    ),
  );
  replace(
    who,
    h("span", { class: "user" }, `${user.display_name || user.username} (${user.role})`),
    h("button", { type: "button", class: "secondary", onclick: logout }, "Log out"),
  );
}

async function logout() {
  try {
    await post("/api/auth/logout");
  } catch (error) {
    // a session that is already gone is logged out all the same
    if (!(error instanceof ApiError && error.status === 401)) {
      notify(describeError(error, "log out"));
      return;
    }
  }
  setCsrfToken(null);
  user = null;
  notify("You have logged out.");
  navigate("#/login");
}

/** After a login: remember the user, go where they were going. @param {User} loggedIn @param {string} next */
function loggedIn(loggedIn, next) {
  user = loggedIn;
  notify("");
  navigate(next && next.startsWith("#/") && !next.startsWith("#/login") ? next : "#/");
}

/**
 * The login and home pages, and every module of the console (the static imports of
 * views/run.js, beyond the shell's own; tests/web/test_static.py keeps this list whole).
 * Asked for all at once, they load in one round instead of one round per level of imports.
 */
export const PRELOADED_MODULES = [
  "views/login.js", "views/home.js", "views/run.js", "format.js", "console/pictures.js", "console/run-status.js", "widgets/camera.js",
  "widgets/drive.js", "widgets/events.js", "widgets/link-state.js", "widgets/messages.js",
  "widgets/objectives.js", "widgets/plots.js", "widgets/script-editor.js", "widgets/topics.js",
  "widgets/yard-map.js", "views/runs.js", "widgets/gamepad.js", "windows.js", "widgets/geometry.js",
];

let consolePreloaded = false;
/**
 * Fetch and compile the console's modules (without running them) while the person logs in
 * or reads an earlier page: the run page they open next then waits only for its data and its
 * live link.
 */
function preloadConsole() {
  if (consolePreloaded) return;
  consolePreloaded = true;
  for (const path of PRELOADED_MODULES) {
    document.head.append(h("link", { rel: "modulepreload", href: `/js/${path}` }));
  }
}

async function route() {
  const count = ++renderCount;
  const firstLoad = count === 1;
  if (cleanup) {
    try {
      cleanup();
    } catch (error) {
      console.error(error);
    }
    cleanup = null;
  }
  const { path, query } = parseHash();
  if (path === "login" && user) {
    // already logged in: the login page has nothing to offer
    const next = query.get("next") || "#/";
    history.replaceState(null, "", next.startsWith("#/") && !next.startsWith("#/login") ? next : "#/");
    route();
    return;
  }
  if (path === "login" || !user) {
    const next = path === "login" ? query.get("next") || "#/" : location.hash || "#/";
    if (path !== "login") {
      history.replaceState(null, "", `#/login?next=${encodeURIComponent(next)}`);
    }
    drawShell();
    const view = await import("./views/login.js");
    if (count !== renderCount) return;
    setTitle("Log in");
    view.render({ main, onLoggedIn: (/** @type {User} */ u) => loggedIn(u, next), notify });
    return;
  }
  drawShell();
  const match = ROUTES.map((r) => ({ r, m: path.match(r.pattern) })).find((x) => x.m);
  if (!match || !match.m) {
    setTitle("Not found");
    replace(main, h("h1", null, "Page not found"), h("p", null, "There is no page at this address. ", h("a", { href: "#/" }, "Go home")));
    return;
  }
  // "Loading…" stays until the view draws: a view replaces `main` once it has what it shows
  // (its data may be slow under load), so the page is never blank while it waits
  const loading = h("p", { class: "loading", role: "status" }, "Loading…");
  replace(main, loading);
  main.setAttribute("aria-busy", "true");
  const params = match.m.slice(1);
  const prefetched = "prefetch" in match.r ? match.r.prefetch(params) : null;
  try {
    const view = await match.r.load();
    if (count !== renderCount) {
      prefetched?.abandon();
      return;
    }
    /** @type {ViewContext} */
    const ctx = { main, user, params, query, navigate, notify, setTitle, prefetched };
    const result = await view.render(ctx);
    if (count !== renderCount) {
      if (typeof result === "function") result();
      return;
    }
    loading.remove(); // (a view that drew nothing leaves no "Loading…" behind)
    cleanup = typeof result === "function" ? result : null;
    const heading = main.querySelector("h1");
    // after a navigation focus goes to the new page's heading; on a fresh load it stays at
    // the top, where the first Tab reaches the skip link
    if (heading && !firstLoad) {
      heading.setAttribute("tabindex", "-1");
      heading.focus({ preventScroll: true });
    }
  } catch (error) {
    if (count !== renderCount) return;
    console.error(error);
    replace(main, h("h1", null, "Something went wrong"), h("p", { role: "alert", class: "alert" }, failureOf(error)));
  } finally {
    if (count === renderCount) main.removeAttribute("aria-busy");
  }
}

/**
 * What failed, in words: the request (method and path) or the module that did not load.
 * @param {unknown} error
 */
function failureOf(error) {
  const said = describeError(error, "show this page");
  if (error instanceof ApiError) return `${said} (${error.method} ${error.path.split("?")[0]})`;
  return said; // a module that did not load is named in the browser's message
}

onSessionEnded(() => {
  if (!user) return;
  user = null;
  setCsrfToken(null);
  notify("Your session has ended; please log in again.");
  route();
});

/** The skip link moves focus to the content without touching the hash the router reads. */
function wireSkipLink() {
  const skip = document.querySelector(".skip-link");
  skip?.addEventListener("click", (event) => {
    event.preventDefault();
    main.focus();
    main.scrollIntoView();
  });
}

async function boot() {
  wireSkipLink();
  const me = get("/api/me"); // first: the page waits on it
  // every role opens runs, most often straight after logging in
  preloadConsole();
  try {
    user = await me;
  } catch (error) {
    user = null;
    if (!(error instanceof ApiError && error.status === 401)) {
      notify(describeError(error, "reach the server"));
    }
  }
  window.addEventListener("hashchange", route);
  await route();
}

boot();
