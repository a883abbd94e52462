/**
 * Drive controls for teleop missions: while a pad button is held (mouse, finger or the
 * keyboard's Space/Enter on it), or an arrow or W/A/S/D key, or a gamepad's stick is pushed,
 * `/cmd_vel` (geometry_msgs/Twist) is published at 5 Hz; letting go sends a zero twist. The
 * rover's deadman stops it when the stream stops, measured on its own receipt clock, so a
 * delayed stream still drives.
 *
 * A press holds through layout changes: the pointer is captured, so only letting go (or the
 * browser cancelling the touch) ends it. "N commands sent" counts the current press.
 */

import { h } from "../dom.js";
import { gamepadAxes } from "./gamepad.js";

const TOPIC = "/cmd_vel";
const TYPE = "geometry_msgs/Twist";
const PERIOD_MS = 200;
// turning in place at the same wheel speed: w = v / 0.1 m (about half a small rover's track)
const TURN_PER_SPEED = 10;

/** Keyboard keys that drive, as (forward, turn) in -1..1. */
export const DRIVE_KEYS = /** @type {Record<string, [number, number]>} */ ({
  ArrowUp: [1, 0], w: [1, 0], W: [1, 0],
  ArrowDown: [-1, 0], s: [-1, 0], S: [-1, 0],
  ArrowLeft: [0, 1], a: [0, 1], A: [0, 1],
  ArrowRight: [0, -1], d: [0, -1], D: [0, -1],
});

/** A Twist of forward speed (m/s) and turn rate (rad/s). @param {number} v @param {number} w */
export function twist(v, w) {
  return { linear: { x: v, y: 0, z: 0 }, angular: { x: 0, y: 0, z: w } };
}

/** Whether a key press belongs to a text field (then it types, it does not drive). @param {EventTarget | null} target */
function typing(target) {
  const el = /** @type {HTMLElement | null} */ (target);
  return !!el && (el.isContentEditable || ["INPUT", "TEXTAREA", "SELECT"].includes(el.tagName));
}

/** @param {{publish: (topic: string, type: string, msg: object) => boolean}} args */
export function driveButtons({ publish }) {
  const speed = /** @type {HTMLInputElement} */ (h("input", { id: "drive-speed", type: "number", min: 0.05, max: 1, step: 0.05, value: "0.2" }));
  const status = h("p", { class: "status drive-status", role: "status" }, "Ready.");
  /** @type {{label: string, forward: number, turn: number, sent: number, failed: number, source: string} | null} */
  let press = null;
  let timer = 0;
  let enabled = true;
  let disabledWhy = "";
  /** @type {HTMLButtonElement[]} */
  const buttons = [];

  const speedValue = () => Math.min(1, Math.max(0.05, Number(speed.value) || 0.2));

  function sendOnce() {
    if (!press) return;
    const v = speedValue();
    if (publish(TOPIC, TYPE, twist(press.forward * v, press.turn * v * TURN_PER_SPEED))) press.sent += 1;
    else press.failed += 1;
    status.classList.toggle("bad", press.failed > 0);
    status.textContent = press.failed
      ? `${press.label}: not sent, the live link is down (${press.sent} commands sent in this press).`
      : `${press.label}: ${press.sent} commands sent in this press (they reach the rover one uplink delay later).`;
  }

  /** Start (or change) a press. @param {string} label @param {number} forward @param {number} turn @param {string} source */
  function begin(label, forward, turn, source) {
    if (!enabled) return;
    if (press && press.label === label && press.source === source) return;
    const fresh = !press;
    press = { label, forward, turn, sent: 0, failed: 0, source };
    for (const b of buttons) b.classList.toggle("held", b.dataset.label === label);
    sendOnce();
    if (fresh) timer = window.setInterval(sendOnce, PERIOD_MS);
  }

  /** End the press from `source` (any, if not given) with a zero twist. @param {string} [source] */
  function end(source) {
    if (!press || (source && press.source !== source)) return;
    window.clearInterval(timer);
    timer = 0;
    const done = press;
    press = null;
    for (const b of buttons) b.classList.remove("held");
    const ok = publish(TOPIC, TYPE, twist(0, 0));
    if (!done.failed) status.textContent = `${done.label}: ${done.sent} commands sent in that press${ok ? ", then stop" : ""}.`;
  }

  /** @param {string} label @param {number} forward -1..1 @param {number} turn -1..1 @param {string} keys */
  function button(label, forward, turn, keys) {
    const el = /** @type {HTMLButtonElement} */ (h("button", { type: "button", class: "drive", "data-label": label, "aria-keyshortcuts": keys }, label));
    el.addEventListener("pointerdown", (event) => {
      if (event.button !== 0) return;
      event.preventDefault();
      el.setPointerCapture(event.pointerId); // the press holds even if the layout moves
      begin(label, forward, turn, `pointer:${event.pointerId}`);
    });
    const release = (/** @type {PointerEvent} */ event) => end(`pointer:${event.pointerId}`);
    el.addEventListener("pointerup", release);
    el.addEventListener("pointercancel", release);
    el.addEventListener("lostpointercapture", release);
    el.addEventListener("contextmenu", (event) => event.preventDefault()); // a long touch
    el.addEventListener("keydown", (event) => {
      if (event.key !== " " && event.key !== "Enter") return;
      event.preventDefault();
      if (!event.repeat) begin(label, forward, turn, "button-key");
    });
    el.addEventListener("keyup", (event) => (event.key === " " || event.key === "Enter") && end("button-key"));
    el.addEventListener("blur", () => end("button-key"));
    buttons.push(el);
    return el;
  }

  const stopButton = /** @type {HTMLButtonElement} */ (h("button", { type: "button", class: "drive stop-drive", onclick: () => end() }, "Stop"));
  buttons.push(stopButton);

  /** Arrow keys and WASD anywhere on the page, except while typing. */
  const keysDown = new Set();
  const onKeyDown = (/** @type {KeyboardEvent} */ event) => {
    const move = DRIVE_KEYS[event.key];
    if (!move || typing(event.target) || event.altKey || event.ctrlKey || event.metaKey) return;
    if (/** @type {HTMLElement} */ (event.target)?.classList?.contains("drive")) return; // the button's own keys
    event.preventDefault();
    keysDown.add(event.key.toLowerCase());
    if (!event.repeat) begin(labelOf(move), move[0], move[1], "keys");
  };
  const onKeyUp = (/** @type {KeyboardEvent} */ event) => {
    if (!DRIVE_KEYS[event.key]) return;
    keysDown.delete(event.key.toLowerCase());
    if (!keysDown.size) end("keys");
  };
  const onBlur = () => (keysDown.clear(), end());
  window.addEventListener("keydown", onKeyDown);
  window.addEventListener("keyup", onKeyUp);
  window.addEventListener("blur", onBlur);

  // a gamepad: the left stick (or the d-pad) drives while pushed
  let padFrame = 0;
  const pollPad = () => {
    const axes = gamepadAxes();
    if (!axes) {
      padFrame = 0; // polled again when a pad connects
      return end("gamepad");
    }
    padFrame = requestAnimationFrame(pollPad);
    const [forward, turn] = axes;
    if (Math.abs(forward) < 0.2 && Math.abs(turn) < 0.2) return end("gamepad");
    const move = /** @type {[number, number]} */ ([Math.abs(forward) >= Math.abs(turn) ? Math.sign(forward) : 0, Math.abs(turn) > Math.abs(forward) ? Math.sign(turn) : 0]);
    if (!press || press.source === "gamepad") begin(labelOf(move), move[0], move[1], "gamepad");
  };
  const onPad = () => (padFrame ||= requestAnimationFrame(pollPad));
  window.addEventListener("gamepadconnected", onPad);

  const element = h("section", { class: "panel drive-panel", "aria-labelledby": "drive-title" },
    h("h2", { id: "drive-title" }, "Drive"),
    h("p", { class: "hint" }, "Hold a button, an arrow key or W A S D (or a gamepad's stick) to drive; let go to stop."),
    h("div", { class: "pad" },
      h("span"), button("Forward", 1, 0, "ArrowUp W"), h("span"),
      button("Turn left", 0, 1, "ArrowLeft A"), stopButton, button("Turn right", 0, -1, "ArrowRight D"),
      h("span"), button("Back", -1, 0, "ArrowDown S"), h("span")),
    h("div", { class: "drive-row" }, h("span", { class: "drive-speed" }, h("label", { for: "drive-speed" }, "Speed (m/s)"), " ", speed), status));

  return {
    element,
    /** Controls that cannot act are disabled, saying why. @param {boolean} on @param {string} [why] */
    setEnabled(on, why = "") {
      if (on === enabled && why === disabledWhy) return;
      enabled = on;
      disabledWhy = why;
      if (!on) end();
      for (const b of buttons) b.disabled = !on;
      speed.disabled = !on;
      status.classList.toggle("bad", !on);
      status.textContent = on ? "Ready." : why;
    },
    destroy() {
      end();
      window.removeEventListener("keydown", onKeyDown);
      window.removeEventListener("keyup", onKeyUp);
      window.removeEventListener("blur", onBlur);
      window.removeEventListener("gamepadconnected", onPad);
      cancelAnimationFrame(padFrame);
    },
  };
}

/** @param {[number, number]} move */
function labelOf([forward, turn]) {
  return forward > 0 ? "Forward" : forward < 0 ? "Back" : turn > 0 ? "Turn left" : "Turn right";
}
