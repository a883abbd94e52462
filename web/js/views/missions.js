/** Missions: the list (a teacher's school's, a student's own), start a run, delete. */

import { ApiError, describeError, del, getAll, post } from "../api.js";
import { confirmButton, h, replace, statusBox, table } from "../dom.js";
import { formatDelay, formatDuration } from "../format.js";
import { isTeacher, mayOwnRovers } from "../roles.js";
import { describeWindow } from "../windows.js";

const KIND_WORDS = { teleop: "Drive (teleop)", script: "Scripts", teamsim: "Team simulation" };

/**
 * Start a run of a mission and open it; on 409 (the rover is busy) explain, and let a
 * teacher take the rover over.
 * @param {any} mission
 * @param {HTMLElement} notice
 * @param {import("../app.js").ViewContext} ctx
 * @param {boolean} [takeOver]
 */
export async function startRun(mission, notice, ctx, takeOver = false) {
  try {
    const run = await post(`/api/missions/${mission.id}/runs`, takeOver ? { take_over: true } : {});
    notice.classList.remove("alert");
    ctx.navigate(`#/runs/${run.id}`);
  } catch (error) {
    const text = describeError(error, `start a run of “${mission.title}”`);
    // a refusal is an error, said where the person looks (the notice takes focus)
    notice.classList.add("alert");
    notice.setAttribute("tabindex", "-1");
    const own = error instanceof ApiError && error.status === 409 ? await ownActiveRun(mission, ctx.user) : null;
    if (own) {
      replace(notice, `Could not start a new run of “${mission.title}”: your own run ${own.id} is still driving this rover. `,
        h("a", { href: `#/runs/${own.id}`, class: "button" }, `Open your run ${own.id}`));
    } else if (error instanceof ApiError && error.status === 409 && isTeacher(ctx.user) && !takeOver) {
      replace(notice, text, " ", h("button", { type: "button", class: "danger", onclick: () => startRun(mission, notice, ctx, true) }, `Take over the rover for “${mission.title}”`));
    } else {
      replace(notice, text);
    }
    notice.focus();
  }
}

/** The caller's own active run on the mission's rover, if that is what holds it. @param {any} mission @param {any} user */
async function ownActiveRun(mission, user) {
  try {
    const runs = await getAll("/api/runs?status=active");
    return runs.find((r) => r.user_id === user.id && r.rover_id === mission.rover_id) ?? null;
  } catch {
    return null;
  }
}

/** @param {import("../app.js").ViewContext} ctx */
export async function render(ctx) {
  const { main, user, setTitle } = ctx;
  const title = user.role === "student" ? "My missions" : "Missions";
  setTitle(title);
  const notice = statusBox();
  const listArea = h("div");
  replace(
    main,
    h("h1", null, title),
    mayOwnRovers(user) ? h("p", null, h("a", { href: "#/missions/new", class: "button" }, "New mission")) : null,
    notice,
    h("section", { "aria-label": "Mission list" }, listArea),
  );
  if (ctx.query.get("created")) replace(notice, "Mission created.");
  if (ctx.query.get("saved")) replace(notice, "Mission saved.");

  const load = async () => {
    let missions;
    try {
      missions = await getAll("/api/missions");
    } catch (error) {
      replace(listArea, h("p", { class: "alert", role: "alert" }, describeError(error, "load the missions")));
      return;
    }
    // names of yards (everyone may list them); the rovers' come with the missions
    const [yards, rovers] = await Promise.all([
      getAll("/api/yards").catch(() => []),
      mayOwnRovers(user) ? getAll("/api/rovers").catch(() => []) : Promise.resolve([]),
    ]);
    const yardName = (/** @type {number} */ id) => yards.find((y) => y.id === id)?.title ?? "a yard you cannot see";
    // the server names each mission's rover: one name, for everyone
    const roverName = (/** @type {any} */ m) => (m.rover_id == null ? "none (team simulation)" : m.rover_name ?? rovers.find((r) => r.id === m.rover_id)?.name ?? "a rover no longer registered");
    const mayStart = user.role !== "observer";
    const manages = (/** @type {any} */ m) => isTeacher(user) || (m.created_by_id === user.id && mayOwnRovers(user));
    const duplicate = async (/** @type {any} */ m) => {
      try {
        const copy = await post(`/api/missions/${m.id}/duplicate`);
        ctx.navigate(`#/missions/${copy.id}/edit`);
      } catch (error) {
        replace(notice, h("span", { class: "alert", role: "alert" }, describeError(error, `duplicate “${m.title}”`)));
      }
    };
    replace(listArea, table(title, ["Mission", "Kind", "Yard", "Rover", "Delay up / down", "Windows", ""], missions.map((m) => [
      h("span", null, h("strong", null, m.title), m.description ? h("span", { class: "hint block" }, m.description) : null),
      /** @type {Record<string, string>} */ (KIND_WORDS)[m.kind] || m.kind,
      yardName(m.yard_id),
      roverName(m),
      `${formatDelay(m.uplink_delay_s)} / ${formatDelay(m.downlink_delay_s)}`,
      windowsText(m.windows),
      h("span", { class: "actions" },
        mayStart ? h("button", { type: "button", "aria-label": `Start run of ${m.title}`, onclick: () => startRun(m, notice, ctx) }, "Start run") : null,
        manages(m) ? h("a", { class: "button secondary", href: `#/missions/${m.id}/edit`, "aria-label": `Edit ${m.title}` }, "Edit") : null,
        manages(m) ? h("button", { type: "button", class: "secondary", "aria-label": `Duplicate ${m.title}`, onclick: () => duplicate(m) }, "Duplicate") : null,
        manages(m)
          ? confirmButton("Delete", `Really delete “${m.title}”?`, async () => {
              try {
                await del(`/api/missions/${m.id}`);
                replace(notice, `Deleted “${m.title}”.`);
                await load();
              } catch (error) {
                replace(notice, describeError(error, "delete the mission"));
              }
            }, { class: "danger", "aria-label": `Delete ${m.title}` })
          : null),
    ]), user.role === "student" ? "No missions for your classes yet." : "No missions yet."));
  };
  await load();
}

/** @param {any} windows */
function windowsText(windows) {
  if (!windows || (!windows.up && !windows.down)) return "always open";
  return `up: ${describeWindow(windows.up, formatDuration)}; down: ${describeWindow(windows.down, formatDuration)}`;
}
