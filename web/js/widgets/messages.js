/**
 * The run's messages through the delay lines, with their sent, departed, due and delivered
 * times (`GET /api/runs/{id}/messages`); refreshed every few seconds and after each send.
 */

import { describeError, get } from "../api.js";
import { h, replace } from "../dom.js";
import { countdown, formatClock } from "../format.js";

const REFRESH_MS = 5000;
const PAGE = 200;

/** @param {any} m @param {string[]} names */
const pick = (m, names) => names.map((n) => m?.[n]).find((v) => v !== undefined && v !== null);

/** "delivered, late", "queued", "delivered, emergency stop (no delay)". @param {any} m */
function statusOf(m) {
  const words = [String(pick(m, ["status"]) ?? (m.delivered_at ? "delivered" : "queued")).replace(/_/g, " ")];
  if (m.late && !words.includes("late")) words.push("late");
  if (m.expired && !words.includes("expired")) words.push("expired");
  if (m.bypass) words.push("emergency stop (no delay)");
  if (m.note) words.push(String(m.note));
  return words.join(", ");
}

/** @param {{runId: number, live?: boolean}} args live: refresh while the run goes on */
export function messagesPanel({ runId, live = true }) {
  const body = h("div");
  const note = h("p", { class: "hint", role: "status" });
  const refresh = h("button", { type: "button", class: "secondary" }, "Refresh messages");
  const element = h("section", { class: "panel messages", "aria-labelledby": "messages-title" },
    h("div", { class: "row center spread" }, h("h2", { id: "messages-title" }, "Messages"), refresh), note, body);
  let failed = false;
  /** @type {any[]} */
  let items = [];

  function draw() {
    if (!items.length) {
      replace(body, h("p", { class: "empty" }, "No messages yet: what you send and what the rover sends back is listed here."));
      return;
    }
    const now = Date.now();
    const when = (/** @type {any} */ value, /** @type {boolean} */ future) => {
      if (!value) return "–";
      const ms = new Date(value).getTime();
      return future && ms > now ? `${formatClock(value)} (${countdown(ms, now)})` : formatClock(value);
    };
    replace(body, h("div", { class: "scroll", tabindex: "0", role: "region", "aria-label": "Messages through the delay lines" }, h("table", null,
      h("caption", null, "Messages through the delay lines"),
      h("thead", null, h("tr", null, ["Message", "Direction", "What", "Status", "Sent", "Departed", "Due", "Delivered"].map((t) => h("th", { scope: "col" }, t)))),
      h("tbody", null, items.map((m) => {
        const delivered = pick(m, ["delivered_at"]);
        return h("tr", null,
          h("td", null, String(pick(m, ["message_id", "id"]) ?? "")),
          h("td", null, String(pick(m, ["direction", "line"]) ?? "")),
          h("td", null, String(pick(m, ["topic", "op"]) ?? "")),
          h("td", null, statusOf(m)),
          h("td", null, when(pick(m, ["sent_at", "created_at"]), false)),
          h("td", null, when(pick(m, ["departed_at", "departs_at"]), !delivered)),
          h("td", null, when(pick(m, ["due_at"]), !delivered)),
          h("td", null, when(delivered, false)));
      })))));
  }

  async function load() {
    try {
      // the list is in sending order: show the newest page
      let answer = await get(`/api/runs/${runId}/messages?limit=${PAGE}`);
      if (!Array.isArray(answer) && answer.total > PAGE) {
        answer = await get(`/api/runs/${runId}/messages?limit=${PAGE}&offset=${answer.total - PAGE}`);
      }
      items = Array.isArray(answer) ? answer : answer.items ?? [];
      items.sort((a, b) => String(pick(b, ["sent_at", "created_at"]) ?? "").localeCompare(String(pick(a, ["sent_at", "created_at"]) ?? "")));
      failed = false;
      replace(note);
      draw();
    } catch (error) {
      if (!failed) replace(note, describeError(error, "load the messages"));
      failed = true;
    }
  }

  refresh.addEventListener("click", load);
  const timer = live ? window.setInterval(() => (failed ? null : load()), REFRESH_MS) : 0;
  // redrawn each second only while something counts down to its departure or due time
  const tick = window.setInterval(() => items.some((m) => !pick(m, ["delivered_at"]) && m.status === "queued") && draw(), 1000);
  load();
  return { element, load, destroy: () => (window.clearInterval(timer), window.clearInterval(tick)) };
}
