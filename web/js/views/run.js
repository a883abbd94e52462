/**
 * The run page: the link (delays, windows, messages in flight), the script editor and send,
 * drive buttons for teleop, the messages with their times, the events, the latest camera
 * picture, and the rover's path and pose on the yard map; live through `/ws/runs/{id}`.
 */

import { describeError, get, post } from "../api.js";
import { confirmButton, h, replace, statusBox } from "../dom.js";
import { formatDateTime } from "../format.js";
import { isTeacher } from "../roles.js";
import { Rosbridge, socketUrl } from "../rosbridge.js";
import { cameraView } from "../widgets/camera.js";
import { driveButtons } from "../widgets/drive.js";
import { eventsLog } from "../widgets/events.js";
import { linkStatePanel } from "../widgets/link-state.js";
import { messagesPanel } from "../widgets/messages.js";
import { objectivesPanel } from "../widgets/objectives.js";
import { scriptEditor } from "../widgets/script-editor.js";
import { yardMap } from "../widgets/yard-map.js";
import { stopButton } from "./runs.js";

const ROVER_CAMERAS = ["front"];

/** @param {import("../app.js").ViewContext} ctx */
export async function render({ main, user, params, setTitle }) {
  const runId = Number(params[0]);
  setTitle(`Run ${runId}`);
  const crumbs = h("p", { class: "crumbs" }, h("a", { href: "#/runs" }, user.role === "student" ? "My runs" : "Runs"), ` › Run ${runId}`);
  let run;
  try {
    run = await get(`/api/runs/${runId}`);
  } catch (error) {
    replace(main, crumbs, h("h1", null, `Run ${runId}`), h("p", { class: "alert", role: "alert" }, describeError(error, "load this run")));
    return;
  }
  const problems = h("div", { class: "alert", role: "alert" });
  /** @type {any} */
  let mission = null;
  /** @type {any} */
  let yard = null;
  try {
    mission = await get(`/api/missions/${run.mission_id}`);
  } catch (error) {
    problems.append(h("p", null, describeError(error, "load the mission")));
  }
  if (mission) {
    try {
      const answer = await get(`/api/yards/${mission.yard_id}`);
      yard = answer.map ?? answer.document ?? answer;
    } catch (error) {
      problems.append(h("p", null, describeError(error, "load the yard map")));
    }
  }
  mission = mission ?? { title: `mission ${run.mission_id}`, kind: "script", uplink_delay_s: null, downlink_delay_s: null, windows: null };
  if (mission.kind === "teamsim") return (await import("../teamsim/view.js")).render({ main, user, run, mission, setTitle, crumbs });
  setTitle(`Run ${runId}: ${mission.title}`);

  const active = run.status === "active";
  const driving = active && run.user_id === user.id;
  const notice = statusBox();
  const report = (/** @type {string} */ text) => replace(notice, text);
  const roverStatus = h("span");

  const link = linkStatePanel({ mission, run });
  const events = eventsLog();
  const messages = messagesPanel({ runId });
  const objectives = objectivesPanel({ runId });
  const map = yardMap({ yard });
  /** @type {Rosbridge | null} */
  let socket = active ? new Rosbridge(socketUrl(run.ws_path || `/ws/runs/${runId}`), {
    onState(state, detail) {
      const words = {
        connecting: "Live link: connecting…",
        open: "Live link: connected.",
        closed: `Live link: lost (${detail}); reconnecting…`,
        failed: `Live link: not available (${detail}). Showing the mission's settings; retrying…`,
      };
      link.setSocketText(words[state]);
    },
    onStatus(msg) {
      if (msg.level === "error" || msg.level === "warning") events.add({ kind: `link ${msg.level}`, text: msg.msg });
    },
  }) : null;
  const subscribe = (/** @type {string} */ topic, /** @type {string} */ type, /** @type {(m: any) => void} */ cb, options = {}) =>
    socket ? socket.subscribe(topic, type, cb, options) : () => {};

  const camera = cameraView({ names: [...ROVER_CAMERAS, ...(yard?.cameras ?? []).map((/** @type {any} */ c) => c.name)], subscribe });
  const widgets = [link, messages, objectives, camera];

  const right = [link.element, objectives.element];
  /** @type {HTMLElement[]} the driver's controls, made inert once the run is over */
  const controls = [];
  if (driving && mission.kind !== "teamsim") {
    const editor = scriptEditor({
      runId,
      storageKey: `marsyard.script.${run.mission_id}`,
      onSent(answer) {
        // no due time yet while the uplink window is closed: LinkState will tell
        if (answer?.due_at) link.sent(String(answer.message_id ?? "?"), "/marsyard/script", new Date(answer.due_at).getTime());
        messages.load();
      },
    });
    widgets.push(editor);
    controls.push(editor.element);
    right.push(editor.element);
  }
  if (driving && mission.kind === "teleop") {
    const drive = driveButtons({ publish: (topic, type, msg) => (socket ? socket.publish(topic, type, msg) : false) });
    widgets.push(drive);
    controls.push(drive.element);
    right.push(drive.element);
  }
  right.push(messages.element, events.element);

  const statusWord = h("span", null, run.status.replace("_", " "));
  const actions = h("div", { class: "actions" },
    active && isTeacher(user) ? stopButton(run, report, () => finish("stopped")) : null,
    active && (isTeacher(user) || run.user_id === user.id)
      ? confirmButton("End run", "Really end this run?", async () => {
          try {
            await post(`/api/runs/${runId}/end`);
            report("The run has ended.");
            finish("ended");
          } catch (error) {
            report(describeError(error, "end the run"));
          }
        }, { class: "secondary" })
      : null);

  /** The run is over: no more controls, no more live link. @param {string} status */
  const finish = (status) => {
    statusWord.textContent = status;
    actions.replaceChildren();
    socket?.close();
    socket = null;
    link.setSocketText(`Live link: closed (the run is ${status}).`);
    objectives.load(); // an ended run has every objective decided
    for (const element of controls) {
      element.setAttribute("inert", "");
      element.querySelectorAll("button, input, textarea, select").forEach((c) => /** @type {HTMLButtonElement} */ (c).disabled = true);
    }
  };

  replace(main,
    crumbs,
    h("h1", null, `Run ${runId}: ${mission.title}`),
    h("p", { class: "lead" },
      "Status: ", statusWord, ` · started ${formatDateTime(run.started_at)}`,
      run.ended_at ? ` · ended ${formatDateTime(run.ended_at)}` : "",
      driving ? " · you are driving" : active ? " · you are watching" : "",
      " ", roverStatus),
    actions, notice, problems,
    h("div", { class: "run-grid" },
      h("div", { class: "column" }, map.element, camera.element),
      h("div", { class: "column" }, right)));

  subscribe("/marsyard/link", "marsyard_msgs/LinkState", (msg) => link.update(msg));
  subscribe("/odom", "nav_msgs/Odometry", (msg) => map.addPose("odom", msg), { throttle_rate: 100 });
  subscribe("/localization/pose", "geometry_msgs/PoseWithCovarianceStamped", (msg) => map.addPose("loc", msg));
  subscribe("/marsyard/events", "marsyard_msgs/Event", (msg) => events.add(msg));
  subscribe("/marsyard/status", "marsyard_msgs/RoverStatus", (msg) => {
    const parts = [];
    if (typeof msg?.battery_percentage === "number") parts.push(`battery ${Math.round(msg.battery_percentage)}%`);
    if (msg?.health && msg.health !== "ok") parts.push(`${msg.health}${msg.health_message ? `: ${msg.health_message}` : ""}`);
    if (typeof msg?.localized === "boolean") parts.push(msg.localized ? "localized" : "not localized");
    replace(roverStatus, parts.length ? `· rover: ${parts.join(", ")}` : "");
  });
  if (!active) link.setSocketText(`Live link: closed (the run is ${run.status.replace("_", " ")}).`);
  socket?.connect();

  return () => {
    socket?.close();
    socket = null;
    widgets.forEach((w) => w.destroy());
  };
}
