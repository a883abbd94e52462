/** Classes: the list, and a form to create one. */

import { describeError, getAll, post } from "../api.js";
import { alertBox, busy, field, h, replace, statusBox, table } from "../dom.js";
import { isTeacher } from "../roles.js";

/** @param {import("../app.js").ViewContext} ctx */
export async function render({ main, user, setTitle, navigate }) {
  setTitle("Classes");
  const listArea = h("div");
  const notice = statusBox();
  const parts = [h("h1", null, "Classes"), notice];

  if (isTeacher(user)) {
    const name = h("input", { name: "name", required: true, autocomplete: "off" });
    const errors = alertBox();
    const form = /** @type {HTMLFormElement} */ (
      h("form", { class: "card", "aria-labelledby": "new-class" },
        h("h2", { id: "new-class" }, "New class"),
        field("Class name", name),
        errors,
        h("button", { type: "submit" }, "Create class"))
    );
    form.addEventListener("submit", (event) => {
      event.preventDefault();
      busy(form, async () => {
        replace(errors);
        try {
          const created = await post("/api/classes", { name: /** @type {HTMLInputElement} */ (name).value.trim() });
          navigate(`#/classes/${created.id}`);
        } catch (error) {
          replace(errors, describeError(error, "create the class"));
        }
      });
    });
    parts.push(form);
  }
  parts.push(h("section", { "aria-label": "All classes" }, listArea));
  replace(main, ...parts);

  try {
    const classes = await getAll("/api/classes");
    replace(listArea, table("Classes", ["Class", "Created"], classes.map((c) => [
      h("a", { href: `#/classes/${c.id}` }, c.name),
      c.created_at ? new Date(c.created_at).toLocaleDateString() : "–",
    ]), "No classes yet."));
  } catch (error) {
    replace(listArea, h("p", { class: "alert", role: "alert" }, describeError(error, "load the classes")));
  }
}
