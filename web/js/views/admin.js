/** Admin: schools, their teachers, the yards and every rover with its online status. */

import { describeError, getAll, post } from "../api.js";
import { alertBox, busy, field, h, replace, select, statusBox, table } from "../dom.js";
import { formatDateTime } from "../format.js";
import { roverStatus } from "./rovers.js";
import { personName } from "./students.js";

/** @param {import("../app.js").ViewContext} ctx */
export async function render({ main, user, setTitle }) {
  setTitle("Admin");
  if (user.role !== "admin") {
    replace(main, h("h1", null, "Admin"), h("p", { class: "alert", role: "alert" }, "Only an administrator may open this page."));
    return;
  }
  const notice = statusBox();
  const schoolsArea = h("div");
  const teachersArea = h("div");
  const yardsArea = h("div");
  const roversArea = h("div");
  const section = (/** @type {string} */ id, /** @type {string} */ title, /** @type {HTMLElement[]} */ ...parts) =>
    h("section", { "aria-labelledby": id }, h("h2", { id }, title), ...parts);

  // --- a new school ---
  const schoolName = h("input", { name: "school-name", required: true, autocomplete: "off" });
  const schoolErrors = alertBox();
  const schoolForm = /** @type {HTMLFormElement} */ (h("form", { class: "card" }, field("School name", schoolName), schoolErrors, h("button", { type: "submit" }, "Create school")));
  schoolForm.addEventListener("submit", (event) => {
    event.preventDefault();
    busy(schoolForm, async () => {
      replace(schoolErrors);
      try {
        const school = await post("/api/schools", { name: /** @type {HTMLInputElement} */ (schoolName).value.trim() });
        schoolForm.reset();
        replace(notice, `Created the school ${school.name}.`);
        await load();
      } catch (error) {
        replace(schoolErrors, describeError(error, "create the school"));
      }
    });
  });

  // --- a new teacher ---
  const teacherSchool = h("select", { name: "teacher-school" });
  const teacherUsername = h("input", { name: "teacher-username", required: true, autocomplete: "off" });
  const teacherName = h("input", { name: "teacher-name", autocomplete: "off" });
  const teacherPassword = h("input", { name: "teacher-password", type: "password", required: true, autocomplete: "new-password" });
  const teacherErrors = alertBox();
  const teacherForm = /** @type {HTMLFormElement} */ (h("form", { class: "card" },
    h("div", { class: "row" },
      field("Teacher's school", teacherSchool),
      field("Teacher's username", teacherUsername),
      field("Teacher's display name", teacherName),
      field("Teacher's password", teacherPassword, "at least 8 characters")),
    teacherErrors,
    h("button", { type: "submit" }, "Create teacher")));
  teacherForm.addEventListener("submit", (event) => {
    event.preventDefault();
    const value = (/** @type {HTMLElement} */ el) => /** @type {HTMLInputElement} */ (el).value;
    busy(teacherForm, async () => {
      replace(teacherErrors);
      try {
        const teacher = await post("/api/users", {
          username: value(teacherUsername).trim(),
          display_name: value(teacherName).trim() || null,
          password: value(teacherPassword),
          role: "teacher",
          school_id: Number(value(teacherSchool)),
        });
        teacherForm.reset();
        replace(notice, `Created the teacher ${personName(teacher)}.`);
        await load();
      } catch (error) {
        replace(teacherErrors, describeError(error, "create the teacher"));
      }
    });
  });

  replace(main,
    h("h1", null, "Admin"),
    notice,
    section("admin-schools", "Schools", schoolsArea, schoolForm),
    section("admin-teachers", "Teachers", teachersArea, teacherForm),
    section("admin-yards", "Yards", yardsArea),
    section("admin-rovers", "Rovers", roversArea));

  async function load() {
    let schools, users, yards, rovers;
    try {
      [schools, users, yards, rovers] = await Promise.all([getAll("/api/schools"), getAll("/api/users"), getAll("/api/yards"), getAll("/api/rovers")]);
    } catch (error) {
      replace(notice, h("span", { class: "alert", role: "alert" }, describeError(error, "load the admin pages")));
      return;
    }
    const schoolName = (/** @type {number | null} */ id) => (id === null ? "every school" : schools.find((s) => s.id === id)?.name ?? "a school no longer listed");
    const chosen = /** @type {HTMLSelectElement} */ (teacherSchool).value;
    replace(teacherSchool, [...select({}, schools.map((s) => [s.id, s.name]), chosen || schools[0]?.id).childNodes]);
    const count = (/** @type {number} */ schoolId, /** @type {string} */ role) => users.filter((u) => u.school_id === schoolId && u.role === role).length;
    replace(schoolsArea, table("Schools", ["School", "Teachers", "Students", "Rovers", "Created"], schools.map((s) => [
      s.name, count(s.id, "teacher"), count(s.id, "student"), rovers.filter((r) => r.school_id === s.id).length, formatDateTime(s.created_at),
    ]), "No schools yet."));
    const teachers = users.filter((u) => u.role === "teacher" || u.role === "admin");
    replace(teachersArea, table("Teachers and administrators", ["Name", "Role", "School", "Active"], teachers.map((t) => [
      personName(t), t.role === "admin" ? "administrator" : "teacher", schoolName(t.school_id), t.is_active ? "yes" : "no",
    ]), "No teachers yet."));
    replace(yardsArea, table("Yards", ["Yard", "Name", "Kind", "Size", "School"], yards.map((y) => [
      y.title, y.name, y.kind, y.map?.size ? `${y.map.size[0]} × ${y.map.size[1]} m` : "", schoolName(y.school_id),
    ]), "No yards."));
    const yardTitle = (/** @type {number} */ id) => yards.find((y) => y.id === id)?.title ?? "a yard no longer listed";
    replace(roversArea, table("Every rover", ["Rover", "School", "Yard", "Status"], rovers.map((r) => [
      r.name, schoolName(r.school_id), yardTitle(r.yard_id), roverStatus(r),
    ]), "No rovers registered yet."));
  }
  await load();
  const timer = window.setInterval(() => {
    if (!main.contains(document.activeElement) || document.activeElement === main.querySelector("h1")) load();
  }, 10000);
  return () => window.clearInterval(timer);
}
