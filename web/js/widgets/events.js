/**
 * The events log: `/marsyard/events` from the rover (script steps, pool changes, captures),
 * newest first. Events from the run's record and from the live link are told apart by their
 * line id, so one that is in both is listed once.
 */

import { h } from "../dom.js";
import { formatClock } from "../format.js";
import { timeMs } from "./link-state.js";

const MAX_EVENTS = 500;

/** One line of text for a marsyard_msgs/Event (kind, step, line, status, message). @param {any} event */
export function eventText(event) {
  if (!event || typeof event !== "object") return String(event);
  const parts = [String(event.kind ?? "event").replace(/_/g, " ")];
  if (typeof event.step === "number" && event.step >= 0) parts.push(`step ${event.step + 1}`);
  if (event.line) parts.push(`line ${event.line}`);
  if (event.status) parts.push(event.status);
  if (event.camera) parts.push(`camera ${event.camera}`);
  if (event.command_id) parts.push(`command ${event.command_id}`);
  if (event.message || event.text) parts.push(String(event.message || event.text));
  return parts.join(" · ");
}

export function eventsLog() {
  const list = h("ul", { class: "events" });
  const empty = h("p", { class: "empty" }, "No events yet.");
  const element = h("section", { class: "panel events-panel", "aria-labelledby": "events-title" },
    h("h2", { id: "events-title" }, "Events"),
    h("div", { role: "log", "aria-label": "Events", class: "log", tabindex: "0" }, empty, list));
  /** @type {Set<string>} */
  const seen = new Set();
  return {
    element,
    /**
     * @param {any} event
     * @param {{id?: string, source?: string, at?: any}} [how] id: its line id; at: when it arrived
     */
    add(event, how = {}) {
      if (how.id) {
        if (seen.has(how.id)) return;
        seen.add(how.id);
      }
      empty.hidden = true;
      const stampMs = timeMs(event?.stamp);
      const atMs = timeMs(how.at);
      const when = Number.isFinite(stampMs) ? new Date(stampMs) : Number.isFinite(atMs) ? new Date(atMs) : new Date();
      list.prepend(h("li", { class: /fail|refus|error|emergency/i.test(String(event?.kind ?? "")) ? "bad" : null },
        h("time", null, formatClock(when)), " ", how.source ? `${how.source}: ` : "", eventText(event)));
      while (list.children.length > MAX_EVENTS) list.lastElementChild?.remove();
    },
    /**
     * Many at once (a run's record), oldest first: only the newest that the log keeps are drawn.
     * @param {{event: any, id?: string, at?: any}[]} items
     */
    addMany(items) {
      const fresh = items.filter((item) => !item.id || !seen.has(item.id));
      for (const item of fresh) if (item.id) seen.add(item.id);
      for (const item of fresh.slice(-MAX_EVENTS)) this.add(item.event, { at: item.at });
    },
    clear() {
      seen.clear();
      list.replaceChildren();
      empty.hidden = false;
    },
    count: () => list.children.length,
  };
}
