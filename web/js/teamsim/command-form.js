/**
 * The command form: add a command to the base's pool, through the uplink. Recall (every agent
 * or one), send a mule (a drone to a ground rover), explore, image, go to a point, transfer,
 * cancel; each with a priority 0..100. The server checks it on arrival and answers with an
 * event (accepted into the pool, or refused naming the field).
 */

import { field, h, replace, select } from "../dom.js";

const KINDS = [
  ["recall", "Recall (go home)"],
  ["mule", "Send a data mule"],
  ["explore", "Explore"],
  ["image", "Take pictures"],
  ["goto", "Go to a point"],
  ["transfer", "Transfer pictures"],
  ["cancel", "Cancel a command"],
];
// which inputs each kind uses
const USES = {
  recall: ["agent"],
  mule: ["target", "agent"],
  explore: ["agent"],
  image: ["agent"],
  goto: ["agent", "x", "y"],
  transfer: ["agent"],
  cancel: ["command"],
};
const DEFAULT_PRIORITY = { recall: 90, mule: 70 };

/**
 * @param {{send: (msg: object) => boolean}} args `send` publishes on /teamsim/command
 */
export function commandForm({ send }) {
  const kind = select({ name: "kind" }, KINDS, "recall");
  const priority = h("input", { type: "number", name: "priority", min: 0, max: 100, step: 1, value: "90" });
  const agent = select({ name: "agent" }, [["", "every agent"]], "");
  const target = select({ name: "target" }, [], null);
  const x = h("input", { type: "number", name: "x", step: "0.5", value: "1" });
  const y = h("input", { type: "number", name: "y", step: "0.5", value: "1" });
  const command = h("input", { type: "text", name: "command", autocomplete: "off" });
  const inputs = {
    agent: field("Agent", agent),
    target: field("Ground rover to visit", target),
    x: field("x [m]", x),
    y: field("y [m]", y),
    command: field("Command id", command, "an id from the base's pool"),
  };
  const result = h("p", { class: "status", role: "status" });
  const form = /** @type {HTMLFormElement} */ (h("form", { class: "teamsim-command", "aria-labelledby": "teamsim-command-title" },
    h("h2", { id: "teamsim-command-title" }, "Command the team"),
    field("Command", kind),
    field("Priority", priority, "0 to 100; a higher priority preempts the agent's current work"),
    Object.values(inputs),
    h("button", { type: "submit" }, "Send command"),
    h("p", { class: "hint teamsim-form-hint" }, "Priority 0 to 100: a higher one preempts the agent's current work."),
    result));

  function show() {
    const uses = USES[/** @type {keyof typeof USES} */ (kind.value)] ?? [];
    for (const [name, wrapper] of Object.entries(inputs)) wrapper.hidden = !uses.includes(name);
    const everyOption = agent.querySelector("option[value='']");
    if (everyOption) /** @type {HTMLOptionElement} */ (everyOption).disabled = !["recall", "mule"].includes(kind.value);
    if (!["recall", "mule"].includes(kind.value) && agent.value === "") {
      const first = [...agent.options].find((o) => o.value);
      if (first) agent.value = first.value;
    }
  }
  kind.addEventListener("change", () => {
    const preset = DEFAULT_PRIORITY[/** @type {keyof typeof DEFAULT_PRIORITY} */ (kind.value)];
    /** @type {HTMLInputElement} */ (priority).value = String(preset ?? 80);
    show();
  });
  show();

  form.addEventListener("submit", (event) => {
    event.preventDefault();
    const msg = /** @type {Record<string, any>} */ ({ kind: kind.value });
    const p = /** @type {HTMLInputElement} */ (priority).value;
    if (p !== "") msg.priority = Number(p);
    const uses = USES[/** @type {keyof typeof USES} */ (kind.value)] ?? [];
    if (uses.includes("agent") && agent.value) msg.agent = agent.value;
    if (uses.includes("target")) msg.target = target.value;
    if (uses.includes("x")) msg.x = Number(/** @type {HTMLInputElement} */ (x).value);
    if (uses.includes("y")) msg.y = Number(/** @type {HTMLInputElement} */ (y).value);
    if (uses.includes("command")) msg.command = /** @type {HTMLInputElement} */ (command).value.trim();
    const sent = send(msg);
    replace(result, sent
      ? `Sent: ${kind.value}${msg.agent ? ` for ${msg.agent}` : ""}. It crosses the uplink; the answer comes back as an event.`
      : "Not sent: the live link is not connected.");
  });

  return {
    element: form,
    /** The team, once known. @param {Array<{name: string, kind: string}>} agents */
    setAgents(agents) {
      const keep = agent.value;
      const mobile = agents.filter((a) => a.kind !== "base");
      replace(agent, h("option", { value: "" }, "every agent"), mobile.map((a) => h("option", { value: a.name }, `${a.name} (${a.kind})`)));
      agent.value = mobile.some((a) => a.name === keep) ? keep : "";
      const rovers = mobile.filter((a) => a.kind === "ugv");
      const keepTarget = target.value;
      replace(target, rovers.map((a) => h("option", { value: a.name }, a.name)));
      if (rovers.some((a) => a.name === keepTarget)) target.value = keepTarget;
      show();
    },
    /** A goto to this point [m] (a click on the map): the form is filled, the agent is kept. @param {number} px @param {number} py */
    setGoto(px, py) {
      kind.value = "goto";
      kind.dispatchEvent(new Event("change"));
      /** @type {HTMLInputElement} */ (x).value = String(px);
      /** @type {HTMLInputElement} */ (y).value = String(py);
      agent.focus();
    },
    /** @param {boolean} enabled */
    setEnabled(enabled) {
      form.querySelectorAll("button, input, select").forEach((el) => (/** @type {HTMLInputElement} */ (el).disabled = !enabled));
    },
  };
}
