/**
 * The run's objectives as the server checks them (`GET /api/runs/{id}/objectives`): each one
 * pending, met (when, and the evidence) or failed (why); refreshed every few seconds and once
 * more when the run ends, when every objective is decided.
 */

import { describeError, get } from "../api.js";
import { h, replace } from "../dom.js";
import { formatClock } from "../format.js";

const REFRESH_MS = 4000;
const WORDS = { pending: "Pending", met: "Met", failed: "Failed" };

/** "reach", "max_scripts" -> "reach", "max scripts" @param {string} kind */
const kindWords = (kind) => kind.replace(/_/g, " ");

/** @param {{runId: number}} args */
export function objectivesPanel({ runId }) {
  const body = h("div");
  const note = h("p", { class: "hint", role: "status" });
  const element = h("section", { class: "panel objectives", "aria-labelledby": "objectives-title" },
    h("h2", { id: "objectives-title" }, "Objectives"), note, body);
  let failed = false;

  /** @param {any} answer */
  function draw(answer) {
    const items = answer?.objectives ?? [];
    if (!items.length) {
      replace(body, h("p", { class: "empty" }, "This mission has no objectives: drive as you like."));
      return;
    }
    replace(body,
      h("p", null, `${answer.met} of ${answer.total} met`),
      h("ol", { class: "objective-list" }, items.map((/** @type {any} */ o) => {
        const when = o.at ? ` at ${formatClock(o.at)}` : "";
        const why = o.status === "failed" && o.reason ? `: ${o.reason}` : "";
        const evidence = o.status === "met" && o.evidence?.length ? ` (evidence: ${o.evidence.join(", ")})` : "";
        return h("li", { class: `objective ${o.status}` },
          h("strong", null, `${WORDS[/** @type {"pending"|"met"|"failed"} */ (o.status)] ?? o.status}`),
          ` · ${o.title || kindWords(o.kind)}${when}${why}${evidence}`);
      })));
  }

  async function load() {
    try {
      draw(await get(`/api/runs/${runId}/objectives`));
      failed = false;
      replace(note);
    } catch (error) {
      if (!failed) replace(note, describeError(error, "load the objectives"));
      failed = true;
    }
  }

  const timer = window.setInterval(() => (failed ? null : load()), REFRESH_MS);
  load();
  return { element, load, destroy: () => window.clearInterval(timer) };
}
