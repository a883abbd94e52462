/**
 * The team mission page (a run of a `teamsim` mission): each agent's occupancy and imaging
 * maps, the link graphs per channel with their rates, the progress plots as they grow, the
 * command form, the events and the link state (delays, windows, in flight), all live through
 * `/ws/runs/{id}`: `/teamsim/state` (TeamState) and `/marsyard/events` come down the run's
 * downlink, commands go up as `/teamsim/command`.
 */

import { describeError, post } from "../api.js";
import { confirmButton, h, replace, statusBox } from "../dom.js";
import { formatDateTime, formatDuration } from "../format.js";
import { isTeacher } from "../roles.js";
import { Rosbridge, socketUrl } from "../rosbridge.js";
import { eventsLog } from "../widgets/events.js";
import { linkStatePanel } from "../widgets/link-state.js";
import { commandForm } from "./command-form.js";
import { CHANNELS, linkGraphs } from "./graph.js";
import { commandList } from "./commands.js";
import { AGENT_COLOURS } from "./grids.js";
import { layeredMap } from "./layers.js";
import { linePlot } from "./plots.js";

const STYLESHEET = "/js/teamsim/teamsim.css";

function useStylesheet() {
  if (document.querySelector(`link[href="${STYLESHEET}"]`)) return;
  document.head.append(h("link", { rel: "stylesheet", href: STYLESHEET }));
}

/**
 * @param {{main: HTMLElement, user: any, run: any, mission: any, setTitle: (t: string) => void, crumbs: HTMLElement}} args
 */
export async function render({ main, user, run, mission, setTitle, crumbs }) {
  useStylesheet();
  const runId = run.id;
  setTitle(`Run ${runId}: ${mission.title}`);
  const active = run.status === "active";
  const mayCommand = active && (run.user_id === user.id || isTeacher(user));
  const notice = statusBox();
  const summary = h("p", { class: "teamsim-summary", role: "status", "aria-live": "off" },
    active ? "Waiting for the first state to come down the link…" : `The run is ${run.status.replace("_", " ")}: its simulation has stopped.`);

  const link = linkStatePanel({ mission, run });
  const events = eventsLog();
  const pool = commandList();
  const graphs = linkGraphs();
  const coverage = linePlot({ title: "Floor known, per agent", unit: "%", max: 100 });
  const imaged = linePlot({ title: "Floor imaged", unit: "%", max: 100 });
  const data = linePlot({ title: "Pictures at the base and processed", unit: "MB" });
  const linkCounts = linePlot({ title: "Links per channel", unit: "links" });
  const milestones = h("dl", { class: "facts teamsim-milestones" });

  /** @type {Rosbridge | null} */
  let socket = active ? new Rosbridge(socketUrl(run.ws_path || `/ws/runs/${runId}`), {
    onState(state, detail) {
      const words = {
        connecting: "Live link: connecting…",
        open: "Live link: connected.",
        closed: `Live link: lost (${detail}); reconnecting…`,
        failed: `Live link: not available (${detail}); retrying…`,
      };
      link.setSocketText(words[state]);
    },
    onStatus(msg) {
      if (msg.level === "error" || msg.level === "warning") events.add({ kind: `link ${msg.level}`, message: msg.msg });
      else if (msg.msg === "queued" && msg.message_id) link.sent(String(msg.message_id), "/teamsim/command", Number(msg.due) * 1000);
      pool.status(msg);
    },
  }, { statusLevel: "info" }) : null;

  let sentCount = 0;
  const form = commandForm({
    send: (msg) => {
      // the publish carries an id, so the link's answer (queued, or refused) names it
      const op = `teamsim-command:${(sentCount += 1)}`;
      const sent = socket ? socket.publish("/teamsim/command", "marsyard_msgs/TeamCommand", msg, op) : false;
      if (sent) pool.sent(op, msg);
      return sent;
    },
  });
  if (!mayCommand) form.setEnabled(false);
  const map = layeredMap({ onPick: (x, y) => { if (mayCommand) form.setGoto(x, y); } });

  let knownAgents = "";
  /** @param {any} state a TeamState message */
  function show(state) {
    const agents = /** @type {any[]} */ (state.agents ?? []);
    const names = agents.map((a) => `${a.name}:${a.kind}`).join(",");
    if (names !== knownAgents) {
      knownAgents = names;
      form.setAgents(agents);
    }
    map.draw(state);
    pool.update(state.base_pool ?? []);
    graphs.draw(state);
    const history = state.history ?? { t: [], agents: {}, team: {}, links: {} };
    const pct = (/** @type {number[]} */ values) => (values ?? []).map((v) => 100 * v);
    const colourOf = (/** @type {string} */ name) => AGENT_COLOURS[Math.max(0, agents.findIndex((a) => a.name === name)) % AGENT_COLOURS.length];
    coverage.draw(history.t, Object.entries(history.agents).map(([name, s]) => ({ name, colour: colourOf(name), values: pct(/** @type {any} */ (s).occupancy_known) })));
    imaged.draw(history.t, [
      { name: "team (truth)", colour: "#2c3e50", values: pct(history.team.imaged_truth) },
      ...Object.entries(history.agents).map(([name, s]) => ({ name, colour: colourOf(name), values: pct(/** @type {any} */ (s).imaged) })),
    ]);
    data.draw(history.t, [
      { name: "at the base", colour: "#1f5fbf", values: history.team.base_received_mb ?? [] },
      { name: "processed by the cloud", colour: "#16a085", values: history.team.cloud_processed_mb ?? [] },
    ]);
    linkCounts.draw(history.t, CHANNELS.map((c) => ({ name: c.label, colour: c.colour, values: history.links?.[c.key]?.edges ?? [] })));
    const metrics = state.progress?.metrics ?? {};
    const labels = {
      occupancy_grid_s: "Occupancy grid complete",
      imaging_complete_s: "Imaging complete",
      first_images_to_base_s: "First images at the base",
      all_images_to_base_s: "All images at the base",
      map_3d_complete_s: "3D map complete",
    };
    replace(milestones, Object.entries(labels).flatMap(([key, label]) => [
      h("dt", null, label), h("dd", null, metrics[key] == null ? "not yet" : `at ${formatDuration(metrics[key])}`),
    ]));
    const over = state.done ? ` · mission over: ${state.end_reason}` : "";
    const restarts = state.restarts ? ` · simulation restarted ${state.restarts}×` : "";
    summary.textContent = `Simulated time ${formatDuration(state.time_s)} (case ${state.case}, seed ${state.seed}, ${state.speed}× real time)${restarts}${over}`;
  }

  const actions = h("div", { class: "actions" },
    active && (isTeacher(user) || run.user_id === user.id)
      ? confirmButton("End run", "Really end this run?", async () => {
          try {
            await post(`/api/runs/${runId}/end`);
            replace(notice, "The run has ended; its simulation stops.");
            form.setEnabled(false);
          } catch (error) {
            replace(notice, describeError(error, "end the run"));
          }
        }, { class: "secondary" })
      : null);

  replace(main,
    crumbs,
    h("h1", null, `Run ${runId}: ${mission.title}`),
    h("p", { class: "lead" },
      `Team simulation · status: ${run.status.replace("_", " ")} · started ${formatDateTime(run.started_at)}`,
      run.ended_at ? ` · ended ${formatDateTime(run.ended_at)}` : "",
      mayCommand ? " · you command the base" : active ? " · you are watching" : ""),
    h("div", { class: "row center teamsim-top" }, actions, summary), notice,
    h("div", { class: "teamsim-layout" },
      h("div", { class: "column" }, map.element),
      h("div", { class: "column" }, h("section", { class: "panel" }, form.element), pool.element, link.element)),
    // the rest of the figures, one click away, so the map, the form and the pool fit a screen
    h("details", { class: "panel teamsim-more" },
      h("summary", null, "Link graphs, progress plots and events"),
      h("section", { "aria-labelledby": "teamsim-links-title" },
        h("h2", { id: "teamsim-links-title" }, "Link graphs"), graphs.element),
      h("section", { "aria-labelledby": "teamsim-progress-title" },
        h("h2", { id: "teamsim-progress-title" }, "Progress"),
        milestones,
        h("div", { class: "teamsim-plots" }, coverage.element, imaged.element, data.element, linkCounts.element)),
      events.element));

  const subscribe = (/** @type {string} */ topic, /** @type {string} */ type, /** @type {(m: any) => void} */ cb) =>
    socket ? socket.subscribe(topic, type, cb) : () => {};
  subscribe("/marsyard/link", "marsyard_msgs/LinkState", (msg) => link.update(msg));
  subscribe("/teamsim/state", "marsyard_msgs/TeamState", (msg) => {
    try {
      show(msg);
    } catch (error) {
      console.error(error);
      replace(notice, "A state message could not be shown.");
    }
  });
  subscribe("/marsyard/events", "marsyard_msgs/Event", (msg) => {
    events.add(msg);
    pool.event(msg);
  });
  if (!active) link.setSocketText(`Live link: closed (the run is ${run.status.replace("_", " ")}).`);
  socket?.connect();

  return () => {
    socket?.close();
    socket = null;
    link.destroy();
  };
}
