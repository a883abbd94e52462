/**
 * The base's command pool as it changes, with the life of each command sent from this page:
 * sent, queued on the uplink (until its due time), accepted into the pool (or refused, with
 * the reason), then the status the base hears from the agent (pending, active, preempted,
 * complete, cancelled with its note). The state's `base_pool` marks a user's command with the
 * uplink `message_id` it came in, so a reload rebuilds each command's status from the state.
 * A change of status is announced.
 */

import { h, replace, table } from "../dom.js";
import { formatClock } from "../format.js";

const MAX_ROWS = 15;
const MAX_TRACKED = 50;

/**
 * A command sent from this page: its steps before the pool (sent, queued, accepted or
 * refused), then, per pool command it became (a recall of every agent becomes one per agent),
 * the statuses the base heard.
 * @typedef {{op: string, kind: string, agent: string, what: string, messageId: string, steps: string[], note: string, sentMs: number, inPool: Map<string, string[]>}} Tracked
 */

/** "goto to 4.0, 3.5 m" for a command's kind and parameters. @param {string} kind @param {any} params */
function describe(kind, params) {
  if (kind === "goto" && params?.home) return "go home";
  if (kind === "goto" && params?.x !== undefined) return `goto to ${Number(params.x).toFixed(1)}, ${Number(params.y).toFixed(1)} m`;
  if (kind === "mule" && params?.target) return `mule to ${params.target}`;
  return kind;
}

export function commandList() {
  const tableArea = h("div", { class: "teamsim-commands" }, h("p", { class: "empty" }, "No commands yet."));
  const changes = h("p", { class: "hint teamsim-changes", role: "status", "aria-live": "polite" });
  const element = h("section", { class: "panel", "aria-labelledby": "teamsim-pool-title" },
    h("h2", { id: "teamsim-pool-title" }, "Commands in the base's pool"), changes, tableArea);
  /** @type {Map<string, string>} pool id -> status last seen */
  const seen = new Map();
  /** @type {Tracked[]} sent from this page, newest last */
  const tracked = [];
  /** @type {any[]} */
  let pool = [];
  let first = true;

  /** @param {(t: Tracked) => boolean} test */
  const find = (test) => tracked.find(test);

  /** The last of a list. @param {string[]} list */
  const lastOf = (list) => list[list.length - 1];

  /**
   * Record a step of a command's life (of one of its pool commands, given `poolId`); announce it.
   * @param {Tracked} t @param {string} step @param {{note?: string, poolId?: string, agent?: string}} [more]
   */
  function step(t, step, { note = "", poolId = "", agent = "" } = {}) {
    let steps = t.steps;
    if (poolId) {
      steps = t.inPool.get(poolId) ?? [];
      t.inPool.set(poolId, steps);
    }
    if (lastOf(steps) === step) return;
    steps.push(step);
    if (note && !poolId) t.note = note;
    changes.textContent = `${t.what} for ${agent || t.agent}: ${step}${note ? ` (${note})` : ""}`;
  }

  /** The status cell: the status, its note, and the steps so far. @param {string} status @param {string} note @param {string[]} steps */
  const statusCell = (status, note, steps) => h("span", { class: `pool-${status}` }, status,
    note ? h("span", { class: "hint block" }, note) : null,
    steps.length ? h("span", { class: "hint block teamsim-steps" }, steps.join(" → ")) : null);

  function render() {
    /** @type {Map<string, Tracked>} */
    const byMessage = new Map(tracked.filter((t) => t.messageId).map((t) => [t.messageId, t]));
    const inPool = new Set(pool.map((c) => c.message_id).filter(Boolean));
    // sent from here and not in the pool yet (on the uplink, or refused): on top
    const waiting = tracked.filter((t) => !inPool.has(t.messageId)).reverse().map((t) => [
      h("span", null, t.what, h("span", { class: "hint block" }, `sent at ${formatClock(t.sentMs)}`)),
      t.agent,
      statusCell(lastOf(t.steps), t.note, t.steps),
    ]);
    const listed = [...pool].sort((a, b) => b.created_s - a.created_s).map((c) => {
      const mine = c.message_id ? byMessage.get(c.message_id) : undefined;
      const steps = mine ? [...mine.steps, ...(mine.inPool.get(c.id) ?? [])] : [];
      return [
        h("span", null, describe(c.kind, c.params), h("span", { class: "hint block" }, `priority ${c.priority} · ${c.id}`)),
        c.agent,
        statusCell(c.status, c.note, steps),
      ];
    });
    const rows = [...waiting, ...listed].slice(0, MAX_ROWS);
    replace(tableArea, table("Commands, newest first", ["Command", "Agent", "Status"], rows, "No commands yet."));
  }

  return {
    element,
    /**
     * A command this page published as `op` (the publish frame's id).
     * @param {string} op @param {any} msg the TeamCommand
     */
    sent(op, msg) {
      const agent = msg.agent ?? (msg.kind === "recall" ? "every agent" : "");
      const what = msg.kind === "recall" ? "recall" : describe(msg.kind, msg);
      tracked.push({ op, kind: msg.kind, agent, what, messageId: "", steps: ["sent"], note: "", sentMs: Date.now(), inPool: new Map() });
      if (tracked.length > MAX_TRACKED) tracked.shift();
      render();
    },
    /**
     * The link's answer to a publish: queued on the uplink (with its message id and due time
     * [epoch s]), or an error.
     * @param {any} status a rosbridge status frame
     */
    status(status) {
      const t = status.id ? find((x) => x.op === status.id) : undefined;
      if (!t) return;
      if (status.msg === "queued" && status.message_id) {
        t.messageId = String(status.message_id);
        const due = Number(status.due);
        step(t, "queued", { note: Number.isFinite(due) ? `on the uplink, due ${formatClock(due * 1000)}` : "on the uplink" });
      } else if (status.level === "error") {
        step(t, "refused", { note: String(status.msg) });
      }
      render();
    },
    /** A `/marsyard/events` Event: accepted, refused, or a change of status. @param {any} event */
    event(event) {
      const t = event?.command_id ? find((x) => x.messageId === String(event.command_id)) : undefined;
      if (!t) return;
      if (event.kind === "refused") {
        step(t, "refused", { note: String(event.message ?? "").replace(/^command refused: /, "") });
      } else if (event.kind === "pool_changed") {
        const status = String(event.status || "pending");
        if (!t.steps.includes("accepted")) step(t, "accepted", { note: "in the base's pool" });
        // "goto for ugv1 (2332323d4773): cancelled (why) at 75 s" (the host's words)
        const said = /for (?<agent>\S+) \((?<id>\w+)\): \w+(?: \((?<note>.*)\))? at [\d.]+ s$/.exec(String(event.message ?? ""))?.groups;
        if (status !== "pending" && said) step(t, status, { note: said.note ?? "", poolId: said.id, agent: said.agent });
      }
      render();
    },
    /** @param {any[]} next the state's `base_pool` */
    update(next) {
      pool = next;
      for (const c of pool) {
        const before = seen.get(c.id);
        const mine = c.message_id ? find((x) => x.messageId === c.message_id) : undefined;
        if (mine) {
          if (!mine.steps.includes("accepted")) mine.steps.push("accepted");
          if (c.status !== "pending") step(mine, c.status, { note: c.note, poolId: c.id, agent: c.agent });
        } else if (!first && before !== c.status) {
          changes.textContent = `${describe(c.kind, c.params)} for ${c.agent}: ${c.status}${c.note ? ` (${c.note})` : ""}`;
        }
        seen.set(c.id, c.status);
      }
      first = false;
      render();
    },
  };
}
