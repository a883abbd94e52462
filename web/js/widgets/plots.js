/**
 * Small live plots on canvases: the rover's speed, its heading and (for teachers, where the
 * simulator's true pose is known) the localization error, over the last minute.
 */

import { h } from "../dom.js";

const WINDOW_S = 60;
const MAX_SAMPLES = 600;

/**
 * @param {{id: string, title: string, unit: string, min?: number, max?: number}} spec
 */
function sparkline({ id, title, unit, min, max }) {
  const canvas = /** @type {HTMLCanvasElement} */ (h("canvas", { class: "plot", width: 260, height: 70, role: "img", "aria-label": `${title}: no data yet` }));
  const value = h("span", { class: "plot-value" }, "–");
  const element = h("figure", { class: "plot-figure", id }, h("figcaption", null, title, " ", value), canvas);
  const ctx = /** @type {CanvasRenderingContext2D} */ (canvas.getContext("2d"));
  /** @type {number[][]} [t (s), value] */
  const samples = [];
  let pending = false;

  function draw() {
    pending = false;
    const { width, height } = canvas;
    ctx.clearRect(0, 0, width, height);
    ctx.fillStyle = "#f8f9fa";
    ctx.fillRect(0, 0, width, height);
    if (samples.length < 2) return;
    const tEnd = samples[samples.length - 1][0];
    const values = samples.map((s) => s[1]);
    const lo = min ?? Math.min(...values);
    const hi = Math.max(max ?? -Infinity, ...values, lo + 1e-6);
    ctx.strokeStyle = "#1864ab";
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    samples.forEach(([t, v], i) => {
      const x = width - ((tEnd - t) / WINDOW_S) * width;
      const y = height - 4 - ((v - lo) / (hi - lo)) * (height - 8);
      i ? ctx.lineTo(x, y) : ctx.moveTo(x, y);
    });
    ctx.stroke();
    ctx.fillStyle = "#495057";
    ctx.font = "10px system-ui, sans-serif";
    ctx.fillText(`${hi.toFixed(2)} ${unit}`, 2, 10);
    ctx.fillText(`${lo.toFixed(2)} ${unit}`, 2, height - 2);
  }

  return {
    element,
    /** @param {number} t seconds @param {number} v */
    add(t, v) {
      if (!Number.isFinite(v)) return;
      samples.push([t, v]);
      while (samples.length > MAX_SAMPLES || (samples.length && samples[0][0] < t - WINDOW_S)) samples.shift();
      value.textContent = `${v.toFixed(2)} ${unit}`;
      canvas.setAttribute("aria-label", `${title}: now ${v.toFixed(2)} ${unit}`);
      if (!pending) (pending = true), requestAnimationFrame(draw);
    },
  };
}

/** @param {{truth: boolean}} args truth: the viewer may see the true pose (a teacher) */
export function plotsPanel({ truth }) {
  const speed = sparkline({ id: "plot-speed", title: "Speed", unit: "m/s", min: 0 });
  const heading = sparkline({ id: "plot-heading", title: "Heading", unit: "°", min: 0, max: 360 });
  const error = truth ? sparkline({ id: "plot-error", title: "Localization error", unit: "m", min: 0 }) : null;
  const element = h("section", { class: "panel plots-panel", "aria-labelledby": "plots-title" },
    h("h2", { id: "plots-title" }, "Plots"), h("div", { class: "plots" }, speed.element, heading.element, error?.element ?? null));
  /** @type {{x: number, y: number} | null} */
  let locPose = null;
  const now = () => performance.now() / 1000;
  return {
    element,
    /** @param {any} msg nav_msgs/Odometry @param {{heading: number} | null} pose */
    odometry(msg, pose) {
      const v = msg?.twist?.twist?.linear;
      if (v) speed.add(now(), Math.hypot(Number(v.x) || 0, Number(v.y) || 0));
      if (pose) heading.add(now(), (((pose.heading * 180) / Math.PI) % 360 + 360) % 360);
    },
    /** @param {{x: number, y: number} | null} pose */
    localized(pose) {
      locPose = pose;
    },
    /** @param {{x: number, y: number} | null} pose the simulator's true pose */
    truth(pose) {
      if (error && pose && locPose) error.add(now(), Math.hypot(pose.x - locPose.x, pose.y - locPose.y));
    },
  };
}
