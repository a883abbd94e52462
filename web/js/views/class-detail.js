/** One class: its members, add a student or observer, remove one. */

import { ApiError, describeError, del, get, getAll, post } from "../api.js";
import { alertBox, busy, confirmButton, field, h, replace, select, statusBox, table } from "../dom.js";
import { isTeacher } from "../roles.js";
import { personName } from "./students.js";

/** @param {import("../app.js").ViewContext} ctx */
export async function render({ main, user, params, setTitle }) {
  const classId = Number(params[0]);
  let klass;
  try {
    klass = await get(`/api/classes/${classId}`);
  } catch (error) {
    setTitle("Class");
    replace(main, h("h1", null, "Class"), h("p", { class: "alert", role: "alert" }, describeError(error, "load this class")), h("p", null, h("a", { href: "#/classes" }, "Back to the classes")));
    return;
  }
  setTitle(klass.name);
  const notice = statusBox();
  const membersArea = h("div");
  const addArea = h("div");
  const resultsArea = h("div");
  replace(
    main,
    h("p", { class: "crumbs" }, h("a", { href: "#/classes" }, "Classes"), " › ", klass.name),
    h("h1", null, klass.name),
    notice,
    h("section", { "aria-labelledby": "members-title" }, h("h2", { id: "members-title" }, "Members"), membersArea),
    addArea,
    isTeacher(user) ? h("section", { "aria-labelledby": "results-title" }, h("h2", { id: "results-title" }, "Results"), resultsArea) : null,
  );

  async function load() {
    let members;
    try {
      members = await getAll(`/api/classes/${classId}/members`);
    } catch (error) {
      replace(membersArea, h("p", { class: "alert", role: "alert" }, describeError(error, "load the members")));
      return;
    }
    // a member entry may be the user itself or a membership carrying `user` / `user_id`
    const people = members.map((m) => m.user || m);
    const memberIds = new Set(people.map((p) => p.user_id ?? p.id));
    replace(membersArea, table(`Members of ${klass.name}`, ["Name", "Username", "Role", ""], people.map((p) => [
      p.display_name ?? "",
      p.username ?? "(account removed)",
      p.role ?? "",
      isTeacher(user)
        ? confirmButton("Remove", `Really remove ${p.username ?? "this member"}?`, async () => {
            try {
              await del(`/api/classes/${classId}/members/${p.user_id ?? p.id}`);
              replace(notice, `Removed ${p.username ?? "the member"} from ${klass.name}.`);
              await load();
            } catch (error) {
              replace(notice, describeError(error, "remove the member"));
            }
          }, { class: "secondary", "aria-label": `Remove ${p.username ?? "member"} from the class` })
        : "",
    ]), "No members yet."));
    if (isTeacher(user)) await drawAddForm(memberIds);
  }

  /** @param {Set<number>} memberIds */
  async function drawAddForm(memberIds) {
    let candidates;
    try {
      candidates = (await getAll("/api/users")).filter((u) => ["student", "observer"].includes(u.role) && !memberIds.has(u.id));
    } catch (error) {
      replace(addArea, h("p", { class: "alert", role: "alert" }, describeError(error, "load the students")));
      return;
    }
    const choice = select({ name: "user_id", required: true }, [["", "Choose a student…"], ...candidates.map((u) => /** @type {[number, string]} */ ([u.id, `${personName(u)}, ${u.role}`]))], "");
    const errors = alertBox();
    const form = /** @type {HTMLFormElement} */ (
      h("form", { class: "card", "aria-labelledby": "add-member" },
        h("h2", { id: "add-member" }, "Add a member"),
        candidates.length ? field("Student", choice) : h("p", null, "Every student of your school is already a member. ", h("a", { href: "#/students" }, "Create a student")),
        errors,
        h("button", { type: "submit", disabled: !candidates.length }, "Add to class"))
    );
    form.addEventListener("submit", (event) => {
      event.preventDefault();
      const userId = Number(/** @type {HTMLSelectElement} */ (choice).value);
      if (!userId) {
        replace(errors, "Choose a student to add.");
        return;
      }
      busy(form, async () => {
        try {
          await post(`/api/classes/${classId}/members`, { user_id: userId });
          const added = candidates.find((u) => u.id === userId);
          replace(notice, `Added ${added ? added.username : "the student"} to ${klass.name}.`);
          await load();
        } catch (error) {
          replace(errors, describeError(error, "add the member"));
        }
      });
    });
    replace(addArea, form);
  }

  /** Each student's results, where the server has them (GET /api/classes/{id}/results). */
  async function loadResults() {
    let answer;
    try {
      answer = await get(`/api/classes/${classId}/results`);
    } catch (error) {
      if (error instanceof ApiError && (error.missingEndpoint || error.status === 404)) {
        replace(resultsArea, h("p", { class: "empty" }, "No results yet. Each student's runs are listed on the ", h("a", { href: "#/runs" }, "runs page"), "."));
      } else {
        replace(resultsArea, h("p", { class: "alert", role: "alert" }, describeError(error, "load the results")));
      }
      return;
    }
    const rows = Array.isArray(answer) ? answer : answer?.items ?? [];
    const headings = rows.length ? Object.keys(rows[0]).filter((k) => !k.endsWith("_id") && k !== "id") : [];
    const show = (/** @type {any} */ v) => (v === null || v === undefined ? "" : typeof v === "object" ? JSON.stringify(v) : String(v));
    replace(resultsArea, table(`Results of ${klass.name}`, headings.map((k) => k.replace(/_/g, " ")), rows.map((row) => headings.map((k) => show(row[k]))), "No results yet."));
  }

  await load();
  if (isTeacher(user)) await loadResults();
}
