/**
 * The link panel: one-way delays, whether each window is open and when that changes, and the
 * messages in flight counting down to their due times. It computes the windows from the
 * mission's settings until the server's `/marsyard/link` LinkState arrives, and from then on
 * shows what the server says (the server is the clock that counts).
 */

import { h, replace } from "../dom.js";
import { countdown, formatClock, formatDelay, formatDuration, formatRate, toDate } from "../format.js";
import { windowState } from "../windows.js";

/** @typedef {{id: string, direction: string, what: string, dueMs: number}} InFlight */

/** First of several possible field names that is present. @param {any} obj @param {string[]} names */
function pick(obj, names) {
  if (!obj || typeof obj !== "object") return undefined;
  for (const name of names) if (obj[name] !== undefined && obj[name] !== null) return obj[name];
  return undefined;
}

/** An absolute time (ISO text, epoch seconds, or a ROS {sec, nanosec}) as epoch ms. @param {any} value */
export function timeMs(value) {
  if (value && typeof value === "object") {
    // ROS 1 {secs, nsecs} (as roslibpy sends) or ROS 2 {sec, nanosec}; zero means "none"
    const secs = value.secs ?? value.sec ?? 0;
    const nsecs = value.nsecs ?? value.nanosec ?? 0;
    return secs === 0 && nsecs === 0 ? NaN : secs * 1000 + nsecs / 1e6;
  }
  const date = toDate(value);
  return date ? date.getTime() : NaN;
}

/**
 * The parts of a LinkState message this panel shows, whatever its exact field names.
 * @param {any} msg
 */
export function readLinkState(msg) {
  const direction = (/** @type {string} */ key) => {
    const part = pick(msg, [key, `${key}link`, `${key}_window`, `${key}link_window`]);
    const open = pick(part, ["open", "is_open", "window_open"]) ?? pick(msg, [`${key}_open`, `${key}link_open`, `${key}_window_open`]);
    const next = pick(part, ["next_change", "next_change_at", "changes_at", "next_change_time"]) ?? pick(msg, [`${key}_next_change`, `${key}link_next_change`, `${key}_next_change_at`]);
    const delay = pick(part, ["delay_s", "delay"]) ?? pick(msg, [`${key}link_delay_s`, `${key}_delay_s`]);
    const bandwidth = pick(part, ["bandwidth_bps"]) ?? pick(msg, [`${key}link_bandwidth_bps`]);
    return { open: open === undefined ? undefined : Boolean(open), nextMs: next === undefined ? NaN : timeMs(next), delay, bandwidth };
  };
  const flying = pick(msg, ["in_flight", "messages_in_flight", "messages", "pending"]) || [];
  /** @type {InFlight[]} */
  const inFlight = (Array.isArray(flying) ? flying : []).map((m) => ({
    id: String(pick(m, ["id", "message_id"]) ?? "?"),
    direction: String(pick(m, ["direction", "line"]) ?? ""),
    what: String(pick(m, ["kind", "topic", "type"]) ?? "message"),
    dueMs: timeMs(pick(m, ["due_at", "due", "due_time"])),
  }));
  const now = pick(msg, ["now", "stamp", "server_time", "time"]);
  return { up: direction("up"), down: direction("down"), inFlight, serverNowMs: now === undefined ? NaN : timeMs(now) };
}

/**
 * @param {{mission: any, run: any}} args
 */
export function linkStatePanel({ mission, run }) {
  const startedMs = timeMs(run.started_at);
  let endedMs = timeMs(run.ended_at); // the run clock stops when the run ends
  const socketLine = h("p", { class: "socket", role: "status" }, "Live link: connecting…");
  const list = h("dl", { class: "facts" });
  // a box of its own height: a growing list never moves what is below it
  const flightList = h("ul", { class: "in-flight", "aria-label": "Messages in flight", tabindex: "0" });
  const source = h("p", { class: "hint" });
  const element = h("section", { class: "panel link", "aria-labelledby": "link-title" },
    h("h2", { id: "link-title" }, "Link"), socketLine, list, h("h3", null, "In flight"), flightList, source);

  /** @type {ReturnType<typeof readLinkState> | null} */
  let live = null;
  let clockOffsetMs = 0; // server clock minus this browser's clock
  /** @type {Map<string, InFlight>} */
  const sentHere = new Map();

  const now = () => Date.now() + clockOffsetMs;

  /** @param {string} word @param {"up" | "down"} key @param {number} t */
  function windowText(word, key, t) {
    const fromLive = live ? live[key] : null;
    let open, nextMs;
    if (fromLive && fromLive.open !== undefined) {
      open = fromLive.open;
      nextMs = fromLive.nextMs;
    } else {
      const state = windowState(mission.windows ? mission.windows[key] : null, t);
      open = state.open;
      nextMs = state.nextChange === null ? NaN : startedMs + state.nextChange * 1000;
    }
    const change = Number.isFinite(nextMs)
      ? `${open ? "closes" : "opens"} ${countdown(nextMs, now())} (at ${formatClock(nextMs)})`
      : open ? "stays open" : "no more openings";
    return h("span", { class: open ? "open" : "closed" }, `${open ? "open" : "closed"} · ${change}`);
  }

  /** Bandwidths, where a line has one (0 or none: unlimited, not shown). */
  function bandwidthFacts() {
    const up = live?.up.bandwidth || mission.uplink_bandwidth_bps;
    const down = live?.down.bandwidth || mission.downlink_bandwidth_bps;
    return [
      up ? [h("dt", null, "Uplink bandwidth"), h("dd", null, formatRate(up))] : null,
      down ? [h("dt", null, "Downlink bandwidth"), h("dd", null, formatRate(down))] : null,
    ];
  }

  function draw() {
    const t = ((Number.isFinite(endedMs) ? endedMs : now()) - startedMs) / 1000;
    const upDelay = live?.up.delay ?? mission.uplink_delay_s;
    const downDelay = live?.down.delay ?? mission.downlink_delay_s;
    replace(list,
      h("dt", null, "Uplink delay"), h("dd", null, formatDelay(upDelay)),
      h("dt", null, "Downlink delay"), h("dd", null, formatDelay(downDelay)),
      h("dt", null, "Uplink window"), h("dd", null, windowText("Uplink", "up", t)),
      h("dt", null, "Downlink window"), h("dd", null, windowText("Downlink", "down", t)),
      bandwidthFacts(),
      h("dt", null, "Run time"), h("dd", null, Number.isFinite(t) ? formatDuration(Math.max(0, Math.floor(t))) : "–"));
    /** @type {Map<string, InFlight>} */
    const flights = new Map();
    for (const m of live?.inFlight ?? []) flights.set(m.id, m);
    for (const [id, m] of sentHere) {
      if (m.dueMs < now() - 2000) sentHere.delete(id);
      else if (!flights.has(id)) flights.set(id, m);
    }
    const items = [...flights.values()].sort((a, b) => a.dueMs - b.dueMs);
    replace(flightList, items.length
      ? items.map((m) => {
          const due = !Number.isFinite(m.dueMs)
            ? "due when the window opens"
            : m.dueMs < now() - 1000
              ? `was due at ${formatClock(m.dueMs)}; waiting for the receiver`
              : `due ${countdown(m.dueMs, now())} (at ${formatClock(m.dueMs)})`;
          return h("li", null, `${m.direction ? `${m.direction}: ` : ""}${m.what} ${m.id} · ${due}`);
        })
      : h("li", { class: "empty" }, "nothing in flight"));
    replace(source, live ? "Shown as the server reports it, live." : "Computed from the mission's settings until the live link reports.");
  }

  const timer = window.setInterval(draw, 250);
  draw();

  return {
    element,
    /** A LinkState message from `/marsyard/link`. @param {any} msg */
    update(msg) {
      live = readLinkState(msg);
      if (Number.isFinite(live.serverNowMs)) clockOffsetMs = live.serverNowMs - Date.now();
      draw();
    },
    /** A message this page sent. @param {string} id @param {string} what @param {number} dueMs */
    sent(id, what, dueMs) {
      sentHere.set(id, { id, what, direction: "up", dueMs });
      draw();
    },
    /** The run ended at this time (ISO text or epoch ms): the clock stops. @param {any} at */
    ended(at) {
      const ms = typeof at === "number" ? at : timeMs(at);
      endedMs = Number.isFinite(ms) ? ms : now();
      draw();
    },
    /** @param {string} text */
    setSocketText(text) {
      socketLine.textContent = text;
    },
    destroy() {
      window.clearInterval(timer);
    },
  };
}
