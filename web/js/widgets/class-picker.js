/**
 * Observer classes of other schools, picked by name: search every school's classes by the
 * class's or school's name (`/api/classes/observable`), add the ones found, remove chosen
 * ones. Each class is shown as "Class (School)"; ids never need to be typed.
 */

import { describeError, get } from "../api.js";
import { h, replace, uid } from "../dom.js";

const FOUND_AT_MOST = 20;

/**
 * @param {{exclude: Set<number>}} args classes shown elsewhere on the form (the own school's)
 */
export function classPicker({ exclude }) {
  /** @type {Map<number, {id: number, name: string, school_name: string}>} */
  const chosen = new Map();
  const searchId = uid("observer-search");
  const query = /** @type {HTMLInputElement} */ (h("input", { id: searchId, type: "search", autocomplete: "off", placeholder: "e.g. Year 8 or Hill School" }));
  const find = h("button", { type: "button", class: "secondary" }, "Find classes");
  const found = h("ul", { class: "plain picker-found", "aria-label": "Classes found" });
  const note = h("p", { class: "hint", role: "status" });
  const list = h("ul", { class: "plain picker-chosen", "aria-label": "Observer classes of other schools" });
  const label = (/** @type {{name: string, school_name: string}} */ c) => `${c.name} (${c.school_name})`;

  function drawChosen() {
    replace(list, chosen.size
      ? [...chosen.values()].map((c) => h("li", null, label(c), " ",
          h("button", { type: "button", class: "secondary small", "aria-label": `Remove ${label(c)}`, onclick: () => (chosen.delete(c.id), drawChosen()) }, "Remove")))
      : h("li", { class: "hint" }, "None chosen."));
  }

  async function search() {
    replace(note, "Searching…");
    try {
      const answer = await get(`/api/classes/observable?q=${encodeURIComponent(query.value.trim())}&limit=${FOUND_AT_MOST}`);
      const items = answer.items.filter((/** @type {any} */ c) => !exclude.has(c.id));
      replace(found, items.map((/** @type {any} */ c) => h("li", null,
        h("button", { type: "button", class: "secondary small", "aria-label": `Add ${label(c)}`, disabled: chosen.has(c.id), onclick: (/** @type {Event} */ e) => {
          chosen.set(c.id, c);
          /** @type {HTMLButtonElement} */ (e.currentTarget).disabled = true;
          drawChosen();
        } }, "Add"), " ", label(c))));
      replace(note, items.length ? `${answer.total > FOUND_AT_MOST ? `The first ${FOUND_AT_MOST} of ${answer.total}` : items.length} found; add the ones that watch.` : "No class of another school has that name.");
    } catch (error) {
      replace(note, describeError(error, "find classes"));
      note.classList.add("alert");
      return;
    }
    note.classList.remove("alert");
  }
  find.addEventListener("click", search);
  query.addEventListener("keydown", (event) => {
    if (event.key === "Enter") (event.preventDefault(), search());
  });
  drawChosen();

  const element = h("fieldset", { class: "class-picker" },
    h("legend", null, "Observer classes of other schools"),
    h("div", { class: "row center" }, h("label", { for: searchId }, "Class or school name"), query, find),
    note, found, h("p", null, "Chosen:"), list);
  return {
    element,
    /** The chosen classes' ids. */
    ids: () => [...chosen.keys()],
    /** Show these ids as chosen, named by the server. @param {number[]} ids */
    async set(ids) {
      chosen.clear();
      if (ids.length) {
        const params = ids.map((id) => `id=${id}`).join("&");
        const answer = await get(`/api/classes/observable?${params}&limit=${ids.length}`);
        for (const c of answer.items) chosen.set(c.id, c);
      }
      drawChosen();
    },
  };
}
