/**
 * An ended run's results, from its record: the downloads (JSON, CSV, MCAP for Foxglove), the
 * final pose, the pictures taken, every message with its times (a page at a time, so a record
 * of ten thousand messages opens at once), and a replay of the path on a timeline with play,
 * pause and speed.
 */

import { h, replace } from "../dom.js";
import { formatClock, formatDuration } from "../format.js";
import { timeMs } from "../widgets/link-state.js";

const PAGE = 100;
const SPEEDS = [1, 2, 5, 10, 60];
const TICK_MS = 100;
// before its first fix a rover reports its localization at (0, 0) with a standard deviation of 100 m
const NO_FIX_STD_M = 50;

/**
 * The replayable poses of a record in time order: its recorded telemetry (localization, else
 * odometry) where it has some, else the poses of its events. @param {any} record
 */
export function replayPoses(record) {
  // localizations without a fix (a standard deviation as large as a yard) are not replayed
  const estimate = (record.track?.estimate ?? []).filter((/** @type {number[]} */ p) => !(p[4] >= NO_FIX_STD_M));
  const track = estimate.length ? estimate : record.track?.odom;
  if (Array.isArray(track) && track.length) {
    const named = estimate.length ? "localization" : "odometry";
    return track.map(([t, x, y, theta]) => ({ ms: t * 1000, x, y, theta, kind: named })).sort((a, b) => a.ms - b.ms);
  }
  const poses = [];
  for (const event of record.events ?? []) {
    const pose = event.pose;
    if (!pose || (pose.x === 0 && pose.y === 0 && pose.theta === 0)) continue;
    const stamp = timeMs(event.stamp);
    const ms = Number.isFinite(stamp) ? stamp : timeMs(event.at);
    if (Number.isFinite(ms)) poses.push({ ms, x: pose.x, y: pose.y, theta: pose.theta, kind: event.kind });
  }
  return poses.sort((a, b) => a.ms - b.ms);
}

/** How many of the poses (in time order) are at or before `ms`. @param {{ms: number}[]} poses @param {number} ms */
function countUpTo(poses, ms) {
  let low = 0;
  let high = poses.length;
  while (low < high) {
    const mid = (low + high) >> 1;
    if (poses[mid].ms <= ms) low = mid + 1;
    else high = mid;
  }
  return low;
}

/** The cells of a message's row. @param {any} m a record message */
function messageCells(m) {
  const when = (/** @type {any} */ v) => (v ? formatClock(v) : "–");
  return [String(m.message_id ?? ""), String(m.direction ?? ""), String(m.topic ?? ""),
    `${m.status}${m.bypass ? ", emergency stop (no delay)" : ""}${m.note ? `, ${m.note}` : ""}`,
    when(m.sent_at), when(m.departed_at), when(m.due_at), when(m.delivered_at)];
}

/** One row of the messages' table, kept and refilled page after page (no new elements). */
function messageRow() {
  const cells = Array.from({ length: 8 }, (_, i) => (i === 2 ? h("code") : h("td")));
  const row = h("tr", null, cells.map((cell, i) => (i === 2 ? h("td", null, cell) : cell)));
  return {
    row,
    /** @param {any} m */
    fill(m) {
      row.hidden = !m;
      if (!m) return;
      messageCells(m).forEach((text, i) => {
        if (cells[i].textContent !== text) cells[i].textContent = text;
      });
    },
  };
}

/** One picture the run took: the full picture (a link to it) and when and where. @param {any} capture */
function pictureItem(capture) {
  const where = capture.pose ? `, x ${Number(capture.pose.x).toFixed(2)} m, y ${Number(capture.pose.y).toFixed(2)} m` : "";
  const words = `${capture.camera || "camera"} at ${formatClock(timeMs(capture.stamp) || capture.at)}${where}${capture.line ? `, line ${capture.line}` : ""}`;
  const picture = capture.picture;
  return h("li", null, h("figure", null,
    picture
      ? h("a", { href: picture.url, target: "_blank", rel: "noopener" }, h("img", { src: picture.url, alt: `Picture by camera ${words}`, loading: "lazy", width: 320, height: 240 }))
      : h("p", { class: "hint" }, "The picture did not reach the server."),
    h("figcaption", null, words)));
}

/**
 * @param {{runId: number, record: any, map: ReturnType<typeof import("../widgets/yard-map.js").yardMap>}} args
 */
export function resultsPanel({ runId, record, map }) {
  const messages = record.messages ?? [];
  const final = record.final_pose;
  const captures = record.captures ?? [];
  const download = (/** @type {string} */ format, /** @type {string} */ label) =>
    h("a", { class: "button secondary", href: `/api/runs/${runId}/export?format=${format}`, download: `run-${runId}.${format}` }, label);

  // every message, a page at a time
  let page = Math.max(0, Math.ceil(messages.length / PAGE) - 1);
  // the rows of a page, made once: a page turn only changes their text
  const rows = Array.from({ length: Math.min(PAGE, messages.length) }, messageRow);
  const body = h("tbody", null, rows.map((r) => r.row));
  const pageNote = h("span", { role: "status" });
  const prev = /** @type {HTMLButtonElement} */ (h("button", { type: "button", class: "secondary small" }, "Older"));
  const next = /** @type {HTMLButtonElement} */ (h("button", { type: "button", class: "secondary small" }, "Newer"));
  function drawPage() {
    const pages = Math.max(1, Math.ceil(messages.length / PAGE));
    page = Math.min(Math.max(0, page), pages - 1);
    rows.forEach((r, i) => r.fill(messages[page * PAGE + i]));
    replace(pageNote, messages.length ? `Messages ${page * PAGE + 1}–${Math.min(messages.length, (page + 1) * PAGE)} of ${messages.length}` : "No messages.");
    prev.disabled = page === 0;
    next.disabled = page >= pages - 1;
  }
  prev.addEventListener("click", () => ((page -= 1), drawPage()));
  next.addEventListener("click", () => ((page += 1), drawPage()));

  // the replay: the recorded path up to the timeline's time
  const poses = replayPoses(record);
  map.clearLive(); // the replay draws the path up to its time
  const startMs = timeMs(record.run?.started_at);
  const endMs = Math.max(timeMs(record.run?.ended_at) || 0, poses.length ? poses[poses.length - 1].ms : 0, startMs);
  // whole steps of the slider, so its end can be reached
  const span = Math.max(100, Math.ceil((endMs - startMs) / 100) * 100);
  const slider = /** @type {HTMLInputElement} */ (h("input", { id: "replay-time", type: "range", min: 0, max: span, step: 100, value: String(span) }));
  const play = /** @type {HTMLButtonElement} */ (h("button", { type: "button" }, "Play"));
  const speed = /** @type {HTMLSelectElement} */ (h("select", { id: "replay-speed" }, SPEEDS.map((s) => h("option", { value: String(s) }, `${s}×`))));
  const clock = h("span", { class: "replay-clock", role: "status" });
  let timer = 0;
  function show() {
    const at = startMs + Number(slider.value);
    // the poses are in time order: those up to `at` are a prefix
    const shown = poses.slice(0, countUpTo(poses, at));
    map.setRecordPath(shown);
    const last = shown[shown.length - 1];
    replace(clock, `${formatDuration(Math.round(Number(slider.value) / 1000))} of ${formatDuration(Math.round(span / 1000))}${last ? ` · ${last.kind.replace(/_/g, " ")} at x ${last.x.toFixed(2)} m, y ${last.y.toFixed(2)} m` : ""}`);
  }
  function pause() {
    window.clearInterval(timer);
    timer = 0;
    play.textContent = "Play";
  }
  play.addEventListener("click", () => {
    if (timer) return pause();
    if (Number(slider.value) >= span) slider.value = "0";
    play.textContent = "Pause";
    timer = window.setInterval(() => {
      slider.value = String(Math.min(span, Number(slider.value) + TICK_MS * Number(speed.value)));
      show();
      if (Number(slider.value) >= span) pause();
    }, TICK_MS);
  });
  slider.addEventListener("input", show);

  const element = h("section", { class: "panel results-panel", "aria-labelledby": "results-title" },
    h("h2", { id: "results-title" }, "Results"),
    h("p", { class: "row center" }, "Download the record: ", download("json", "JSON"), download("csv", "CSV"), download("mcap", "MCAP (Foxglove)")),
    h("dl", { class: "facts" },
      h("dt", null, "Final pose"), h("dd", null, final ? `x ${final.x.toFixed(2)} m, y ${final.y.toFixed(2)} m, heading ${Math.round((((final.theta * 180) / Math.PI) % 360 + 360) % 360)}°` : "not reported"),
      h("dt", null, "Events"), h("dd", null, String(record.events?.length ?? 0)),
      h("dt", null, "Messages"), h("dd", null, String(messages.length)),
      h("dt", null, "Pictures taken"), h("dd", null, captures.length ? `${captures.length}` : "none")),
    captures.length ? h("ul", { class: "pictures plain", "aria-label": "Pictures taken" }, captures.map(pictureItem)) : null,
    h("h3", null, "Replay"),
    h("div", { class: "replay row center" }, play, h("label", { for: "replay-time" }, "Replay time"), slider, h("label", { for: "replay-speed" }, "Replay speed"), speed, clock),
    h("h3", null, "Every message"),
    h("div", { class: "row center" }, prev, next, pageNote),
    h("div", { class: messages.length > PAGE ? "scroll paged" : "scroll", tabindex: "0", role: "region", "aria-label": "Every message of the run" }, h("table", null,
      h("caption", null, "Every message of the run with its times"),
      h("thead", null, h("tr", null, ["Message", "Direction", "Topic", "Status", "Sent", "Departed", "Due", "Delivered"].map((t) => h("th", { scope: "col" }, t)))),
      body)));
  drawPage();
  show();
  return { element, destroy: pause };
}
