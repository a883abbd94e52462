/**
 * An agent's maps on a canvas: its occupancy grid (unknown, free, low passage, wall) with the
 * cells it has imaged tinted over it, and every agent's pose. Grids come run-length encoded
 * (`{shape: [h, w], scale, runs: [value, count, ...]}`, row-major, row 0 at y = 0); the canvas
 * draws north up.
 */

import { h } from "../dom.js";

const CELL_PX = 4;
// occupancy codes: unknown 0, free 1, low 2, wall 3
const OCCUPANCY_RGB = [
  [226, 229, 234],
  [255, 255, 255],
  [196, 170, 120],
  [40, 44, 52],
];
const IMAGED_RGB = [64, 160, 96];
export const AGENT_COLOURS = ["#1f5fbf", "#c0392b", "#8e44ad", "#d35400", "#16a085", "#7f8c8d"];

/**
 * Decode a run-length encoded grid.
 * @param {{shape: number[], scale?: number, runs: number[]}} grid
 * @returns {{h: number, w: number, scale: number, cells: Uint8Array}}
 */
export function decodeGrid(grid) {
  const [rows, cols] = grid.shape;
  const cells = new Uint8Array(rows * cols);
  let at = 0;
  for (let k = 0; k + 1 < grid.runs.length && at < cells.length; k += 2) {
    const end = Math.min(cells.length, at + grid.runs[k + 1]);
    cells.fill(grid.runs[k], at, end);
    at = end;
  }
  return { h: rows, w: cols, scale: grid.scale || 1, cells };
}

/** Fraction of cells with a value other than 0. @param {{cells: Uint8Array}} grid */
export function knownFraction(grid) {
  let known = 0;
  for (const v of grid.cells) if (v) known += 1;
  return grid.cells.length ? known / grid.cells.length : 0;
}

/**
 * One agent's maps.
 * @param {{name: string, kind: string, colour: string}} agent
 */
export function agentMaps(agent) {
  const canvas = /** @type {HTMLCanvasElement} */ (h("canvas", { class: "teamsim-grid", role: "img", "aria-label": `Maps of ${agent.name}` }));
  const facts = h("p", { class: "hint teamsim-facts" }, "No map yet.");
  const element = h("figure", { class: "teamsim-agent" },
    canvas,
    h("figcaption", null, h("strong", null, `${agent.name} `), `(${agent.kind})`, facts));
  const ctx = /** @type {CanvasRenderingContext2D} */ (canvas.getContext("2d"));

  /**
   * @param {any} state the agent in a TeamState message
   * @param {any[]} everyone all agents, to draw their poses
   * @param {number} resolution metres per cell
   */
  function draw(state, everyone, resolution) {
    const occ = decodeGrid(state.occupancy);
    const img = decodeGrid(state.imaging);
    const px = CELL_PX * occ.scale;
    canvas.width = occ.w * px;
    canvas.height = occ.h * px;
    const picture = ctx.createImageData(occ.w, occ.h);
    for (let r = 0; r < occ.h; r += 1) {
      for (let c = 0; c < occ.w; c += 1) {
        const code = occ.cells[r * occ.w + c];
        let rgb = OCCUPANCY_RGB[code] ?? OCCUPANCY_RGB[0];
        const ir = Math.min(img.h - 1, Math.floor((r * occ.scale) / img.scale));
        const ic = Math.min(img.w - 1, Math.floor((c * occ.scale) / img.scale));
        if (img.cells[ir * img.w + ic] && code !== 3) rgb = IMAGED_RGB;
        const at = ((occ.h - 1 - r) * occ.w + c) * 4; // north up
        picture.data.set([rgb[0], rgb[1], rgb[2], 255], at);
      }
    }
    // scale the cells up without smoothing: draw at 1 px a cell, then stretch
    const small = new OffscreenCanvas(occ.w, occ.h);
    /** @type {OffscreenCanvasRenderingContext2D} */ (small.getContext("2d")).putImageData(picture, 0, 0);
    ctx.imageSmoothingEnabled = false;
    ctx.drawImage(small, 0, 0, canvas.width, canvas.height);
    const perMetre = px / (resolution * occ.scale);
    everyone.forEach((other, k) => {
      const x = other.pose.x * perMetre;
      const y = canvas.height - other.pose.y * perMetre;
      ctx.fillStyle = AGENT_COLOURS[k % AGENT_COLOURS.length];
      ctx.beginPath();
      ctx.arc(x, y, other.name === agent.name ? 5 : 3, 0, 2 * Math.PI);
      ctx.fill();
      if (other.name === agent.name) {
        ctx.strokeStyle = ctx.fillStyle;
        ctx.lineWidth = 2;
        ctx.beginPath();
        ctx.moveTo(x, y);
        ctx.lineTo(x + 10 * Math.cos(other.pose.heading), y - 10 * Math.sin(other.pose.heading));
        ctx.stroke();
      }
    });
    const pct = (/** @type {number} */ v) => `${Math.round(100 * v)}%`;
    const active = state.active ? `${state.active.kind} (${state.active.id})` : "idle";
    facts.textContent = ` knows ${pct(state.occupancy_known)} of the floor, imaged ${pct(state.imaged)} · battery ${pct(state.battery)} · ` +
      `${Math.round(state.storage_mb)} MB stored · ${active}`;
    canvas.setAttribute("aria-label", `Maps of ${agent.name}: knows ${pct(state.occupancy_known)}, imaged ${pct(state.imaged)}`);
  }

  return { element, draw };
}
