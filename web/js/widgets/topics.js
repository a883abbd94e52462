/**
 * The topic list (as rosbridge's rosapi lists them, with the rate each arrives at here) and a
 * raw message inspector: the latest message of the chosen topic, long fields cut short.
 */

import { h, replace } from "../dom.js";
import { formatClock } from "../format.js";

const REFRESH_MS = 1000;
const MAX_TEXT = 120;

/** A message as indented JSON, with long strings and arrays cut (pictures are base64). @param {any} msg */
export function inspectText(msg) {
  return JSON.stringify(msg, (_key, value) => {
    if (typeof value === "string" && value.length > MAX_TEXT) return `${value.slice(0, MAX_TEXT)}… (${value.length} characters)`;
    if (Array.isArray(value) && value.length > 48) return [...value.slice(0, 48), `… (${value.length} items)`];
    return value;
  }, 2);
}

/**
 * @param {{stats: () => import("../rosbridge.js").TopicStats | null, listTopics: () => Promise<{topics: string[], types: string[]}>, watch: (topic: string, type: string) => () => void}} args
 */
export function topicsPanel({ stats, listTopics, watch }) {
  const body = h("tbody");
  const choice = /** @type {HTMLSelectElement} */ (h("select", { id: "inspect-topic" }, h("option", { value: "" }, "(choose a topic)")));
  const raw = h("pre", { class: "inspector", tabindex: "0", "aria-label": "Latest message" }, "Choose a topic to see its latest message.");
  const element = h("section", { class: "panel topics-panel", "aria-labelledby": "topics-title" },
    h("h2", { id: "topics-title" }, "Topics"),
    h("div", { class: "scroll", tabindex: "0", role: "region", "aria-label": "Topic list" }, h("table", null,
      h("caption", null, "Topics of this run and their rates here"),
      h("thead", null, h("tr", null, ["Topic", "Type", "Rate", "Received"].map((t) => h("th", { scope: "col" }, t)))),
      body)),
    h("div", { class: "field" }, h("label", { for: "inspect-topic" }, "Inspect topic"), choice),
    raw);
  /** @type {Map<string, string>} topic -> type */
  const known = new Map();
  /** @type {() => void} */
  let unwatch = () => {};

  /** @param {string} topic @param {string} type */
  function know(topic, type) {
    if (known.has(topic)) return;
    known.set(topic, type);
    choice.append(h("option", { value: topic }, topic));
  }

  function draw() {
    const now = stats();
    for (const topic of now?.topics.keys() ?? []) know(topic, known.get(topic) ?? "");
    replace(body, [...known].sort(([a], [b]) => a.localeCompare(b)).map(([topic, type]) => {
      const entry = now?.topics.get(topic);
      const rate = now ? now.rate(topic) : 0;
      return h("tr", null, h("td", null, h("code", null, topic)), h("td", null, type || "–"),
        h("td", null, entry ? `${rate.toFixed(1)}/s` : "–"), h("td", null, entry ? String(entry.count) : "0"));
    }));
    const topic = choice.value;
    const entry = topic ? now?.topics.get(topic) : null;
    if (topic) raw.textContent = entry ? `${topic} at ${formatClock(new Date(entry.lastAt))}\n${inspectText(entry.last)}` : `Nothing on ${topic} yet.`;
  }

  choice.addEventListener("change", () => {
    unwatch();
    const topic = choice.value;
    // subscribing makes sure the topic comes here even if no panel shows it
    unwatch = topic ? watch(topic, known.get(topic) ?? "") : () => {};
    draw();
  });

  return {
    element,
    /** Ask the link for its topic list (when it is open); the names it gave. @returns {Promise<string[]>} */
    async refreshList() {
      try {
        const answer = await listTopics();
        // a pattern (the cameras' topics) is not a topic one can pick
        answer.topics.forEach((topic, i) => /^[\w/-]+$/.test(topic) && know(topic, answer.types[i] ?? ""));
        draw();
        return answer.topics;
      } catch {
        return []; // the list is a nicety: the topics that arrive are listed anyway
      }
    },
    know,
    timer: window.setInterval(draw, REFRESH_MS),
    destroy() {
      window.clearInterval(this.timer);
      unwatch();
    },
  };
}
