/** The pages of the teacher's desk and the admin pages, beside those of `roles.js`. */

import { isTeacher } from "../roles.js";

/** @param {{role: string}} user @returns {import("../roles.js").Link[]} */
export function deskLinks(user) {
  const links = [];
  if (isTeacher(user)) {
    links.push({ path: "overview", label: "Live", text: "Every active run at once: rover, driver, link, true pose on the yard's map; take one over." });
  }
  if (user.role === "admin") {
    links.push({ path: "admin", label: "Admin", text: "Schools, teachers, yards and rovers, with each rover's online status." });
  }
  return links;
}
