/** Students (and observers): create accounts, reset passwords, allow rovers of their own. */

import { describeError, getAll, patch, post } from "../api.js";
import { alertBox, busy, field, h, replace, select, statusBox, table } from "../dom.js";

/** @param {import("../app.js").ViewContext} ctx */
export async function render({ main, user, setTitle }) {
  setTitle("Students");
  const listArea = h("div");
  const notice = statusBox();
  const roles = user.role === "admin"
    ? [["student", "Student"], ["observer", "Observer"], ["teacher", "Teacher"], ["admin", "Administrator"]]
    : [["student", "Student"], ["observer", "Observer"]];

  const username = h("input", { name: "username", required: true, autocomplete: "off", minlength: 3 });
  const displayName = h("input", { name: "display_name", autocomplete: "off" });
  const password = h("input", { name: "password", type: "password", required: true, minlength: 8, autocomplete: "new-password" });
  const role = select({ name: "role" }, /** @type {any} */ (roles), "student");
  const errors = alertBox();
  const form = /** @type {HTMLFormElement} */ (
    h(
      "form",
      { class: "card", "aria-labelledby": "new-student" },
      h("h2", { id: "new-student" }, "Add a student"),
      h("div", { class: "row" },
        field("Username", username, "3 to 64 letters, digits or . _ @ -"),
        field("Display name", displayName),
        field("Password", password, "at least 8 characters; give it to the student"),
        field("Role", role)),
      errors,
      h("button", { type: "submit" }, "Create student"),
    )
  );
  form.addEventListener("submit", (event) => {
    event.preventDefault();
    busy(form, async () => {
      replace(errors);
      const input = (/** @type {HTMLElement} */ el) => /** @type {HTMLInputElement} */ (el).value;
      try {
        const created = await post("/api/users", {
          username: input(username).trim(),
          password: input(password),
          role: input(role),
          display_name: input(displayName).trim() || null,
        });
        form.reset();
        replace(notice, `Created ${created.role} ${created.username}.`);
        await load();
      } catch (error) {
        replace(errors, describeError(error, "create the account"));
      }
    });
  });

  async function load() {
    try {
      const people = (await getAll("/api/users")).filter((u) => u.id !== user.id && (user.role === "admin" || ["student", "observer"].includes(u.role)));
      replace(listArea, table("Students and observers", ["Username", "Name", "Role", "Own rovers", "Password"], people.map(row)));
    } catch (error) {
      replace(listArea, h("p", { class: "alert", role: "alert" }, describeError(error, "load the students")));
    }
  }

  /** @param {any} person */
  function row(person) {
    const feedback = h("span", { class: "inline-status", role: "status" });
    const allow = h("input", { type: "checkbox", checked: person.may_own_rovers, disabled: person.role !== "student" });
    allow.addEventListener("change", async () => {
      const box = /** @type {HTMLInputElement} */ (allow);
      try {
        await patch(`/api/users/${person.id}`, { may_own_rovers: box.checked });
        replace(feedback, box.checked ? "allowed" : "not allowed");
      } catch (error) {
        box.checked = !box.checked;
        replace(feedback, describeError(error, "change it"));
      }
    });
    const resetArea = h("div");
    const openReset = h("button", { type: "button", class: "secondary", "aria-label": `Reset password of ${person.username}` }, "Reset password");
    openReset.addEventListener("click", () => {
      const fresh = h("input", { type: "password", required: true, minlength: 8, autocomplete: "new-password" });
      const resetErrors = alertBox();
      const resetForm = /** @type {HTMLFormElement} */ (
        h("form", { class: "inline" }, field(`New password for ${person.username}`, fresh), h("button", { type: "submit" }, "Save password"), resetErrors)
      );
      resetForm.addEventListener("submit", (event) => {
        event.preventDefault();
        busy(resetForm, async () => {
          try {
            await patch(`/api/users/${person.id}`, { password: /** @type {HTMLInputElement} */ (fresh).value });
            replace(resetArea, h("span", { role: "status" }, `New password saved for ${person.username}.`));
          } catch (error) {
            replace(resetErrors, describeError(error, "reset the password"));
          }
        });
      });
      replace(resetArea, resetForm);
      fresh.focus();
    });
    replace(resetArea, openReset);
    return [
      person.username,
      person.display_name,
      person.role,
      h("span", null, h("label", { class: "check" }, allow, h("span", { class: "sr-only" }, `${person.username} may own rovers`)), feedback),
      resetArea,
    ];
  }

  replace(main, h("h1", null, "Students"), notice, form, h("section", { "aria-label": "Accounts" }, listArea));
  await load();
}
