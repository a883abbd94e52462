/** The events log: `/marsyard/events` from the rover (script steps, pool changes), newest first. */

import { h } from "../dom.js";
import { formatClock } from "../format.js";
import { timeMs } from "./link-state.js";

const MAX_EVENTS = 200;

/** One line of text for a marsyard_msgs/Event (kind, step, line, status, message). @param {any} event */
export function eventText(event) {
  if (!event || typeof event !== "object") return String(event);
  const parts = [String(event.kind ?? "event").replace(/_/g, " ")];
  if (typeof event.step === "number" && event.step >= 0) parts.push(`step ${event.step + 1}`);
  if (event.line) parts.push(`line ${event.line}`);
  if (event.status) parts.push(event.status);
  if (event.command_id) parts.push(`command ${event.command_id}`);
  if (event.message || event.text) parts.push(String(event.message || event.text));
  return parts.join(" · ");
}

export function eventsLog() {
  const list = h("ul", { class: "events" });
  const empty = h("p", { class: "empty" }, "No events yet.");
  const element = h("section", { class: "panel", "aria-labelledby": "events-title" },
    h("h2", { id: "events-title" }, "Events"),
    h("div", { role: "log", "aria-label": "Events", class: "log" }, empty, list));
  return {
    element,
    /** @param {any} event @param {string} [source] */
    add(event, source = "") {
      empty.hidden = true;
      const stampMs = timeMs(event?.stamp);
      const when = Number.isFinite(stampMs) ? new Date(stampMs) : new Date();
      list.prepend(h("li", { class: /fail|refus|error|emergency/i.test(String(event?.kind ?? "")) ? "bad" : null },
        h("time", null, formatClock(when)), " ", source ? `${source}: ` : "", eventText(event)));
      while (list.children.length > MAX_EVENTS) list.lastElementChild?.remove();
    },
  };
}
