/**
 * The yard map on a canvas: walls, obstacles, landmarks (spheres in their colour, AprilTags),
 * the fixed cameras, the start, and the rover's path and pose from `/odom` and from
 * `/localization/pose`. Metres, x east, y north, headings counter-clockwise from east.
 */

import { h } from "../dom.js";

const CSS_SIZE = 520;
const MARGIN_PX = 24;
const MAX_PATH_POINTS = 5000;
const MIN_STEP_M = 0.02; // a path point only when the rover moved this far

/** OpenCV HSV (H 0..179, S and V 0..255) as a CSS colour. @param {number[]} hsv */
export function hsvToCss([hue, sat, val]) {
  const hh = (hue * 2) / 60;
  const s = sat / 255;
  const v = val / 255;
  const c = v * s;
  const x = c * (1 - Math.abs((hh % 2) - 1));
  const [r, g, b] = hh < 1 ? [c, x, 0] : hh < 2 ? [x, c, 0] : hh < 3 ? [0, c, x] : hh < 4 ? [0, x, c] : hh < 5 ? [x, 0, c] : [c, 0, x];
  const m = v - c;
  const to255 = (/** @type {number} */ u) => Math.round((u + m) * 255);
  return `rgb(${to255(r)}, ${to255(g)}, ${to255(b)})`;
}

/** Heading (rad) of a quaternion {x, y, z, w}. @param {{x: number, y: number, z: number, w: number}} q */
export function yawOf(q) {
  return Math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z));
}

/** Pose {x, y, heading} (m, m, rad) of an Odometry or PoseWithCovarianceStamped message. @param {any} msg */
export function poseOf(msg) {
  const pose = msg?.pose?.pose ?? msg?.pose;
  if (!pose?.position) return null;
  const q = pose.orientation ?? { x: 0, y: 0, z: 0, w: 1 };
  return { x: Number(pose.position.x), y: Number(pose.position.y), heading: yawOf(q) };
}

/** @param {{yard: any}} args yard: the yard document (`map` of GET /api/yards/{id}) */
export function yardMap({ yard }) {
  const canvas = /** @type {HTMLCanvasElement} */ (h("canvas", { role: "img", class: "map", "aria-label": `Map of ${yard?.title ?? "the yard"}` }));
  const readouts = { odom: h("span", null, "Pose: not reported yet."), loc: h("span") };
  const readout = h("p", { class: "pose", id: "pose-readout" }, readouts.odom, " ", readouts.loc);
  const legend = h("p", { class: "legend hint" },
    h("span", { class: "swatch odom" }), " odometry  ", h("span", { class: "swatch loc" }), " localization  ", h("span", { class: "swatch cam" }), " yard camera");
  const element = h("section", { class: "panel map-panel", "aria-labelledby": "map-title" },
    h("h2", { id: "map-title" }, yard?.title ?? "Yard"), canvas, readout, legend);

  const size = Array.isArray(yard?.size) ? yard.size : [10, 10];
  const dpr = window.devicePixelRatio || 1;
  const scale = (CSS_SIZE - 2 * MARGIN_PX) / Math.max(size[0], size[1]);
  const cssWidth = size[0] * scale + 2 * MARGIN_PX;
  const cssHeight = size[1] * scale + 2 * MARGIN_PX;
  canvas.width = Math.round(cssWidth * dpr);
  canvas.height = Math.round(cssHeight * dpr);
  canvas.style.width = `${cssWidth}px`; // CSSOM, allowed by the CSP (unlike style attributes)
  const ctx = /** @type {CanvasRenderingContext2D} */ (canvas.getContext("2d"));

  /** @type {Record<string, {points: number[][], pose: {x: number, y: number, heading: number} | null, colour: string}>} */
  const tracks = {
    odom: { points: [], pose: null, colour: "#d9480f" },
    loc: { points: [], pose: null, colour: "#1864ab" },
  };
  let pending = false;

  const px = (/** @type {number} */ x) => MARGIN_PX + x * scale;
  const py = (/** @type {number} */ y) => MARGIN_PX + (size[1] - y) * scale;

  /** @param {number[][]} points @param {boolean} close */
  function pathOf(points, close) {
    ctx.beginPath();
    points.forEach(([x, y], i) => (i ? ctx.lineTo(px(x), py(y)) : ctx.moveTo(px(x), py(y))));
    if (close) ctx.closePath();
  }

  /** @param {{x: number, y: number, heading: number}} pose @param {string} colour @param {number} length */
  function arrow(pose, colour, length) {
    const { x, y, heading } = pose;
    const tip = [px(x) + Math.cos(heading) * length, py(y) - Math.sin(heading) * length];
    const left = [px(x) + Math.cos(heading + 2.5) * length * 0.6, py(y) - Math.sin(heading + 2.5) * length * 0.6];
    const right = [px(x) + Math.cos(heading - 2.5) * length * 0.6, py(y) - Math.sin(heading - 2.5) * length * 0.6];
    ctx.beginPath();
    ctx.moveTo(tip[0], tip[1]);
    ctx.lineTo(left[0], left[1]);
    ctx.lineTo(right[0], right[1]);
    ctx.closePath();
    ctx.fillStyle = colour;
    ctx.fill();
    ctx.strokeStyle = "#fff";
    ctx.lineWidth = 1.5;
    ctx.stroke();
  }

  function draw() {
    pending = false;
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = "#f1e3cf";
    ctx.fillRect(0, 0, cssWidth, cssHeight);
    ctx.strokeStyle = "rgba(120, 80, 40, 0.15)";
    ctx.lineWidth = 1;
    for (let x = 0; x <= size[0]; x += 1) (ctx.beginPath(), ctx.moveTo(px(x), py(0)), ctx.lineTo(px(x), py(size[1])), ctx.stroke());
    for (let y = 0; y <= size[1]; y += 1) (ctx.beginPath(), ctx.moveTo(px(0), py(y)), ctx.lineTo(px(size[0]), py(y)), ctx.stroke());
    for (const obstacle of yard?.obstacles ?? []) {
      pathOf(obstacle.polygon, true);
      ctx.fillStyle = "#8d6e63";
      ctx.fill();
    }
    ctx.strokeStyle = "#3e2723";
    ctx.lineWidth = 3;
    for (const wall of yard?.walls ?? []) (pathOf(wall, false), ctx.stroke());
    for (const mark of yard?.landmarks ?? []) {
      if (mark.kind === "sphere") {
        ctx.beginPath();
        ctx.arc(px(mark.x), py(mark.y), Math.max(5, ((mark.diameter ?? 0.2) / 2) * scale), 0, 2 * Math.PI);
        ctx.fillStyle = mark.color?.hsv ? hsvToCss(mark.color.hsv) : "#c00";
        ctx.fill();
        ctx.strokeStyle = "#222";
        ctx.lineWidth = 1;
        ctx.stroke();
      } else {
        const half = Math.max(5, ((mark.size ?? 0.16) / 2) * scale);
        ctx.fillStyle = "#111";
        ctx.fillRect(px(mark.x) - half, py(mark.y) - half, 2 * half, 2 * half);
        ctx.fillStyle = "#fff";
        ctx.fillRect(px(mark.x) - half / 2, py(mark.y) - half / 2, half, half);
      }
      ctx.fillStyle = "#333";
      ctx.font = "11px system-ui, sans-serif";
      const label = String(mark.id ?? "");
      const width = ctx.measureText(label).width;
      // labels stay inside the canvas: to the left of a landmark near the east wall
      const lx = px(mark.x) + 8 + width > cssWidth ? px(mark.x) - 8 - width : px(mark.x) + 8;
      ctx.fillText(label, lx, Math.max(11, py(mark.y) - 8));
    }
    for (const camera of yard?.cameras ?? []) {
      arrow({ x: camera.x, y: camera.y, heading: ((camera.heading_deg ?? 0) * Math.PI) / 180 }, "#5f3dc4", 10);
    }
    if (yard?.start) {
      ctx.beginPath();
      ctx.arc(px(yard.start.x), py(yard.start.y), 7, 0, 2 * Math.PI);
      ctx.strokeStyle = "#2b8a3e";
      ctx.lineWidth = 2;
      ctx.stroke();
    }
    for (const track of Object.values(tracks)) {
      if (track.points.length > 1) {
        pathOf(track.points, false);
        ctx.strokeStyle = track.colour;
        ctx.lineWidth = 2;
        ctx.stroke();
      }
      if (track.pose) arrow(track.pose, track.colour, 14);
    }
  }

  function schedule() {
    if (!pending) {
      pending = true;
      requestAnimationFrame(draw);
    }
  }

  /** @param {"odom" | "loc"} which @param {any} msg */
  function addPose(which, msg) {
    const pose = poseOf(msg);
    if (!pose || !Number.isFinite(pose.x) || !Number.isFinite(pose.y)) return;
    const track = tracks[which];
    const last = track.points[track.points.length - 1];
    if (!last || Math.hypot(pose.x - last[0], pose.y - last[1]) >= MIN_STEP_M) {
      track.points.push([pose.x, pose.y]);
      if (track.points.length > MAX_PATH_POINTS) track.points.splice(0, track.points.length - MAX_PATH_POINTS);
    }
    track.pose = pose;
    const deg = Math.round(((pose.heading * 180) / Math.PI + 360) % 360);
    const text = `x ${pose.x.toFixed(2)} m, y ${pose.y.toFixed(2)} m, heading ${deg}°`;
    readouts[which].textContent = `${which === "odom" ? "Odometry" : "Localization"}: ${text}.`;
    canvas.setAttribute("aria-label", `Map of ${yard?.title ?? "the yard"}; rover at ${text}`);
    schedule();
  }

  draw();
  return { element, addPose };
}
