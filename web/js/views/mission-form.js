/** New mission: kind, yard, rover, one-way delays, communication windows, classes. */

import { describeError, getAll, post } from "../api.js";
import { alertBox, busy, field, h, replace, select } from "../dom.js";
import { isTeacher } from "../roles.js";
import { parseIntervals } from "../windows.js";

const KINDS = /** @type {Array<[string, string]>} */ ([
  ["script", "Scripts (send a script, wait, study what came back)"],
  ["teleop", "Drive (teleop, for short delays)"],
  ["teamsim", "Team simulation (no rover)"],
]);

/**
 * The controls of one direction's window: always open, a period with an open span, or a list.
 * @param {string} word "Uplink" or "Downlink"
 */
function windowControls(word) {
  const mode = select({ name: `${word}-mode` }, [["always", "Always open"], ["periodic", "Opens periodically"], ["intervals", "Open at listed times"]], "always");
  const period = h("input", { type: "number", min: 1, step: "any", value: "600" });
  const openFor = h("input", { type: "number", min: 1, step: "any", value: "120" });
  const offset = h("input", { type: "number", min: 0, step: "any", value: "0" });
  const intervals = h("input", { autocomplete: "off", placeholder: "0-60, 300-360" });
  const periodic = h("div", { class: "row", hidden: true },
    field(`${word} period (s)`, period), field(`${word} open for (s)`, openFor), field(`${word} first opens at (s)`, offset));
  const listed = h("div", { hidden: true }, field(`${word} open intervals (s)`, intervals, "seconds from the run's start, e.g. 0-60, 300-360"));
  mode.addEventListener("change", () => {
    const value = /** @type {HTMLSelectElement} */ (mode).value;
    periodic.hidden = value !== "periodic";
    listed.hidden = value !== "intervals";
  });
  const num = (/** @type {HTMLElement} */ el) => Number(/** @type {HTMLInputElement} */ (el).value);
  return {
    element: h("fieldset", null, h("legend", null, `${word} window`), field(`${word} schedule`, mode), periodic, listed),
    /** @returns {object | null} the contract's window, null for always open */
    value() {
      const value = /** @type {HTMLSelectElement} */ (mode).value;
      if (value === "periodic") return { period_s: num(period), open_s: num(openFor), offset_s: num(offset) };
      if (value === "intervals") {
        try {
          return { intervals: parseIntervals(/** @type {HTMLInputElement} */ (intervals).value) };
        } catch (error) {
          throw new Error(`${word} open intervals: ${error instanceof Error ? error.message : error}`);
        }
      }
      return null;
    },
  };
}

/** @param {import("../app.js").ViewContext} ctx */
export async function render({ main, user, setTitle, navigate }) {
  setTitle("New mission");
  const header = [h("p", { class: "crumbs" }, h("a", { href: "#/missions" }, "Missions"), " › New"), h("h1", null, "New mission")];
  let yards, rovers, classes;
  try {
    [yards, rovers, classes] = await Promise.all([
      getAll("/api/yards"),
      getAll("/api/rovers"),
      isTeacher(user) ? getAll("/api/classes") : Promise.resolve([]),
    ]);
  } catch (error) {
    replace(main, ...header, h("p", { class: "alert", role: "alert" }, describeError(error, "load the yards, rovers and classes")));
    return;
  }

  const titleInput = h("input", { name: "title", required: true, autocomplete: "off" });
  const description = h("textarea", { name: "description", rows: 3 });
  const kind = select({ name: "kind" }, KINDS, "script");
  const yard = select({ name: "yard_id" }, yards.map((y) => [y.id, `${y.title || y.name} (${y.kind})`]));
  const rover = h("select", { name: "rover_id" });
  const up = h("input", { type: "number", name: "uplink_delay_s", min: 0, max: 86400, step: "any", value: "5", required: true });
  const down = h("input", { type: "number", name: "downlink_delay_s", min: 0, max: 86400, step: "any", value: "5", required: true });
  const upWindow = windowControls("Uplink");
  const downWindow = windowControls("Downlink");
  const classBoxes = classes.map((c) => ({ id: c.id, box: h("input", { type: "checkbox", value: String(c.id) }), name: c.name }));
  const teamCase = h("input", { type: "number", min: 1, max: 3, value: "1" });
  const seed = h("input", { type: "number", min: 0, value: "1" });
  const teamFields = h("div", { class: "row", hidden: true }, field("Team case", teamCase, "1: base + 1 rover; 2: + 2 rovers; 3: + a drone"), field("Seed", seed));
  const upRate = h("input", { type: "number", min: 0, step: "any", placeholder: "unlimited" });
  const downRate = h("input", { type: "number", min: 0, step: "any", placeholder: "unlimited" });
  const ttl = h("input", { type: "number", min: 0, step: "any", placeholder: "none" });
  const observers = h("input", { autocomplete: "off", placeholder: "e.g. 12, 40" });
  const more = h("details", null, h("summary", null, "More link settings"),
    h("div", { class: "row" },
      field("Uplink bandwidth (bit/s)", upRate, "empty: unlimited"),
      field("Downlink bandwidth (bit/s)", downRate, "large pictures take time to come down"),
      field("Message time to live (s)", ttl, "a message that cannot arrive in time is reported expired")),
    field("Observer class ids", observers, "classes of any school whose members may watch, by id"));
  const errors = alertBox();

  const fillRovers = () => {
    const yardId = Number(/** @type {HTMLSelectElement} */ (yard).value);
    const isTeam = /** @type {HTMLSelectElement} */ (kind).value === "teamsim";
    const here = rovers.filter((r) => r.yard_id === yardId);
    const options = isTeam ? [["", "No rover (team simulation)"]] : here.map((r) => [r.id, r.name]);
    if (!options.length) options.push(["", "No rover in this yard: register one first"]);
    replace(rover, options.map(([value, text]) => h("option", { value: String(value) }, text)));
    teamFields.hidden = !isTeam;
  };
  yard.addEventListener("change", fillRovers);
  kind.addEventListener("change", fillRovers);
  fillRovers();

  const form = /** @type {HTMLFormElement} */ (
    h("form", { class: "card wide", "aria-labelledby": "mission-form-title" },
      h("h2", { id: "mission-form-title" }, "Mission"),
      field("Title", titleInput),
      field("Description", description),
      h("div", { class: "row" }, field("Kind", kind), field("Yard", yard), field("Rover", rover)),
      teamFields,
      h("div", { class: "row" },
        field("Uplink delay (s)", up, "Earth to rover, one way; 0 to 86400"),
        field("Downlink delay (s)", down, "rover to Earth, one way")),
      h("div", { class: "row" }, upWindow.element, downWindow.element),
      more,
      classBoxes.length
        ? h("fieldset", null, h("legend", null, "Classes"), h("div", { class: "checks" }, classBoxes.map(({ box, name }) => h("label", { class: "check" }, box, name))))
        : h("p", { class: "hint" }, isTeacher(user) ? "No classes yet: students see a mission only through a class. " : "", isTeacher(user) ? h("a", { href: "#/classes" }, "Create a class") : ""),
      errors,
      h("button", { type: "submit" }, "Create mission"))
  );
  form.addEventListener("submit", (event) => {
    event.preventDefault();
    replace(errors);
    /** @type {Record<string, any>} */
    let body;
    try {
      const isTeam = /** @type {HTMLSelectElement} */ (kind).value === "teamsim";
      const roverValue = /** @type {HTMLSelectElement} */ (rover).value;
      if (!isTeam && !roverValue) throw new Error("Rover: choose a rover (or register one in this yard first)");
      body = {
        title: /** @type {HTMLInputElement} */ (titleInput).value.trim(),
        description: /** @type {HTMLTextAreaElement} */ (description).value.trim(),
        kind: /** @type {HTMLSelectElement} */ (kind).value,
        yard_id: Number(/** @type {HTMLSelectElement} */ (yard).value),
        rover_id: roverValue ? Number(roverValue) : null,
        uplink_delay_s: Number(/** @type {HTMLInputElement} */ (up).value),
        downlink_delay_s: Number(/** @type {HTMLInputElement} */ (down).value),
        windows: { up: upWindow.value(), down: downWindow.value() },
        class_ids: classBoxes.filter(({ box }) => /** @type {HTMLInputElement} */ (box).checked).map(({ id }) => id),
      };
      const optional = (/** @type {HTMLElement} */ el) => {
        const text = /** @type {HTMLInputElement} */ (el).value.trim();
        return text === "" ? undefined : Number(text);
      };
      const extras = { uplink_bandwidth_bps: optional(upRate), downlink_bandwidth_bps: optional(downRate), message_ttl_s: optional(ttl) };
      for (const [key, value] of Object.entries(extras)) if (value !== undefined) body[key] = value;
      const observerText = /** @type {HTMLInputElement} */ (observers).value.trim();
      if (observerText) {
        const ids = observerText.split(/[\s,;]+/).filter(Boolean).map(Number);
        if (ids.some((id) => !Number.isInteger(id) || id < 1)) throw new Error("Observer class ids: whole numbers separated by commas, e.g. 12, 40");
        body.observer_class_ids = ids;
      }
      if (isTeam) body.params = { case: Number(/** @type {HTMLInputElement} */ (teamCase).value), seed: Number(/** @type {HTMLInputElement} */ (seed).value) };
    } catch (error) {
      replace(errors, error instanceof Error ? error.message : String(error));
      return;
    }
    busy(form, async () => {
      try {
        const mission = await post("/api/missions", body);
        navigate(`#/missions?created=${mission.id}`);
      } catch (error) {
        replace(errors, describeError(error, "create the mission"));
      }
    });
  });
  replace(main, ...header, form);
}
