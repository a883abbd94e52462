/**
 * A new mission, or an edit of one (`#/missions/7/edit`): kind, yard, rover, one-way delays
 * (with presets, "Mars today" computed for today's date), communication windows with a
 * timeline preview, drive and observer classes picked by name.
 */

import { describeError, get, getAll, patch, post } from "../api.js";
import { alertBox, busy, field, h, replace, select } from "../dom.js";
import { isTeacher } from "../roles.js";
import { parseIntervals } from "../windows.js";
import { delayPresets } from "./light-time.js";
import { drawTimeline } from "./timeline.js";
import { classPicker } from "../widgets/class-picker.js";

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
  const setInput = (/** @type {HTMLElement} */ el, /** @type {any} */ v) => { /** @type {HTMLInputElement} */ (el).value = String(v); };
  return {
    element: h("fieldset", null, h("legend", null, `${word} window`), field(`${word} schedule`, mode), periodic, listed),
    /** Show a stored window. @param {any} window */
    set(window) {
      const value = !window ? "always" : "intervals" in window ? "intervals" : "periodic";
      /** @type {HTMLSelectElement} */ (mode).value = value;
      if (value === "periodic") {
        setInput(period, window.period_s);
        setInput(openFor, window.open_s);
        setInput(offset, window.offset_s || 0);
      }
      if (value === "intervals") setInput(intervals, window.intervals.map((/** @type {number[]} */ [a, b]) => `${a}-${b}`).join(", "));
      mode.dispatchEvent(new Event("change"));
    },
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
export async function render({ main, user, params, setTitle, navigate }) {
  const editId = params[0] ? Number(params[0]) : null;
  const heading = editId ? "Edit mission" : "New mission";
  setTitle(heading);
  const header = [h("p", { class: "crumbs" }, h("a", { href: "#/missions" }, "Missions"), editId ? " › Edit" : " › New"), h("h1", null, heading)];
  let yards, rovers, classes;
  /** @type {any} */
  let editing = null;
  try {
    [yards, rovers, classes, editing] = await Promise.all([
      getAll("/api/yards"),
      getAll("/api/rovers"),
      isTeacher(user) ? getAll("/api/classes") : Promise.resolve([]),
      editId ? get(`/api/missions/${editId}`) : Promise.resolve(null),
    ]);
  } catch (error) {
    replace(main, ...header, h("p", { class: "alert", role: "alert" }, describeError(error, editId ? "load the mission" : "load the yards, rovers and classes")));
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
  const observerBoxes = classes.map((c) => ({ id: c.id, box: h("input", { type: "checkbox", value: String(c.id), "aria-label": `${c.name} observes` }), name: c.name }));
  const presets = delayPresets(new Date());
  const preset = select({ name: "delay-preset" }, [["custom", "Custom (type the delays)"], ...presets.map((p) => /** @type {[string, string]} */ ([p.id, p.label]))], "custom");
  const timelineArea = h("div", { class: "timeline-area" });
  const teamCase = h("input", { type: "number", min: 1, max: 3, value: "1" });
  const seed = h("input", { type: "number", min: 0, value: "1" });
  const teamFields = h("div", { class: "row", hidden: true }, field("Team case", teamCase, "1: base + 1 rover; 2: + 2 rovers; 3: + a drone"), field("Seed", seed));
  const upRate = h("input", { type: "number", min: 0, step: "any", placeholder: "unlimited" });
  const downRate = h("input", { type: "number", min: 0, step: "any", placeholder: "unlimited" });
  const ttl = h("input", { type: "number", min: 0, step: "any", placeholder: "none" });
  const otherObservers = classPicker({ exclude: new Set(classes.map((c) => c.id)) });
  const observerFieldset = observerBoxes.length
    ? h("fieldset", null, h("legend", null, "Observer classes (watch, read only)"), h("div", { class: "checks" }, observerBoxes.map(({ box, name }) => h("label", { class: "check" }, box, name))))
    : null;
  const more = h("details", null, h("summary", null, "More link settings"),
    h("div", { class: "row" },
      field("Uplink bandwidth (bit/s)", upRate, "empty: unlimited"),
      field("Downlink bandwidth (bit/s)", downRate, "large pictures take time to come down"),
      field("Message time to live (s)", ttl, "a message that cannot arrive in time is reported expired")),
    observerFieldset,
    otherObservers.element);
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
        field("Delay preset", preset, "sets both delays; Mars today is the light time for today's date"),
        field("Uplink delay (s)", up, "Earth to rover, one way; 0 to 86400"),
        field("Downlink delay (s)", down, "rover to Earth, one way")),
      h("div", { class: "row" }, upWindow.element, downWindow.element),
      h("section", { "aria-labelledby": "timeline-title" }, h("h3", { id: "timeline-title" }, "When the link is open"), timelineArea),
      more,
      classBoxes.length
        ? h("fieldset", null, h("legend", null, "Classes"), h("div", { class: "checks" }, classBoxes.map(({ box, name }) => h("label", { class: "check" }, box, name))))
        : h("p", { class: "hint" }, isTeacher(user) ? "No classes yet: students see a mission only through a class. " : "", isTeacher(user) ? h("a", { href: "#/classes" }, "Create a class") : ""),
      errors,
      h("button", { type: "submit" }, editId ? "Save mission" : "Create mission"))
  );
  preset.addEventListener("change", () => {
    const chosen = presets.find((p) => p.id === /** @type {HTMLSelectElement} */ (preset).value);
    if (!chosen) return;
    /** @type {HTMLInputElement} */ (up).value = String(chosen.seconds);
    /** @type {HTMLInputElement} */ (down).value = String(chosen.seconds);
  });
  for (const delay of [up, down]) {
    delay.addEventListener("input", () => { /** @type {HTMLSelectElement} */ (preset).value = "custom"; });
  }
  const redrawTimeline = () => {
    try {
      drawTimeline(timelineArea, { up: upWindow.value(), down: downWindow.value() });
    } catch (error) {
      replace(timelineArea, h("p", { class: "hint" }, error instanceof Error ? error.message : String(error)));
    }
  };
  for (const fieldset of [upWindow.element, downWindow.element]) {
    fieldset.addEventListener("input", redrawTimeline);
    fieldset.addEventListener("change", redrawTimeline);
  }
  if (editing) fill(editing);
  redrawTimeline();

  /** Show a stored mission in the form. @param {any} m */
  function fill(m) {
    const set = (/** @type {HTMLElement} */ el, /** @type {any} */ v) => { /** @type {HTMLInputElement} */ (el).value = v === null || v === undefined ? "" : String(v); };
    set(titleInput, m.title);
    set(description, m.description);
    set(kind, m.kind);
    set(yard, m.yard_id);
    fillRovers();
    if (m.rover_id) set(rover, m.rover_id);
    set(up, m.uplink_delay_s);
    set(down, m.downlink_delay_s);
    const same = presets.find((p) => p.seconds === m.uplink_delay_s && p.seconds === m.downlink_delay_s);
    if (same) set(preset, same.id);
    upWindow.set(m.windows?.up ?? null);
    downWindow.set(m.windows?.down ?? null);
    set(upRate, m.uplink_bandwidth_bps);
    set(downRate, m.downlink_bandwidth_bps);
    set(ttl, m.message_ttl_s);
    for (const { id, box } of classBoxes) /** @type {HTMLInputElement} */ (box).checked = m.class_ids.includes(id);
    for (const { id, box } of observerBoxes) /** @type {HTMLInputElement} */ (box).checked = m.observer_class_ids.includes(id);
    const known = new Set(observerBoxes.map(({ id }) => id));
    otherObservers.set(m.observer_class_ids.filter((/** @type {number} */ id) => !known.has(id))).catch((error) => errors.append(h("p", null, describeError(error, "name the observer classes"))));
    if (m.kind === "teamsim") {
      set(teamCase, m.params?.case ?? 1);
      set(seed, m.params?.seed ?? 1);
    }
  }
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
      const observerIds = observerBoxes.filter(({ box }) => /** @type {HTMLInputElement} */ (box).checked).map(({ id }) => id);
      observerIds.push(...otherObservers.ids().filter((id) => !observerIds.includes(id)));
      if (observerIds.length || editing) body.observer_class_ids = observerIds;
      if (editing) {
        // a PATCH leaves out what is not set: an empty optional field clears its limit
        for (const key of ["uplink_bandwidth_bps", "downlink_bandwidth_bps", "message_ttl_s"]) if (!(key in body)) body[key] = null;
      }
      if (isTeam) body.params = { case: Number(/** @type {HTMLInputElement} */ (teamCase).value), seed: Number(/** @type {HTMLInputElement} */ (seed).value) };
    } catch (error) {
      replace(errors, error instanceof Error ? error.message : String(error));
      return;
    }
    busy(form, async () => {
      try {
        if (editing) {
          await patch(`/api/missions/${editing.id}`, body);
          navigate(`#/missions?saved=${editing.id}`);
        } else {
          const mission = await post("/api/missions", body);
          navigate(`#/missions?created=${mission.id}`);
        }
      } catch (error) {
        replace(errors, describeError(error, editing ? "save the mission" : "create the mission"));
      }
    });
  });
  replace(main, ...header, form);
}
