/**
 * The live overview: every active run of the school on one page, with its rover, driver,
 * link state and pose on the yard's map. The true pose (`/sim/ground_truth`, teachers only)
 * is drawn where the rover reports it; otherwise its odometry, and the page says which.
 * A teacher opens a run or takes the rover over from here.
 */

import { ApiError, describeError, getAll, post } from "../api.js";
import { confirmButton, h, replace, statusBox, table } from "../dom.js";
import { Rosbridge, socketUrl } from "../rosbridge.js";
import { personName } from "./students.js";

const MAX_WATCHED = 12; // one websocket per run: a page watches at most this many
const COLOURS = ["#1864ab", "#c2255c", "#2b8a3e", "#e67700", "#5f3dc4", "#0b7285", "#862e9c", "#495057"];

/** Yaw [rad] of a quaternion. @param {any} q */
function yaw(q) {
  if (!q) return 0;
  return Math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z));
}

/** @param {import("../app.js").ViewContext} ctx */
export async function render(ctx) {
  const { main, setTitle } = ctx;
  setTitle("Live runs");
  const notice = statusBox();
  const tableArea = h("div");
  // one map per yard with an active run: a rover is drawn on its own yard's map only
  const mapsArea = h("div", { class: "overview-maps" });
  /** @type {Map<number, {section: HTMLElement, canvas: HTMLCanvasElement, legend: HTMLElement}>} */
  const maps = new Map();
  replace(main,
    h("h1", null, "Live runs"),
    notice,
    h("div", { class: "overview" },
      mapsArea,
      h("section", { "aria-label": "Active runs" }, tableArea)));

  /** The map of a yard, made once. @param {any} yard */
  function mapOf(yard) {
    let map = maps.get(yard.id);
    if (!map) {
      const canvas = /** @type {HTMLCanvasElement} */ (h("canvas", { class: "overview-map", width: 600, height: 600, role: "img", "aria-label": `Map of ${yard.title} with its active rovers` }));
      const legend = h("ul", { class: "legend plain" });
      const title = h("h2", { id: `overview-map-${yard.id}` }, `Yard map: ${yard.title}`);
      map = { section: h("section", { "aria-labelledby": title.id }, title, canvas, legend), canvas, legend };
      maps.set(yard.id, map);
    }
    return map;
  }

  /** @type {Map<number, {bridge: Rosbridge, socket: string, up: boolean | null, down: boolean | null, pose: {x: number, y: number, theta: number} | null, source: string}>} */
  const live = new Map();
  /** @type {any[]} */ let runs = [];
  /** @type {any[]} */ let yards = [];
  /** @type {any[]} */ let missions = [];
  /** @type {any[]} */ let rovers = [];
  /** @type {any[]} */ let people = [];
  let drawPending = false;

  async function load() {
    try {
      runs = await getAll("/api/runs?status=active", 500);
      // the names are read again only when a run names something not yet known
      const unknown = runs.some((r) => !missions.some((m) => m.id === r.mission_id) || (r.rover_id && !rovers.some((v) => v.id === r.rover_id)) || !people.some((p) => p.id === r.user_id));
      if (unknown || !yards.length) {
        [yards, missions, rovers, people] = await Promise.all([getAll("/api/yards"), getAll("/api/missions"), getAll("/api/rovers"), getAll("/api/users")]);
      }
    } catch (error) {
      replace(notice, h("span", { class: "alert", role: "alert" }, describeError(error, "load the active runs")));
      return;
    }
    for (const [id, entry] of live) {
      if (!runs.some((r) => r.id === id)) {
        entry.bridge.close();
        live.delete(id);
      }
    }
    for (const run of runs.slice(0, MAX_WATCHED)) if (!live.has(run.id)) watch(run);
    if (runs.length > MAX_WATCHED) replace(notice, `${runs.length} runs are active; the first ${MAX_WATCHED} are watched live.`);
    draw();
  }

  /** @param {any} run */
  function watch(run) {
    const entry = { bridge: new Rosbridge(socketUrl(run.ws_path), {
      onState: (/** @type {string} */ state) => { entry.socket = state; scheduleDraw(); },
    }), socket: "connecting", up: /** @type {boolean | null} */ (null), down: /** @type {boolean | null} */ (null), pose: /** @type {any} */ (null), source: "" };
    live.set(run.id, entry);
    entry.bridge.subscribe("/marsyard/link", "marsyard_msgs/LinkState", (msg) => {
      entry.up = Boolean(msg.uplink?.open);
      entry.down = Boolean(msg.downlink?.open);
      scheduleDraw();
    });
    const poseFrom = (/** @type {string} */ source) => (/** @type {any} */ msg) => {
      if (source === "odometry" && entry.source === "true pose") return; // the truth wins
      const pose = msg.pose?.pose ?? msg.pose;
      if (!pose?.position) return;
      entry.pose = { x: pose.position.x, y: pose.position.y, theta: yaw(pose.orientation) };
      entry.source = source;
      scheduleDraw();
    };
    entry.bridge.subscribe("/sim/ground_truth", "geometry_msgs/PoseStamped", poseFrom("true pose"));
    entry.bridge.subscribe("/odom", "nav_msgs/Odometry", poseFrom("odometry"));
    entry.bridge.connect();
  }

  function scheduleDraw() {
    if (drawPending) return;
    drawPending = true;
    requestAnimationFrame(() => {
      drawPending = false;
      draw();
    });
  }

  const missionOf = (/** @type {any} */ run) => missions.find((m) => m.id === run.mission_id);
  const roverName = (/** @type {any} */ run) => run.rover_name ?? rovers.find((r) => r.id === run.rover_id)?.name ?? (run.rover_id ? "a rover of another school" : "none (team simulation)");
  // the server names every run's driver: the same name as on the runs and run pages
  const driverName = (/** @type {any} */ run) => {
    if (run.driver_name) return run.driver_name;
    const person = people.find((p) => p.id === run.user_id);
    return person ? personName(person) : "someone of another school";
  };

  function linkWords(/** @type {any} */ entry) {
    if (!entry) return h("span", { class: "offline" }, "not watched");
    if (entry.socket !== "open") return h("span", { class: "link-down" }, `page link ${entry.socket}`);
    if (entry.up === null) return h("span", { class: "offline" }, "waiting for the link");
    return h("span", null,
      h("span", { class: entry.up ? "link-up" : "link-down" }, `up ${entry.up ? "open" : "closed"}`), ", ",
      h("span", { class: entry.down ? "link-up" : "link-down" }, `down ${entry.down ? "open" : "closed"}`));
  }

  const yardOfRun = (/** @type {any} */ run) => yards.find((y) => y.id === missionOf(run)?.yard_id);

  function draw() {
    const watched = runs.slice(0, MAX_WATCHED);
    const shown = [...new Set(watched.map(yardOfRun).filter(Boolean))];
    // no run yet: the school's first yard, empty
    if (!shown.length && yards.length) shown.push(yards.find((y) => y.name === "mini") ?? yards[0]);
    for (const [id, map] of maps) if (!shown.some((y) => y.id === id)) (map.section.remove(), maps.delete(id));
    replace(mapsArea, ...shown.map((yard) => mapOf(yard).section));
    for (const yard of shown) {
      const here = watched.filter((run) => yardOfRun(run)?.id === yard.id);
      drawYard(yard, mapOf(yard), here.map((run) => ({ run, colour: COLOURS[watched.indexOf(run) % COLOURS.length] })));
    }
    if (!tableArea.contains(document.activeElement) && !tableArea.querySelector(".armed")) drawTable();
  }

  /**
   * One yard's map: its obstacles, and each of its runs' rovers where it was last seen.
   * @param {any} yard
   * @param {{canvas: HTMLCanvasElement, legend: HTMLElement}} map
   * @param {{run: any, colour: string}[]} here
   */
  function drawYard(yard, { canvas, legend }, here) {
    const [width, height] = yard?.map?.size ?? [6, 8];
    const scale = Math.min(canvas.width / width, canvas.height / height);
    const g = /** @type {CanvasRenderingContext2D} */ (canvas.getContext("2d"));
    g.clearRect(0, 0, canvas.width, canvas.height);
    g.fillStyle = "#faf5ee";
    g.fillRect(0, 0, width * scale, height * scale);
    const px = (/** @type {number} */ x, /** @type {number} */ y) => [x * scale, (height - y) * scale];
    g.fillStyle = "#868e96";
    for (const obstacle of yard?.map?.obstacles ?? []) {
      g.beginPath();
      obstacle.polygon.forEach((/** @type {number[]} */ [x, y], /** @type {number} */ i) => (i ? g.lineTo(...px(x, y)) : g.moveTo(...px(x, y))));
      g.closePath();
      g.fill();
    }
    const items = [];
    for (const { run, colour } of here) {
      const entry = live.get(run.id);
      items.push(h("li", null, h("span", { class: "dot", "data-colour": colour }), ` ${roverName(run)} (${driverName(run)}): `, entry?.pose ? `${entry.source}, x ${entry.pose.x.toFixed(2)} m, y ${entry.pose.y.toFixed(2)} m` : "no pose yet"));
      if (!entry?.pose) continue;
      const [cx, cy] = px(entry.pose.x, entry.pose.y);
      g.fillStyle = colour;
      g.beginPath();
      g.arc(cx, cy, 7, 0, 2 * Math.PI);
      g.fill();
      g.strokeStyle = colour;
      g.lineWidth = 2;
      g.beginPath();
      g.moveTo(cx, cy);
      g.lineTo(cx + 14 * Math.cos(entry.pose.theta), cy - 14 * Math.sin(entry.pose.theta));
      g.stroke();
      g.fillStyle = "#222";
      g.font = "12px system-ui";
      g.fillText(roverName(run), cx + 9, cy - 9);
    }
    replace(legend, items.length ? items : h("li", null, "No active runs."));
    for (const dot of legend.querySelectorAll(".dot")) /** @type {HTMLElement} */ (dot).style.background = /** @type {HTMLElement} */ (dot).dataset.colour || "";
  }

  function drawTable() {
    replace(tableArea, table("Active runs", ["Run", "Mission", "Rover", "Driver", "Link", "Pose", ""], runs.map((run) => {
      const entry = live.get(run.id);
      const mission = missionOf(run);
      return [
        h("a", { href: `#/runs/${run.id}` }, `Run ${run.id}`),
        mission?.title ?? `mission ${run.mission_id}`,
        roverName(run),
        driverName(run),
        linkWords(entry),
        entry?.pose ? `${entry.source}: ${entry.pose.x.toFixed(2)}, ${entry.pose.y.toFixed(2)} m` : "none yet",
        mission && run.rover_id
          ? confirmButton("Take over", `Really take ${roverName(run)} from ${driverName(run)}?`, async () => {
              try {
                const mine = await post(`/api/missions/${mission.id}/runs`, { take_over: true });
                ctx.navigate(`#/runs/${mine.id}`);
              } catch (error) {
                const text = describeError(error, "take the rover over");
                replace(notice, h("span", { class: "alert", role: "alert" }, error instanceof ApiError && error.status === 404 ? `${text} (the run has ended)` : text));
              }
            }, { class: "danger", "aria-label": `Take over ${roverName(run)} from ${driverName(run)}` })
          : "",
      ];
    }), "No runs are active right now."));
  }

  await load();
  const timer = window.setInterval(load, 5000);
  return () => {
    window.clearInterval(timer);
    for (const entry of live.values()) entry.bridge.close();
    live.clear();
  };
}
