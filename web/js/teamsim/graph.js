/**
 * The link graphs, one per channel (HF, UHF, optical): who can send to whom right now and at
 * what rate (Shannon-Hartley capacity above the channel's minimum), drawn over the floor at
 * the agents' poses, and listed in a table.
 */

import { h, replace, table } from "../dom.js";
import { AGENT_COLOURS } from "./grids.js";

export const CHANNELS = [
  { key: "hf", label: "HF", colour: "#b9770e" },
  { key: "uhf", label: "UHF", colour: "#1f5fbf" },
  { key: "optical", label: "Optical", colour: "#16a085" },
];
const WIDTH = 260;

/** A rate for people: 950 bit/s, 64 kbit/s, 12 Mbit/s. @param {number} bps */
export function formatRate(bps) {
  if (!Number.isFinite(bps)) return "–";
  if (bps >= 1e9) return `${(bps / 1e9).toFixed(1)} Gbit/s`;
  if (bps >= 1e6) return `${(bps / 1e6).toFixed(1)} Mbit/s`;
  if (bps >= 1e3) return `${(bps / 1e3).toFixed(1)} kbit/s`;
  return `${Math.round(bps)} bit/s`;
}

export function linkGraphs() {
  const views = CHANNELS.map((channel) => {
    const canvas = /** @type {HTMLCanvasElement} */ (h("canvas", { class: "teamsim-graph", role: "img", "aria-label": `${channel.label} links` }));
    const caption = h("figcaption", null, `${channel.label}: no links yet`);
    const rates = h("div", { class: "teamsim-rates" });
    return { channel, canvas, caption, rates, element: h("figure", { class: "teamsim-figure" }, caption, canvas, rates) };
  });
  const element = h("div", { class: "teamsim-graphs" }, views.map((v) => v.element));

  /**
   * @param {any} state a TeamState message
   */
  function draw(state) {
    const [rows, cols] = state.floor_shape ?? [1, 1];
    const widthM = cols * state.resolution_m;
    const heightM = rows * state.resolution_m;
    const perMetre = WIDTH / Math.max(widthM, 1e-9);
    const agents = /** @type {any[]} */ (state.agents ?? []);
    const at = new Map(agents.map((a, k) => [a.name, { x: a.pose.x * perMetre, y: (heightM - a.pose.y) * perMetre, k }]));
    for (const view of views) {
      const { canvas, channel } = view;
      canvas.width = WIDTH;
      canvas.height = Math.max(40, Math.round(heightM * perMetre));
      const ctx = /** @type {CanvasRenderingContext2D} */ (canvas.getContext("2d"));
      ctx.fillStyle = "#f4f5f7";
      ctx.fillRect(0, 0, canvas.width, canvas.height);
      const edges = /** @type {any[]} */ ((state.links ?? {})[channel.key] ?? []);
      ctx.strokeStyle = channel.colour;
      for (const edge of edges) {
        const a = at.get(edge.from);
        const b = at.get(edge.to);
        if (!a || !b) continue;
        ctx.lineWidth = 1 + Math.min(4, Math.log10(Math.max(edge.rate_bps, 10)) - 2);
        ctx.beginPath();
        ctx.moveTo(a.x, a.y);
        ctx.lineTo(b.x, b.y);
        ctx.stroke();
      }
      ctx.font = "11px sans-serif";
      for (const [name, p] of at) {
        ctx.fillStyle = AGENT_COLOURS[p.k % AGENT_COLOURS.length];
        ctx.beginPath();
        ctx.arc(p.x, p.y, 4, 0, 2 * Math.PI);
        ctx.fill();
        ctx.fillText(name, p.x + 6, p.y - 4);
      }
      const best = Math.max(0, ...edges.map((e) => e.rate_bps));
      replace(view.caption, `${channel.label}: ${edges.length} link${edges.length === 1 ? "" : "s"}`, edges.length ? `, best ${formatRate(best)}` : "");
      canvas.setAttribute("aria-label", `${channel.label} links: ${edges.length}`);
      replace(view.rates, table(`${channel.label} links and their rates`, ["From", "To", "Rate"],
        edges.map((e) => [e.from, e.to, formatRate(e.rate_bps)]), `No ${channel.label} link just now.`));
    }
  }

  return { element, draw };
}
