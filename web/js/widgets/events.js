/** The events log: `/marsyard/events` from the rover (script steps, pool changes), newest first. */

import { h } from "../dom.js";
import { formatClock } from "../format.js";

const MAX_EVENTS = 200;

/** One line of text for an event, whatever its fields. @param {any} event */
export function eventText(event) {
  if (!event || typeof event !== "object") return String(event);
  const kind = event.kind ?? event.type ?? event.event ?? "";
  const text = event.text ?? event.message ?? event.detail ?? event.description ?? "";
  const step = event.step !== undefined ? `step ${event.step}` : event.line !== undefined ? `line ${event.line}` : "";
  const parts = [kind, step, text].filter((p) => p !== "" && p !== null && p !== undefined).map(String);
  return parts.length ? parts.join(" · ") : JSON.stringify(event);
}

export function eventsLog() {
  const list = h("ol", { class: "events", reversed: true });
  const empty = h("p", { class: "empty" }, "No events yet.");
  const element = h("section", { class: "panel", "aria-labelledby": "events-title" },
    h("h2", { id: "events-title" }, "Events"),
    h("div", { role: "log", "aria-label": "Events", class: "log" }, empty, list));
  return {
    element,
    /** @param {any} event @param {string} [source] */
    add(event, source = "") {
      empty.hidden = true;
      const stamp = event?.stamp ?? event?.time ?? event?.at;
      const when = stamp && typeof stamp === "object" && "sec" in stamp ? new Date(stamp.sec * 1000) : stamp ? new Date(stamp) : new Date();
      list.prepend(h("li", { class: event?.level === "error" || /fail|refus/i.test(String(event?.kind ?? "")) ? "bad" : null },
        h("time", null, formatClock(when)), " ", source ? `${source}: ` : "", eventText(event)));
      while (list.children.length > MAX_EVENTS) list.lastElementChild?.remove();
    },
  };
}
