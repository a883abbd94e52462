/**
 * Line plots on a canvas, for series that grow as the mission runs: time [s] on x, one line
 * per series, a legend in text beside it (so the numbers are readable without the picture).
 */

import { h, replace } from "../dom.js";

const WIDTH = 420;
const HEIGHT = 180;
const PAD = { left: 44, right: 10, top: 10, bottom: 24 };

/** A short number: 0.5, 12, 3.4 k, 2.1 M. @param {number} v */
export function shortNumber(v) {
  const a = Math.abs(v);
  if (a >= 1e9) return `${(v / 1e9).toFixed(1)} G`;
  if (a >= 1e6) return `${(v / 1e6).toFixed(1)} M`;
  if (a >= 1e4) return `${(v / 1e3).toFixed(0)} k`;
  if (a >= 1e3) return `${(v / 1e3).toFixed(1)} k`;
  if (a >= 10 || a === 0) return `${Math.round(v)}`;
  return v.toFixed(2);
}

/**
 * @param {{title: string, unit: string, max?: number}} args `max` fixes the y range (else the data's)
 */
export function linePlot({ title, unit, max }) {
  const canvas = /** @type {HTMLCanvasElement} */ (h("canvas", { class: "teamsim-plot", role: "img", "aria-label": title, width: WIDTH, height: HEIGHT }));
  const legend = h("ul", { class: "teamsim-legend" });
  const element = h("figure", { class: "teamsim-figure" }, h("figcaption", null, title), canvas, legend);
  const ctx = /** @type {CanvasRenderingContext2D} */ (canvas.getContext("2d"));

  /**
   * @param {number[]} t times [s]
   * @param {Array<{name: string, colour: string, values: number[]}>} series
   */
  function draw(t, series) {
    ctx.clearRect(0, 0, WIDTH, HEIGHT);
    const tMax = Math.max(1, t.length ? t[t.length - 1] : 1);
    const top = max ?? Math.max(1e-9, ...series.flatMap((s) => s.values));
    const x = (/** @type {number} */ v) => PAD.left + (v / tMax) * (WIDTH - PAD.left - PAD.right);
    const y = (/** @type {number} */ v) => HEIGHT - PAD.bottom - (v / top) * (HEIGHT - PAD.top - PAD.bottom);
    ctx.strokeStyle = "#99a";
    ctx.fillStyle = "#445";
    ctx.lineWidth = 1;
    ctx.font = "11px sans-serif";
    ctx.beginPath();
    ctx.moveTo(PAD.left, PAD.top);
    ctx.lineTo(PAD.left, HEIGHT - PAD.bottom);
    ctx.lineTo(WIDTH - PAD.right, HEIGHT - PAD.bottom);
    ctx.stroke();
    ctx.fillText(shortNumber(top), 4, PAD.top + 8);
    ctx.fillText("0", 4, HEIGHT - PAD.bottom);
    ctx.fillText(`${Math.round(tMax)} s`, WIDTH - PAD.right - 40, HEIGHT - 6);
    for (const s of series) {
      ctx.strokeStyle = s.colour;
      ctx.lineWidth = 2;
      ctx.beginPath();
      s.values.forEach((v, k) => (k ? ctx.lineTo(x(t[k]), y(v)) : ctx.moveTo(x(t[k]), y(v))));
      ctx.stroke();
    }
    replace(legend, series.map((s) => {
      const last = s.values.length ? s.values[s.values.length - 1] : NaN;
      const swatch = h("span", { class: "teamsim-swatch" });
      swatch.style.background = s.colour; // CSSOM, allowed by the CSP
      return h("li", null, swatch, ` ${s.name}: ${Number.isFinite(last) ? shortNumber(last) : "–"} ${unit}`);
    }));
    canvas.setAttribute("aria-label", `${title}, up to ${Math.round(tMax)} s`);
  }

  return { element, draw };
}
