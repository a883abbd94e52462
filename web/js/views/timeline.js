/** The timeline preview of a mission's windows: when the uplink and downlink are open. */

import { h, replace } from "../dom.js";
import { formatDuration } from "../format.js";
import { windowState } from "../windows.js";

/**
 * Open spans of a window over [0, horizon) seconds.
 * @param {import("../windows.js").Window} window
 * @param {number} horizon
 * @returns {number[][]}
 */
export function openSpans(window, horizon) {
  const spans = [];
  let t = 0;
  for (let guard = 0; guard < 2000 && t < horizon; guard += 1) {
    const { open, nextChange } = windowState(window, t);
    const end = nextChange === null ? horizon : Math.min(nextChange, horizon);
    if (open) spans.push([t, end]);
    if (nextChange === null || end <= t) break;
    t = end;
  }
  return spans;
}

/** How far ahead to draw: two periods, the last listed interval, or half an hour. @param {any[]} windows */
export function horizonFor(windows) {
  let horizon = 1800;
  for (const w of windows) {
    if (w && "period_s" in w) horizon = Math.max(horizon, (w.offset_s || 0) + 2 * w.period_s);
    if (w && "intervals" in w && w.intervals.length) horizon = Math.max(horizon, w.intervals[w.intervals.length - 1][1] * 1.1);
  }
  return Math.min(horizon, 7 * 86400);
}

/**
 * Draw the preview into `area`.
 * @param {HTMLElement} area
 * @param {{up: any, down: any}} windows
 */
export function drawTimeline(area, windows) {
  const horizon = horizonFor([windows.up, windows.down]);
  const track = (/** @type {string} */ name, /** @type {any} */ w) => {
    const spans = openSpans(w, horizon);
    const words = spans.length ? spans.slice(0, 6).map(([a, b]) => `${formatDuration(a)} to ${formatDuration(b)}`).join(", ") + (spans.length > 6 ? ", …" : "") : "never open";
    return [
      h("span", null, name),
      h("div", { class: "track", role: "img", "aria-label": `${name} open: ${words}` },
        spans.map(([a, b]) => h("span", { class: "span", "data-from": a, "data-to": b, style: null }))),
    ];
  };
  replace(area,
    h("div", { class: "timeline" },
      track("Uplink", windows.up),
      track("Downlink", windows.down),
      h("div", { class: "axis" }, h("span", null, "start"), h("span", null, formatDuration(horizon / 2)), h("span", null, formatDuration(horizon)))),
    h("p", { class: "hint legend" }, h("span", { class: "swatch open-span" }), " open ", h("span", { class: "swatch closed-span" }), " closed"));
  // the spans' places are set through the CSSOM (the CSP forbids style attributes)
  for (const span of area.querySelectorAll(".span")) {
    const el = /** @type {HTMLElement} */ (span);
    el.style.left = `${(100 * Number(el.dataset.from)) / horizon}%`;
    el.style.width = `${(100 * (Number(el.dataset.to) - Number(el.dataset.from))) / horizon}%`;
  }
}
