/**
 * Students (and observers): add one or a whole class list with generated passwords and a
 * printable login sheet, reset a password to a generated one, allow rovers of their own.
 */

import { describeError, getAll, patch, post } from "../api.js";
import { alertBox, busy, confirmButton, field, h, replace, select, statusBox, table } from "../dom.js";
import { parseClassList } from "./class-list.js";

/** "Ana López (ana.lopez)": a person is called the same on every page. @param {any} person */
export function personName(person) {
  return person.display_name && person.display_name !== person.username
    ? `${person.display_name} (${person.username})`
    : person.username;
}

/** @param {import("../app.js").ViewContext} ctx */
export async function render({ main, user, setTitle }) {
  setTitle("Students");
  const listArea = h("div");
  const sheetArea = h("div", { class: "login-sheet-area" });
  const notice = statusBox();
  const roles = user.role === "admin"
    ? [["student", "Student"], ["observer", "Observer"], ["teacher", "Teacher"], ["admin", "Administrator"]]
    : [["student", "Student"], ["observer", "Observer"]];
  /** @type {any[]} */
  let classes = [];
  try {
    classes = await getAll("/api/classes");
  } catch (error) {
    replace(notice, describeError(error, "load the classes"));
  }
  const classOptions = () => /** @type {Array<[string|number, string]>} */ ([["", "No class"], ...classes.map((c) => [c.id, c.name])]);
  const value = (/** @type {HTMLElement} */ el) => /** @type {HTMLInputElement} */ (el).value;

  // --- one person -----------------------------------------------------------------------
  const username = h("input", { name: "username", required: true, autocomplete: "off", minlength: 3 });
  const displayName = h("input", { name: "display_name", autocomplete: "off" });
  const password = h("input", { name: "password", type: "password", required: true, minlength: 8, autocomplete: "new-password" });
  const role = select({ name: "role" }, /** @type {any} */ (roles), "student");
  const oneClass = select({ name: "class_id" }, classOptions(), "");
  const errors = alertBox();
  const form = /** @type {HTMLFormElement} */ (
    h("form", { class: "card", "aria-labelledby": "new-student" },
      h("h2", { id: "new-student" }, "Add a student"),
      h("div", { class: "row" },
        field("Username", username, "3 to 64 letters, digits or . _ @ -"),
        field("Display name", displayName, "the name everyone sees"),
        field("Password", password, "at least 8 characters; give it to the student"),
        field("Role", role),
        field("Class", oneClass)),
      errors,
      h("button", { type: "submit" }, "Create student"))
  );
  form.addEventListener("submit", (event) => {
    event.preventDefault();
    busy(form, async () => {
      replace(errors);
      try {
        const created = await post("/api/users", {
          username: value(username).trim(),
          password: value(password),
          role: value(role),
          display_name: value(displayName).trim() || null,
        });
        const classId = Number(value(oneClass));
        let joined = "";
        if (classId) {
          try {
            await post(`/api/classes/${classId}/members`, { user_id: created.id });
            joined = ` and added to ${classes.find((c) => c.id === classId)?.name}`;
          } catch (error) {
            replace(errors, describeError(error, `add ${created.username} to the class`));
          }
        }
        form.reset();
        replace(notice, `Created ${created.role} ${personName(created)}${joined}.`);
        await load();
      } catch (error) {
        replace(errors, describeError(error, "create the account"));
      }
    });
  });

  // --- a whole class list ---------------------------------------------------------------
  const people = h("textarea", { name: "people", class: "people", rows: 8, spellcheck: "false", placeholder: "ana.lopez, Ana López\nBen Okafor\n…" });
  const file = h("input", { type: "file", accept: ".csv,.txt,text/csv,text/plain" });
  const bulkRole = select({ name: "bulk-role" }, [["student", "Students"], ["observer", "Observers"]], "student");
  const bulkClass = select({ name: "bulk-class" }, classOptions(), "");
  const bulkErrors = alertBox();
  file.addEventListener("change", async () => {
    const chosen = /** @type {HTMLInputElement} */ (file).files?.[0];
    if (chosen) /** @type {HTMLTextAreaElement} */ (people).value = await chosen.text();
  });
  const bulkForm = /** @type {HTMLFormElement} */ (
    h("form", { class: "card", "aria-labelledby": "bulk-title" },
      h("h2", { id: "bulk-title" }, "Add a class list"),
      field("People, one a line", people, "“username, display name”, or just a name (a username is made from it); passwords are generated"),
      h("div", { class: "row" }, field("Or a CSV file", file), field("Accounts are", bulkRole), field("Into class", bulkClass)),
      bulkErrors,
      h("button", { type: "submit" }, "Create accounts"))
  );
  bulkForm.addEventListener("submit", (event) => {
    event.preventDefault();
    replace(bulkErrors);
    const parsed = parseClassList(value(people));
    if (parsed.problems.length) {
      replace(bulkErrors, `Nothing was created. ${parsed.problems.join("; ")}.`);
      people.focus();
      return;
    }
    if (!parsed.people.length) {
      replace(bulkErrors, "Write one person a line, or choose a CSV file.");
      people.focus();
      return;
    }
    busy(bulkForm, async () => {
      const classId = Number(value(bulkClass)) || null;
      try {
        const answer = await post("/api/users/bulk", { people: parsed.people, role: value(bulkRole), class_id: classId });
        bulkForm.reset();
        const className = classes.find((c) => c.id === classId)?.name ?? null;
        showSheet(answer.items, className);
        replace(notice, `Created ${answer.items.length} accounts${className ? ` in ${className}` : ""}. Print their logins now: the passwords are shown only once.`);
        await load();
      } catch (error) {
        replace(bulkErrors, describeError(error, "create the accounts"));
      }
    });
  });

  /** The login sheet: one slip per person, to print and cut. @param {any[]} items @param {string | null} className */
  function showSheet(items, className) {
    const print = h("button", { type: "button", class: "no-print" }, "Print login sheet");
    print.addEventListener("click", () => {
      document.body.classList.add("printing-sheet");
      window.addEventListener("afterprint", () => document.body.classList.remove("printing-sheet"), { once: true });
      window.print();
    });
    const done = h("button", { type: "button", class: "secondary no-print", onclick: () => replace(sheetArea) }, "I have printed it");
    replace(sheetArea,
      h("section", { class: "card login-sheet", "aria-labelledby": "sheet-title" },
        h("h2", { id: "sheet-title" }, `Logins${className ? ` for ${className}` : ""}`),
        h("p", { class: "warning no-print", role: "alert" }, "These passwords are shown only this once. Print the sheet (or reset a password later)."),
        h("p", null, "Log in at ", h("strong", null, location.origin)),
        h("ul", { class: "slips" }, items.map((item) => h("li", { class: "slip" },
          h("strong", null, item.user.display_name), h("br"),
          "Username: ", h("span", { class: "secret" }, item.user.username), h("br"),
          "Password: ", h("span", { class: "secret" }, item.password)))),
        h("div", { class: "row center" }, print, done)));
    sheetArea.querySelector("h2")?.setAttribute("tabindex", "-1");
    /** @type {HTMLElement | null} */ (sheetArea.querySelector("h2"))?.focus();
  }

  // --- the accounts ---------------------------------------------------------------------
  async function load() {
    try {
      const people = (await getAll("/api/users")).filter((u) => u.id !== user.id && (user.role === "admin" || ["student", "observer"].includes(u.role)));
      replace(listArea, table("Students and observers", ["Name", "Username", "Role", "Own rovers", "Password"], people.map(row)));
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
    const reset = confirmButton("Reset password", "Really give a new password?", async () => {
      try {
        const answer = await post(`/api/users/${person.id}/password`);
        replace(resetArea, h("span", { role: "status" }, `New password for ${person.username}: `, h("strong", { class: "password" }, answer.password)));
      } catch (error) {
        replace(resetArea, h("span", { role: "alert", class: "alert" }, describeError(error, "reset the password")));
      }
    }, { class: "secondary", "aria-label": `Reset password of ${person.username}` });
    replace(resetArea, reset);
    return [
      person.display_name,
      person.username,
      person.role,
      h("span", null, h("label", { class: "check" }, allow, h("span", { class: "sr-only" }, `${person.username} may own rovers`)), feedback),
      resetArea,
    ];
  }

  replace(main, h("h1", null, "Students"), notice, sheetArea, bulkForm, form, h("section", { "aria-label": "Accounts" }, listArea));
  await load();
}
