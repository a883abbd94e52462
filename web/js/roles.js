/** What each role may do: the navigation links and the home page's list come from here. */

/** @typedef {{path: string, label: string, text: string}} Link */

/** @param {{role: string}} user */
export const isTeacher = (user) => user.role === "teacher" || user.role === "admin";

/** May register rovers and create missions: teachers, admins, and students a teacher allowed. @param {{role: string, may_own_rovers: boolean}} user */
export const mayOwnRovers = (user) => isTeacher(user) || (user.role === "student" && user.may_own_rovers);

/**
 * @param {{role: string, may_own_rovers: boolean}} user
 * @returns {Link[]}
 */
export function linksFor(user) {
  if (isTeacher(user)) {
    return [
      { path: "classes", label: "Classes", text: "Create classes and choose their members." },
      { path: "students", label: "Students", text: "Create student and observer accounts, reset passwords, allow own rovers." },
      { path: "rovers", label: "Rovers", text: "Register rovers and give each its token." },
      { path: "missions", label: "Missions", text: "Create missions: kind, yard, rover, delays, windows, classes." },
      { path: "runs", label: "Runs", text: "Watch the runs of your school, stop a rover in an emergency." },
    ];
  }
  if (user.role === "student") {
    const links = [
      { path: "missions", label: "My missions", text: "The missions of your classes: start a run." },
      { path: "runs", label: "My runs", text: "Your runs: open one to drive, send scripts and study what came back." },
    ];
    if (user.may_own_rovers) {
      links.push({ path: "rovers", label: "My rovers", text: "Register rovers of your own." });
    }
    return links;
  }
  return [
    { path: "missions", label: "Missions", text: "The missions you may watch." },
    { path: "runs", label: "Runs", text: "Follow their runs (read only)." },
  ];
}
