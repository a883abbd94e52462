/** Runs: the visible runs, open one; a teacher's emergency stop; end a run. */

import { describeError, getAll, post } from "../api.js";
import { confirmButton, h, replace, statusBox, table } from "../dom.js";
import { formatDateTime } from "../format.js";
import { isTeacher } from "../roles.js";

/** @type {Record<string, string>} */
export const STATUS_WORDS = { active: "active", ended: "ended", taken_over: "taken over", stopped: "stopped (emergency)" };

/**
 * The emergency stop: bypasses the delay line, stops the rover now, and is logged. One
 * deliberate press does it (no confirm step: in an emergency a second question costs time);
 * the button is large and red, and it cannot be pressed twice while the stop is on its way.
 * @param {any} run
 * @param {(text: string, bad?: boolean) => void} report
 * @param {() => void} [after] called once the stop is accepted (to show the run stopped)
 */
export function stopButton(run, report, after) {
  const button = /** @type {HTMLButtonElement} */ (h("button", { type: "button", class: "danger stop", "aria-label": `Emergency stop run ${run.id}` }, "Emergency stop"));
  button.addEventListener("click", async () => {
    button.disabled = true;
    button.textContent = "Stopping…";
    try {
      await post(`/api/runs/${run.id}/stop`);
      report(`Emergency stop sent to run ${run.id}: it bypasses the delay.`);
      button.textContent = "Stopped";
      after?.();
    } catch (error) {
      report(describeError(error, "stop the rover"), true);
      button.disabled = false;
      button.textContent = "Emergency stop";
    }
  });
  return button;
}

/** @param {import("../app.js").ViewContext} ctx */
export async function render({ main, user, setTitle }) {
  const title = user.role === "student" ? "My runs" : "Runs";
  setTitle(title);
  const notice = statusBox();
  const listArea = h("div");
  replace(main, h("h1", null, title), notice, h("section", { "aria-label": "Run list" }, listArea));
  const report = (/** @type {string} */ text, bad = false) => (replace(notice, text), notice.classList.toggle("alert", bad));

  const load = async () => {
    let runs;
    try {
      runs = await getAll("/api/runs");
    } catch (error) {
      replace(listArea, h("p", { class: "alert", role: "alert" }, describeError(error, "load the runs")));
      return;
    }
    const missions = await getAll("/api/missions").catch(() => []);
    const missionTitle = (/** @type {number} */ id) => missions.find((m) => m.id === id)?.title ?? `mission ${id}`;
    // the server names the driver and the rover of every run: one name, for everyone
    const driverName = (/** @type {any} */ run) => run.driver_name ?? "someone";
    runs.sort((a, b) => (a.status === "active" ? 0 : 1) - (b.status === "active" ? 0 : 1) || b.id - a.id);
    replace(listArea, table(title, ["Run", "Mission", "Rover", "Driver", "Status", "Started", "Ended", ""], runs.map((run) => [
      h("a", { href: `#/runs/${run.id}` }, `Run ${run.id}`),
      missionTitle(run.mission_id),
      run.rover_name ?? "none (team simulation)",
      driverName(run),
      STATUS_WORDS[run.status] || run.status,
      formatDateTime(run.started_at),
      run.ended_at ? formatDateTime(run.ended_at) : "–",
      h("span", { class: "actions" },
        run.status === "active" && isTeacher(user) ? stopButton(run, report, load) : null,
        run.status === "active" && (isTeacher(user) || run.user_id === user.id)
          ? confirmButton("End run", `Really end run ${run.id}?`, async () => {
              try {
                await post(`/api/runs/${run.id}/end`);
                report(`Run ${run.id} ended.`);
                await load();
              } catch (error) {
                report(describeError(error, "end the run"), true);
              }
            }, { class: "secondary", "aria-label": `End run ${run.id}` })
          : null),
    ]), "No runs yet."));
  };
  await load();
}
