/** Home: what this user's role may do, as links. */

import { h, replace } from "../dom.js";
import { linksFor } from "../roles.js";
import { deskLinks } from "./desk-links.js";

const ROLE_WORDS = {
  admin: "You are an administrator: you manage every school's classes, people, rovers and missions.",
  teacher: "You are a teacher: you manage your school's classes, students, rovers and missions.",
  student: "You are a student: start runs on the missions of your classes and operate the rover.",
  observer: "You are an observer: you may watch the missions and runs you were invited to.",
};

/** @param {import("../app.js").ViewContext} ctx */
export function render({ main, user, setTitle }) {
  setTitle("Home");
  replace(
    main,
    h("h1", null, `Welcome, ${user.display_name || user.username}`),
    h("p", { class: "lead" }, /** @type {Record<string, string>} */ (ROLE_WORDS)[user.role] || ""),
    h(
      "section",
      { "aria-labelledby": "home-can" },
      h("h2", { id: "home-can" }, "What you can do"),
      h(
        "ul",
        { class: "cards" },
        [...linksFor(user), ...deskLinks(user)].map((link) => h("li", { class: "card" }, h("h3", null, h("a", { href: `#/${link.path}` }, link.label)), h("p", null, link.text))),
      ),
    ),
  );
}
