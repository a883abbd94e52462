/**
 * Drive buttons for teleop missions: while a button is held, `/cmd_vel` (geometry_msgs/Twist)
 * is published at 5 Hz; letting go sends a zero twist. The rover's deadman stops it when the
 * stream stops, measured on its own receipt clock, so a delayed stream still drives.
 */

import { h } from "../dom.js";

const TOPIC = "/cmd_vel";
const TYPE = "geometry_msgs/Twist";
const PERIOD_MS = 200;

/** A Twist of forward speed (m/s) and turn rate (rad/s). @param {number} v @param {number} w */
export function twist(v, w) {
  return { linear: { x: v, y: 0, z: 0 }, angular: { x: 0, y: 0, z: w } };
}

/** @param {{publish: (topic: string, type: string, msg: object) => boolean}} args */
export function driveButtons({ publish }) {
  const speed = /** @type {HTMLInputElement} */ (h("input", { id: "drive-speed", type: "number", min: 0.05, max: 1, step: 0.05, value: "0.2" }));
  const status = h("p", { class: "status", role: "status" });
  let timer = 0;
  let sent = 0;

  const stop = () => {
    if (timer) window.clearInterval(timer);
    timer = 0;
    publish(TOPIC, TYPE, twist(0, 0));
  };

  /** @param {string} label @param {number} forward -1..1 @param {number} turn -1..1 */
  function button(label, forward, turn) {
    const el = h("button", { type: "button", class: "drive" }, label);
    const start = (/** @type {Event} */ event) => {
      event.preventDefault();
      if (timer) return;
      const v = Number(speed.value) || 0.2;
      // turning in place at the same wheel speed: w = v / 0.1 m (about half a small rover's track)
      const msg = twist(forward * v, turn * v * 10);
      const send = () => {
        if (publish(TOPIC, TYPE, msg)) sent += 1;
        status.textContent = `${label}: ${sent} commands sent (they reach the rover one uplink delay later).`;
      };
      send();
      timer = window.setInterval(send, PERIOD_MS);
    };
    el.addEventListener("pointerdown", start);
    el.addEventListener("keydown", (event) => (event.key === " " || event.key === "Enter") && start(event));
    for (const name of ["pointerup", "pointerleave", "pointercancel", "keyup", "blur"]) el.addEventListener(name, () => timer && stop());
    return el;
  }

  const element = h("section", { class: "panel drive-panel", "aria-labelledby": "drive-title" },
    h("h2", { id: "drive-title" }, "Drive"),
    h("p", { class: "hint" }, "Hold a button to drive; let go to stop."),
    h("div", { class: "pad" },
      h("span"), button("Forward", 1, 0), h("span"),
      button("Turn left", 0, 1), h("button", { type: "button", class: "drive stop-drive", onclick: stop }, "Stop"), button("Turn right", 0, -1),
      h("span"), button("Back", -1, 0), h("span")),
    h("div", { class: "field" }, h("label", { for: "drive-speed" }, "Speed (m/s)"), speed),
    status);
  return { element, destroy: () => timer && stop() };
}
