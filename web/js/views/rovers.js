/** Rovers: register one (its token is shown once), rotate a token, delete a rover. */

import { describeError, del, getAll, post } from "../api.js";
import { alertBox, busy, confirmButton, field, h, replace, select, statusBox, table } from "../dom.js";
import { formatDateTime } from "../format.js";
import { tokenPanel } from "../widgets/token-panel.js";

/** @param {import("../app.js").ViewContext} ctx */
export async function render({ main, setTitle }) {
  setTitle("Rovers");
  const notice = statusBox();
  const tokenArea = h("div");
  const formArea = h("div");
  const listArea = h("div");
  replace(main, h("h1", null, "Rovers"), notice, tokenArea, formArea, h("section", { "aria-label": "Registered rovers" }, listArea));

  /** @type {any[]} */
  let yards = [];
  try {
    yards = await getAll("/api/yards");
  } catch (error) {
    replace(formArea, h("p", { class: "alert", role: "alert" }, describeError(error, "load the yards")));
  }
  const yardName = (/** @type {number} */ id) => yards.find((y) => y.id === id)?.title || yards.find((y) => y.id === id)?.name || `yard ${id}`;

  /** @param {string} name @param {string} token */
  function showToken(name, token) {
    replace(tokenArea, tokenPanel(name, token, () => replace(tokenArea)));
    tokenArea.querySelector("input")?.focus();
  }

  if (yards.length) {
    const name = h("input", { name: "name", required: true, autocomplete: "off" });
    const yard = select({ name: "yard_id" }, yards.map((y) => [y.id, `${y.title || y.name} (${y.kind})`]));
    const errors = alertBox();
    const form = /** @type {HTMLFormElement} */ (
      h("form", { class: "card", "aria-labelledby": "new-rover" },
        h("h2", { id: "new-rover" }, "Register a rover"),
        h("div", { class: "row" }, field("Rover name", name), field("Yard", yard)),
        errors,
        h("button", { type: "submit" }, "Register rover"))
    );
    form.addEventListener("submit", (event) => {
      event.preventDefault();
      busy(form, async () => {
        replace(errors);
        try {
          const rover = await post("/api/rovers", {
            name: /** @type {HTMLInputElement} */ (name).value.trim(),
            yard_id: Number(/** @type {HTMLSelectElement} */ (yard).value),
          });
          form.reset();
          showToken(rover.name, rover.token);
          await load();
        } catch (error) {
          replace(errors, describeError(error, "register the rover"));
        }
      });
    });
    replace(formArea, form);
  }

  async function load() {
    try {
      const rovers = await getAll("/api/rovers");
      replace(listArea, table("Rovers", ["Rover", "Yard", "Last seen", "Token", ""], rovers.map((rover) => [
        rover.name,
        yardName(rover.yard_id),
        rover.last_seen_at ? formatDateTime(rover.last_seen_at) : "never",
        confirmButton("New token", `Really replace the token of ${rover.name}?`, async () => {
          try {
            const answer = await post(`/api/rovers/${rover.id}/token`);
            showToken(rover.name, answer.token);
          } catch (error) {
            replace(notice, describeError(error, "make a new token"));
          }
        }, { class: "secondary", "aria-label": `New token for ${rover.name}` }),
        confirmButton("Delete", `Really delete ${rover.name}?`, async () => {
          try {
            await del(`/api/rovers/${rover.id}`);
            replace(notice, `Deleted ${rover.name}.`);
            await load();
          } catch (error) {
            replace(notice, describeError(error, "delete the rover"));
          }
        }, { class: "danger", "aria-label": `Delete ${rover.name}` }),
      ]), "No rovers registered yet."));
    } catch (error) {
      replace(listArea, h("p", { class: "alert", role: "alert" }, describeError(error, "load the rovers")));
    }
  }
  await load();
}
