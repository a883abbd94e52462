/**
 * The base's command pool as it changes: each command's kind, agent, priority and status
 * (pending, active, complete, cancelled) with its note; a change of status is announced.
 */

import { h, replace, table } from "../dom.js";

export function commandList() {
  const tableArea = h("div", { class: "teamsim-commands" }, h("p", { class: "empty" }, "No commands yet."));
  const changes = h("p", { class: "hint", role: "status", "aria-live": "polite" });
  const element = h("section", { class: "panel", "aria-labelledby": "teamsim-pool-title" },
    h("h2", { id: "teamsim-pool-title" }, "Commands in the base's pool"), changes, tableArea);
  /** @type {Map<string, string>} */
  const seen = new Map();
  let first = true;

  /** @param {any[]} pool the state's `base_pool` */
  function update(pool) {
    const said = [];
    for (const c of pool) {
      const before = seen.get(c.id);
      if (!first && before !== c.status) said.push(`${c.kind} for ${c.agent}: ${c.status}${c.note ? ` (${c.note})` : ""}`);
      seen.set(c.id, c.status);
    }
    first = false;
    if (said.length) changes.textContent = said.slice(-3).join(" · ");
    const newest = [...pool].sort((a, b) => b.created_s - a.created_s).slice(0, 15);
    replace(tableArea, table("Commands, newest first", ["Command", "Agent", "Priority", "Status"], newest.map((c) => [
      h("span", null, c.kind, c.kind === "goto" && c.params?.x !== undefined ? ` to ${Number(c.params.x).toFixed(1)}, ${Number(c.params.y).toFixed(1)} m` : "", h("span", { class: "hint block" }, c.id)),
      c.agent,
      String(c.priority),
      h("span", { class: `pool-${c.status}` }, c.status, c.note ? h("span", { class: "hint block" }, c.note) : null),
    ]), "No commands yet."));
  }

  return { element, update };
}
