/**
 * One map of the team mission with layers: whose knowledge (the whole team's, merged as the
 * simulation merges it, by the cell-wise maximum, or one agent's), the cells imaged, and the
 * agents with their names, and the gotos in the base's pool. A click on the map (or the arrow
 * keys and Enter, on the focused map) asks for a goto there; its marker stays until the next.
 */

import { h, uid } from "../dom.js";
import { AGENT_COLOURS, decodeGrid } from "./grids.js";

const CELL_PX = 6;
// occupancy codes: unknown 0, free 1, low 2, wall 3
const OCCUPANCY_RGB = [[226, 229, 234], [255, 255, 255], [196, 170, 120], [40, 44, 52]];
const IMAGED_RGB = [64, 160, 96];

/**
 * The cell-wise maximum of several decoded grids of one shape (the team's map).
 * @param {Array<{h: number, w: number, scale: number, cells: Uint8Array}>} grids
 */
export function mergeGrids(grids) {
  const first = grids[0];
  const cells = new Uint8Array(first.cells.length);
  for (const grid of grids) {
    if (grid.cells.length !== cells.length) continue;
    for (let k = 0; k < cells.length; k += 1) if (grid.cells[k] > cells[k]) cells[k] = grid.cells[k];
  }
  return { h: first.h, w: first.w, scale: first.scale, cells };
}

/**
 * @param {{onPick: (x: number, y: number) => void}} args called with the clicked point [m]
 */
export function layeredMap({ onPick }) {
  const help = h("p", { class: "hint", id: uid("map-help") },
    "Click the map to send an agent there (a goto); or focus the map, move the marker with the arrow keys (Shift: 2 m a step) and press Enter.");
  const canvas = /** @type {HTMLCanvasElement} */ (h("canvas", {
    class: "teamsim-map", role: "img", tabindex: "0", "aria-label": "Team map: no state yet", "aria-describedby": help.id,
  }));
  const whose = h("select", { id: uid("whose") }, h("option", { value: "" }, "the whole team"));
  const imagedBox = h("input", { type: "checkbox", checked: true });
  const agentsBox = h("input", { type: "checkbox", checked: true });
  const gotosBox = h("input", { type: "checkbox", checked: true });
  const legend = h("ul", { class: "teamsim-legend", "aria-label": "Agents on the map" });
  const picked = h("p", { class: "hint", role: "status" });
  const element = h("section", { class: "panel teamsim-map-panel", "aria-labelledby": "teamsim-map-title" },
    h("div", { class: "row center teamsim-layers" },
      h("h2", { id: "teamsim-map-title" }, "Team map"),
      h("label", { for: whose.id }, "Map of"), whose,
      h("label", { class: "check" }, imagedBox, "pictures taken"),
      h("label", { class: "check" }, agentsBox, "agents"),
      h("label", { class: "check" }, gotosBox, "gotos")),
    h("div", { class: "teamsim-map-row" },
      canvas,
      h("div", { class: "teamsim-map-side" },
        legend,
        h("p", { class: "hint" }, "Grey: unknown · white: free · tan: low passage (ground rovers only) · dark: wall · green: imaged · ✕ in an agent's colour: its goto · red ✕: the point you picked."))),
    help,
    picked);
  const ctx = /** @type {CanvasRenderingContext2D} */ (canvas.getContext("2d"));
  /** @type {any} */ let last = null;
  /** @type {[number, number] | null} */ let goal = null;
  let perMetre = 1;

  /** @param {number} x @param {number} y [m], kept on the floor */
  function pick(x, y) {
    const [rows, cols] = last.floor_shape ?? [1, 1];
    const clamp = (/** @type {number} */ v, /** @type {number} */ top) => Math.min(Math.max(v, 0), top - 0.05);
    goal = [Math.round(clamp(x, cols * last.resolution_m) * 10) / 10, Math.round(clamp(y, rows * last.resolution_m) * 10) / 10];
    redraw();
  }

  canvas.addEventListener("click", (event) => {
    if (!last) return;
    const box = canvas.getBoundingClientRect();
    const x = ((event.clientX - box.left) * (canvas.width / box.width)) / perMetre;
    const y = (canvas.height - (event.clientY - box.top) * (canvas.height / box.height)) / perMetre;
    pick(x, y);
    send();
  });
  canvas.addEventListener("keydown", (event) => {
    if (!last) return;
    const step = event.shiftKey ? 2 : 0.5;
    const moves = /** @type {Record<string, [number, number]>} */ ({ ArrowLeft: [-step, 0], ArrowRight: [step, 0], ArrowUp: [0, step], ArrowDown: [0, -step] });
    if (moves[event.key]) {
      event.preventDefault();
      const agent = last.agents?.find((/** @type {any} */ a) => a.kind !== "base") ?? last.agents?.[0];
      const [x, y] = goal ?? [agent?.pose.x ?? 0, agent?.pose.y ?? 0];
      pick(x + moves[event.key][0], y + moves[event.key][1]);
      picked.textContent = `Marker at x ${goal?.[0]} m, y ${goal?.[1]} m: press Enter to make it a goto.`;
    } else if ((event.key === "Enter" || event.key === " ") && goal) {
      event.preventDefault();
      send();
    }
  });
  function send() {
    if (!goal) return;
    picked.textContent = `Goto at x ${goal[0]} m, y ${goal[1]} m: choose the agent in the form and send it.`;
    onPick(goal[0], goal[1]);
  }
  for (const control of [whose, imagedBox, agentsBox, gotosBox]) control.addEventListener("change", redraw);

  /** @param {any} state a TeamState message */
  function draw(state) {
    const agents = /** @type {any[]} */ (state.agents ?? []);
    const names = agents.map((a) => a.name).join(",");
    if (names !== whose.dataset.names) {
      whose.dataset.names = names;
      const keep = /** @type {HTMLSelectElement} */ (whose).value;
      whose.replaceChildren(h("option", { value: "" }, "the whole team"), ...agents.map((a) => h("option", { value: a.name }, `${a.name} (${a.kind})`)));
      /** @type {HTMLSelectElement} */ (whose).value = agents.some((a) => a.name === keep) ? keep : "";
    }
    last = state;
    redraw();
  }

  function redraw() {
    const state = last;
    if (!state?.agents?.length) return;
    const agents = /** @type {any[]} */ (state.agents);
    const chosen = /** @type {HTMLSelectElement} */ (whose).value;
    const sources = chosen ? agents.filter((a) => a.name === chosen) : agents;
    const occ = mergeGrids(sources.map((a) => decodeGrid(a.occupancy)));
    const img = mergeGrids(sources.map((a) => decodeGrid(a.imaging)));
    const px = CELL_PX * occ.scale;
    canvas.width = occ.w * px;
    canvas.height = occ.h * px;
    const showImaged = /** @type {HTMLInputElement} */ (imagedBox).checked;
    const picture = ctx.createImageData(occ.w, occ.h);
    for (let r = 0; r < occ.h; r += 1) {
      for (let c = 0; c < occ.w; c += 1) {
        const code = occ.cells[r * occ.w + c];
        let rgb = OCCUPANCY_RGB[code] ?? OCCUPANCY_RGB[0];
        const ir = Math.min(img.h - 1, Math.floor((r * occ.scale) / img.scale));
        const ic = Math.min(img.w - 1, Math.floor((c * occ.scale) / img.scale));
        if (showImaged && img.cells[ir * img.w + ic] && code !== 3) rgb = IMAGED_RGB;
        picture.data.set([rgb[0], rgb[1], rgb[2], 255], ((occ.h - 1 - r) * occ.w + c) * 4); // north up
      }
    }
    const small = new OffscreenCanvas(occ.w, occ.h);
    /** @type {OffscreenCanvasRenderingContext2D} */ (small.getContext("2d")).putImageData(picture, 0, 0);
    ctx.imageSmoothingEnabled = false;
    ctx.drawImage(small, 0, 0, canvas.width, canvas.height);
    perMetre = px / (state.resolution_m * occ.scale);
    if (/** @type {HTMLInputElement} */ (agentsBox).checked) {
      agents.forEach((agent, k) => {
        const x = agent.pose.x * perMetre;
        const y = canvas.height - agent.pose.y * perMetre;
        ctx.fillStyle = AGENT_COLOURS[k % AGENT_COLOURS.length];
        ctx.strokeStyle = ctx.fillStyle;
        ctx.beginPath();
        ctx.arc(x, y, 6, 0, 2 * Math.PI);
        ctx.fill();
        ctx.lineWidth = 2;
        ctx.beginPath();
        ctx.moveTo(x, y);
        ctx.lineTo(x + 12 * Math.cos(agent.pose.heading), y - 12 * Math.sin(agent.pose.heading));
        ctx.stroke();
        ctx.fillStyle = "#222";
        ctx.font = "bold 12px system-ui";
        ctx.fillText(agent.name, x + 8, y - 8);
      });
    }
    if (/** @type {HTMLInputElement} */ (gotosBox).checked) {
      const live = /** @type {any[]} */ (state.base_pool ?? []).filter((c) =>
        c.kind === "goto" && c.params?.x !== undefined && ["pending", "active", "preempted"].includes(c.status));
      for (const c of live) {
        const k = Math.max(0, agents.findIndex((a) => a.name === c.agent));
        cross(c.params.x * perMetre, canvas.height - c.params.y * perMetre, AGENT_COLOURS[k % AGENT_COLOURS.length], 2, 5);
      }
    }
    if (goal) cross(goal[0] * perMetre, canvas.height - goal[1] * perMetre, "#c92a2a", 3, 7);
    const pct = (/** @type {number} */ v) => `${Math.round(100 * v)}%`;
    legend.replaceChildren(...agents.map((agent, k) => {
      const dot = h("span", { class: "teamsim-dot" });
      dot.style.background = AGENT_COLOURS[k % AGENT_COLOURS.length];
      const active = agent.active ? `${agent.active.kind}` : "idle";
      return h("li", { "data-agent": agent.name }, dot, " ", h("strong", null, agent.name), ` (${agent.kind}): ${active} · battery ${pct(agent.battery)} · knows ${pct(agent.occupancy_known)}`);
    }));
    canvas.setAttribute("aria-label", `Team map of ${chosen || "the whole team"}: ${agents.map((a) => `${a.name} at x ${a.pose.x.toFixed(1)} m, y ${a.pose.y.toFixed(1)} m`).join("; ")}`);
  }

  /** An ✕ at (x, y) [px]. @param {number} x @param {number} y @param {string} colour @param {number} width @param {number} size */
  function cross(x, y, colour, width, size) {
    ctx.strokeStyle = colour;
    ctx.lineWidth = width;
    ctx.beginPath();
    ctx.moveTo(x - size, y - size);
    ctx.lineTo(x + size, y + size);
    ctx.moveTo(x + size, y - size);
    ctx.lineTo(x - size, y + size);
    ctx.stroke();
  }

  return { element, draw };
}
