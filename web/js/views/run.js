/**
 * The run page, the console: map, camera and drive pad together; the link (delays, windows,
 * messages in flight), the script editor with its preview, the messages with their times, the
 * events, topics and plots; live through `/ws/runs/{id}`. The page is drawn first from the
 * server's record of the run (its messages and events), so a reload loses nothing, and an
 * ended run shows its results and a replay.
 */

import { describeError, get, post } from "../api.js";
import { confirmButton, h, replace, statusBox } from "../dom.js";
import { formatClock, formatDateTime } from "../format.js";
import { isTeacher } from "../roles.js";
import { loadRunData } from "../console/run-data.js";
import { picturesFeed } from "../console/pictures.js";
import { watchRunStatus } from "../console/run-status.js";
import { cameraView } from "../widgets/camera.js";
import { driveButtons } from "../widgets/drive.js";
import { eventsLog } from "../widgets/events.js";
import { linkStatePanel } from "../widgets/link-state.js";
import { messagesPanel } from "../widgets/messages.js";
import { objectivesPanel } from "../widgets/objectives.js";
import { plotsPanel } from "../widgets/plots.js";
import { scriptEditor } from "../widgets/script-editor.js";
import { topicsPanel } from "../widgets/topics.js";
import { poseOf, yardMap } from "../widgets/yard-map.js";
import { STATUS_WORDS, stopButton } from "./runs.js";

const ROVER_CAMERAS = ["front"];
const TRUTH_TOPIC = "/sim/ground_truth";

/** @param {import("../app.js").ViewContext} ctx */
export async function render({ main, user, params, setTitle, prefetched }) {
  const runId = Number(params[0]);
  setTitle(`Run ${runId}`);
  const crumbs = h("p", { class: "crumbs" }, h("a", { href: "#/runs" }, user.role === "student" ? "My runs" : "Runs"), ` › Run ${runId}`);
  // asked for while this module loaded (the router's prefetch), or now
  const data = prefetched ?? loadRunData(runId);
  let run;
  try {
    run = await data.run;
  } catch (error) {
    replace(main, crumbs, h("h1", null, `Run ${runId}`), h("p", { class: "alert", role: "alert" }, describeError(error, "load this run")));
    return;
  }
  const problems = h("div", { class: "alert", role: "alert" });
  /** @type {any} */
  let mission = null;
  /** @type {any} */
  let yard = null;
  const failed = (/** @type {string} */ doing) => (/** @type {unknown} */ error) => (problems.append(h("p", null, describeError(error, doing))), null);
  const [missionAnswer, yardAnswer, record] = await Promise.all([
    data.mission.catch(failed("load the mission")),
    // a yard that failed because its mission did is told once, as the mission
    data.yard.catch((/** @type {unknown} */ error) => data.mission.then(() => failed("load the yard map")(error), () => null)),
    data.record.catch(failed("load the run's record")),
  ]);
  mission = missionAnswer;
  if (yardAnswer) yard = yardAnswer.map ?? yardAnswer.document ?? yardAnswer;
  mission = mission ?? { title: `mission ${run.mission_id}`, kind: "script", uplink_delay_s: null, downlink_delay_s: null, windows: null };
  if (mission.kind === "teamsim") data.abandon();
  if (mission.kind === "teamsim") return (await import("../teamsim/view.js")).render({ main, user, run, mission, setTitle, crumbs });
  setTitle(`Run ${runId}: ${mission.title}`);

  let active = run.status === "active";
  const teacher = isTeacher(user);
  const driving = active && run.user_id === user.id;
  const notice = statusBox();
  const report = (/** @type {string} */ text, bad = false) => (replace(notice, text), notice.classList.toggle("alert", bad));
  // what stops the person from acting, shown above the map, camera and pad: link loss, a stop
  const banner = h("div", { class: "console-banner", role: "alert", id: "console-banner" });
  const linkNotice = h("p", { class: "link-notice", hidden: true });
  const roverStatus = h("span");

  /** @type {import("../rosbridge.js").Rosbridge | null} opened while the page loaded */
  let socket = active ? await data.socket : null;
  const socketHooks = {
    onState(/** @type {import("../rosbridge.js").LinkSocketState} */ state, /** @type {string} */ detail) {
      const words = {
        connecting: "Live link: connecting…",
        open: "Live link: connected.",
        closed: `Live link: lost (${detail}); reconnecting…`,
        failed: `Live link: not available (${detail}); retrying…`,
      };
      link.setSocketText(words[state]);
      const down = state === "closed" || state === "failed";
      if (state === "open") {
        // notices that were true while it was down are not true now
        linkNotice.hidden = true;
        replace(linkNotice);
        if (banner.classList.contains("lost")) (replace(banner), (banner.className = "console-banner"));
        if (active) drive?.setEnabled(true);
        // the true pose only where the server offers it (teachers; simulated rovers)
        topics.refreshList().then((names) => teacher && names.includes(TRUTH_TOPIC) && watchTruth());
      } else if (down && active) {
        replace(banner, `Live link lost (${detail}): reconnecting… Driving is off until it is back; a script can still be sent.`);
        banner.className = "console-banner lost";
        drive?.setEnabled(false, "The live link is down: the drive buttons are off until it is back.");
      }
    },
    onStatus(/** @type {any} */ msg) {
      if (msg.level !== "error" && msg.level !== "warning") return;
      linkNotice.hidden = false;
      replace(linkNotice, `The link says: ${msg.msg}`);
      events.add({ kind: `link ${msg.level}`, message: msg.msg });
    },
  };
  const subscribe = (/** @type {string} */ topic, /** @type {string} */ type, /** @type {(m: any, f?: any) => void} */ cb, options = {}) =>
    socket ? socket.subscribe(topic, type, cb, options) : () => {};

  const link = linkStatePanel({ mission, run });
  const events = eventsLog();
  const messages = messagesPanel({ runId, live: active });
  const objectives = objectivesPanel({ runId });
  /** @type {ReturnType<typeof scriptEditor> | null} */
  let editor = null;
  const map = yardMap({ yard, onPick: driving ? (x, y) => editor?.addLine(`goto ${x.toFixed(2)} ${y.toFixed(2)}`) : undefined });
  const cameraNames = [...ROVER_CAMERAS, ...(yard?.cameras ?? []).map((/** @type {any} */ c) => c.name)];
  const camera = cameraView({ names: cameraNames, subscribe });
  const pictures = picturesFeed({ runId, show: camera.addPicture });
  const plots = plotsPanel({ truth: teacher });
  const topics = topicsPanel({
    stats: () => socket?.stats ?? null,
    listTopics: () => (socket ? /** @type {Promise<any>} */ (socket.callService("/rosapi/topics", {})) : Promise.reject(new Error("no link"))),
    watch: (topic, type) => subscribe(topic, type, () => {}),
  });
  /** @type {{destroy: () => void}[]} */
  const widgets = [link, messages, objectives, camera, pictures, map, topics];

  /** @type {HTMLElement[]} the driver's controls, made inert once the run is over */
  const controls = [];
  const controlsColumn = [];
  if (driving) {
    editor = scriptEditor({
      runId,
      storageKey: `marsyard.script.${run.mission_id}`,
      onSent(answer) {
        // no due time yet while the uplink window is closed: LinkState will tell
        if (answer?.due_at) link.sent(String(answer.message_id ?? "?"), "/marsyard/script", new Date(answer.due_at).getTime());
        map.setGhost(null);
        messages.load();
      },
      onPreview: (answer) => map.setGhost(answer ? { points: answer.points, problem: answer.first_problem } : null),
      startPose: () => map.lastPose(),
    });
    widgets.push(editor);
    controls.push(editor.element);
  }
  /** @type {ReturnType<typeof driveButtons> | null} */
  let drive = null;
  if (driving && mission.kind === "teleop") {
    drive = driveButtons({ publish: (topic, type, msg) => (socket ? socket.publish(topic, type, msg) : false) });
    drive.setEnabled(false, "Waiting for the live link…");
    widgets.push(drive);
    controls.push(drive.element);
    controlsColumn.push(drive.element);
  }
  if (editor) controlsColumn.push(editor.element);

  const statusWord = h("span", { id: "run-status" }, STATUS_WORDS[run.status] ?? run.status);
  const actions = h("div", { class: "actions" },
    active && teacher ? stopButton(run, (text, bad) => report(text, bad), () => finish("stopped", new Date().toISOString(), true)) : null,
    active && (teacher || run.user_id === user.id)
      ? confirmButton("End run", "Really end this run?", async () => {
          try {
            const ended = await post(`/api/runs/${runId}/end`);
            report("The run has ended.");
            finish("ended", ended?.ended_at);
          } catch (error) {
            report(describeError(error, "end the run"), true);
          }
        }, { class: "secondary" })
      : null);

  const resultsArea = h("div", { class: "results-area" });
  /** @type {{destroy: () => void} | null} */
  let results = null;
  async function showResults(/** @type {any} */ given) {
    const data = given ?? (await get(`/api/runs/${runId}/record`).catch(() => null));
    if (!data) return;
    const { resultsPanel } = await import("../console/results.js");
    results?.destroy();
    results = resultsPanel({ runId, record: data, map });
    replace(resultsArea, results.element);
  }

  /** @type {() => void} */
  let stopWatching = () => {};
  let closeTimer = 0;
  /**
   * The run is over: controls off, the clock stopped; the live link stays open, so what is
   * still on its way down arrives. @param {string} status @param {any} endedAt @param {boolean} [byMe]
   */
  const finish = (status, endedAt, byMe = false) => {
    if (!active) return;
    active = false;
    stopWatching();
    statusWord.textContent = STATUS_WORDS[status] ?? status;
    actions.replaceChildren();
    link.ended(endedAt ?? Date.now());
    for (const element of controls) {
      element.setAttribute("inert", "");
      element.querySelectorAll("button, input, textarea, select").forEach((c) => /** @type {HTMLButtonElement} */ (c).disabled = true);
    }
    drive?.setEnabled(false, `The run is ${STATUS_WORDS[status] ?? status}: driving is over.`);
    const when = formatClock(endedAt ? new Date(endedAt) : new Date());
    replace(banner, status === "stopped"
      ? `Emergency stop at ${when}: ${byMe ? "you stopped" : "a teacher stopped"} the rover. What was already on its way down still arrives here.`
      : `The run is ${STATUS_WORDS[status] ?? status} (at ${when}). What was already on its way down still arrives here.`);
    banner.className = `console-banner ${status === "stopped" ? "stopped" : "over"}`;
    objectives.load(); // the server decides every objective still pending when a run ends
    if (socket) {
      link.setSocketText(`Live link: open for what is still on its way (the run is ${STATUS_WORDS[status] ?? status}).`);
      // what was sent before the end arrives within one downlink delay (a closed window: the
      // record shows it later); then the link closes
      const lingerMs = (Number(mission.downlink_delay_s) || 0) * 1000 + 10000;
      closeTimer = window.setTimeout(() => {
        socket?.close();
        socket = null;
        link.setSocketText(`Live link: closed (the run is ${STATUS_WORDS[status] ?? status}).`);
      }, lingerMs);
    }
    // the record has what came in before the end; what is still in flight arrives live
    window.setTimeout(() => showResults(null), 1500);
  };

  const head = h("div", { class: "console-head" },
    h("h1", null, `Run ${runId}: ${mission.title}`),
    h("p", { class: "lead" },
      "Status: ", statusWord, ` · started ${formatDateTime(run.started_at)}`,
      run.ended_at ? ` · ended ${formatDateTime(run.ended_at)}` : "",
      run.rover_name ? ` · rover ${run.rover_name}` : "",
      driving ? " · you are driving" : run.driver_name ? ` · driven by ${run.driver_name}` : "",
      active && !driving ? " · you are watching" : "",
      " ", roverStatus),
    actions);
  replace(main,
    crumbs, head, notice, problems, banner, linkNotice,
    h("div", { class: "console", id: "console" },
      h("div", { class: "console-map" }, map.element),
      h("div", { class: "console-camera" }, camera.element, ...controlsColumn),
      h("div", { class: "console-side" }, link.element, objectives.element, messages.element, events.element),
      // live panels: an ended run has no live topics to plot or list
      active ? h("div", { class: "console-more" }, plots.element, topics.element) : null),
    resultsArea);
  main.classList.add("console-page");
  map.attach();

  // the record first: the path, the last known pose and the events this tab did not see
  if (record) {
    map.setRecordPath(record.path ?? []);
    map.setTrack(record.track ?? {});
    events.addMany((record.events ?? []).map((/** @type {any} */ event) => ({ event, id: event.message_id, at: event.at })));
    pictures.seed(record.pictures ?? []);
  }
  if (!active) {
    link.setSocketText(`Live link: closed (the run is ${STATUS_WORDS[run.status] ?? run.status}).`);
    if (run.status === "stopped") (replace(banner, `Emergency stop at ${formatClock(run.ended_at)}: a teacher stopped the rover.`), (banner.className = "console-banner stopped"));
    if (record) await showResults(record);
  } else {
    // a stop or an end by someone else shows at once, not after a reload
    stopWatching = watchRunStatus(runId, (fresh) => finish(fresh.status, fresh.ended_at));
  }

  subscribe("/marsyard/link", "marsyard_msgs/LinkState", (msg) => link.update(msg));
  subscribe("/odom", "nav_msgs/Odometry", (msg) => {
    map.addPose("odom", msg);
    plots.odometry(msg, poseOf(msg));
  }, { throttle_rate: 100 });
  subscribe("/localization/pose", "geometry_msgs/PoseWithCovarianceStamped", (msg) => {
    // a localization without a fix (yet) is not plotted: the map says so and keeps the last one
    if (map.addPose("loc", msg)) plots.localized(poseOf(msg));
  });
  let truthWatched = false;
  function watchTruth() {
    if (truthWatched) return;
    truthWatched = true;
    subscribe(TRUTH_TOPIC, "geometry_msgs/PoseStamped", (msg) => {
      map.addPose("truth", msg);
      plots.truth(poseOf(msg));
    }, { throttle_rate: 100 });
  }
  subscribe("/marsyard/events", "marsyard_msgs/Event", (msg, frame) => {
    events.add(msg, { id: frame?.id });
    if (msg?.kind === "capture") pictures.captured(msg);
  });
  subscribe("/marsyard/status", "marsyard_msgs/RoverStatus", (msg) => {
    const parts = [];
    if (typeof msg?.battery_percentage === "number") parts.push(`battery ${Math.round(msg.battery_percentage)}%`);
    if (msg?.health && msg.health !== "ok") parts.push(`${msg.health}${msg.health_message ? `: ${msg.health_message}` : ""}`);
    if (typeof msg?.localized === "boolean") parts.push(msg.localized ? "localized" : "not localized");
    replace(roverStatus, parts.length ? `· rover: ${parts.join(", ")}` : "");
  });
  // the link has been connecting since the page began to load: its state so far shows now
  socket?.setHooks(socketHooks);
  data.release?.();

  return () => {
    stopWatching();
    window.clearTimeout(closeTimer);
    socket?.close();
    socket = null;
    results?.destroy();
    main.classList.remove("console-page");
    widgets.forEach((w) => w.destroy());
  };
}
