/**
 * The yard map on a canvas: walls, obstacles, landmarks (spheres in their colour, AprilTags),
 * the fixed cameras, the start, a scale bar; the rover's path and pose from `/odom`, from
 * `/localization/pose` (with its 95 % uncertainty ellipse), from the run's recorded events,
 * and (teachers) the simulator's true pose; a script's preview as a ghost path with its first
 * problem marked. Zoom with the wheel or the buttons, pan by dragging; a click (no drag) picks
 * a point. Metres, x east, y north, headings counter-clockwise from east.
 */

import { h } from "../dom.js";
import { ellipseOf } from "./geometry.js";

const MARGIN_PX = 24;
const MAX_PATH_POINTS = 5000;
const MIN_STEP_M = 0.02; // a path point only when the rover moved this far
const CLICK_SLOP_PX = 5;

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

/** Pose {x, y, heading} (m, m, rad) of an Odometry, PoseStamped or PoseWithCovarianceStamped message. @param {any} msg */
export function poseOf(msg) {
  const pose = msg?.pose?.pose ?? msg?.pose;
  if (!pose?.position) return null;
  const q = pose.orientation ?? { x: 0, y: 0, z: 0, w: 1 };
  return { x: Number(pose.position.x), y: Number(pose.position.y), heading: yawOf(q) };
}

/**
 * The position's standard deviation (m) of a PoseWithCovarianceStamped, or 0 where it has no
 * covariance. @param {any} msg
 */
export function positionStd(msg) {
  const cov = msg?.pose?.covariance;
  if (!Array.isArray(cov) || cov.length < 8) return 0;
  return Math.sqrt(Math.max(Number(cov[0]) || 0, Number(cov[7]) || 0));
}

/** A "nice" scale bar length (1, 2 or 5 times a power of ten) near `metres`. @param {number} metres */
export function niceLength(metres) {
  const power = 10 ** Math.floor(Math.log10(metres));
  const unit = [5, 2, 1].find((f) => f * power <= metres) ?? 1;
  return unit * power;
}

/** @typedef {{x: number, y: number, heading: number}} Pose2 */

/** @param {{yard: any, onPick?: (x: number, y: number) => void}} args yard: the yard document */
export function yardMap({ yard, onPick }) {
  const title = yard?.title ?? "the yard";
  const canvas = /** @type {HTMLCanvasElement} */ (h("canvas", { role: "img", class: "map", "aria-label": `Map of ${title}` }));
  const readouts = { odom: h("span", null, "Pose: not reported yet."), loc: h("span"), truth: h("span"), record: h("span") };
  const readout = h("p", { class: "pose", id: "pose-readout", "aria-live": "off" }, readouts.record, " ", readouts.odom, " ", readouts.loc, " ", readouts.truth);
  const zoomIn = h("button", { type: "button", class: "secondary small", "aria-label": "Zoom in" }, "+");
  const zoomOut = h("button", { type: "button", class: "secondary small", "aria-label": "Zoom out" }, "−");
  const fit = h("button", { type: "button", class: "secondary small" }, "Fit");
  const legend = h("p", { class: "legend hint" },
    h("span", { class: "swatch odom" }), " odometry ", h("span", { class: "swatch loc" }), " localization ",
    h("span", { class: "swatch rec" }), " recorded ", h("span", { class: "swatch ghost" }), " preview ", h("span", { class: "swatch cam" }), " yard camera");
  const element = h("section", { class: "panel map-panel", "aria-labelledby": "map-title" },
    h("div", { class: "row center spread" }, h("h2", { id: "map-title" }, yard?.title ?? "Yard"), h("span", { class: "map-tools" }, zoomIn, zoomOut, fit)),
    h("div", { class: "map-frame" }, canvas), readout, legend,
    onPick ? h("p", { class: "hint" }, "Click the map to add a “goto” step to the script there.") : null);

  const size = Array.isArray(yard?.size) ? yard.size : [10, 10];
  // a localization as uncertain as the whole yard is no fix: before its first one the rover
  // reports (0, 0) with a standard deviation of 100 m
  const noFixStd = Math.max(size[0], size[1]);
  const ctx = /** @type {CanvasRenderingContext2D} */ (canvas.getContext("2d"));
  let cssWidth = 400;
  let cssHeight = 400;
  let dpr = window.devicePixelRatio || 1;
  // the view: metres per pixel follows from the fit scale and the zoom; centre in metres
  let zoom = 1;
  let centre = [size[0] / 2, size[1] / 2];

  /** @type {Record<string, {points: number[][], pose: Pose2 | null, colour: string, cov?: number[] | null}>} */
  const tracks = {
    record: { points: [], pose: null, colour: "#2f9e44" },
    odom: { points: [], pose: null, colour: "#d9480f" },
    loc: { points: [], pose: null, colour: "#1864ab", cov: null },
    truth: { points: [], pose: null, colour: "#862e9c" },
  };
  /** @type {{points: any[], problem: any} | null} */
  let ghost = null;
  let pending = false;

  const fitScale = () => Math.min((cssWidth - 2 * MARGIN_PX) / size[0], (cssHeight - 2 * MARGIN_PX) / size[1]);
  const scale = () => fitScale() * zoom;
  const px = (/** @type {number} */ x) => cssWidth / 2 + (x - centre[0]) * scale();
  const py = (/** @type {number} */ y) => cssHeight / 2 - (y - centre[1]) * scale();
  const worldOf = (/** @type {number} */ u, /** @type {number} */ v) => [centre[0] + (u - cssWidth / 2) / scale(), centre[1] - (v - cssHeight / 2) / scale()];

  function resize() {
    const width = Math.max(200, Math.round(canvas.parentElement?.clientWidth || 400));
    const height = Math.round(Math.min(width * (size[1] / size[0]), Math.max(220, window.innerHeight * 0.55)));
    if (width === cssWidth && height === cssHeight && dpr === (window.devicePixelRatio || 1)) return;
    cssWidth = width;
    cssHeight = height;
    dpr = window.devicePixelRatio || 1;
    canvas.width = Math.round(cssWidth * dpr);
    canvas.height = Math.round(cssHeight * dpr);
    canvas.style.width = `${cssWidth}px`; // CSSOM, allowed by the CSP (unlike style attributes)
    canvas.style.height = `${cssHeight}px`;
    schedule();
  }

  /** @param {number[][]} points @param {boolean} close */
  function pathOf(points, close) {
    ctx.beginPath();
    points.forEach(([x, y], i) => (i ? ctx.lineTo(px(x), py(y)) : ctx.moveTo(px(x), py(y))));
    if (close) ctx.closePath();
  }

  /** @param {Pose2} pose @param {string} colour @param {number} length */
  function arrow(pose, colour, length) {
    const { x, y, heading } = pose;
    const at = (/** @type {number} */ angle, /** @type {number} */ r) => [px(x) + Math.cos(heading + angle) * r, py(y) - Math.sin(heading + angle) * r];
    const [tip, left, right] = [at(0, length), at(2.5, length * 0.6), at(-2.5, length * 0.6)];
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

  function drawYard() {
    ctx.fillStyle = "#e9e4dc";
    ctx.fillRect(0, 0, cssWidth, cssHeight);
    ctx.fillStyle = "#f1e3cf";
    ctx.fillRect(px(0), py(size[1]), size[0] * scale(), size[1] * scale());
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
        ctx.arc(px(mark.x), py(mark.y), Math.max(5, ((mark.diameter ?? 0.2) / 2) * scale()), 0, 2 * Math.PI);
        ctx.fillStyle = mark.color?.hsv ? hsvToCss(mark.color.hsv) : "#c00";
        ctx.fill();
        ctx.strokeStyle = "#222";
        ctx.lineWidth = 1;
        ctx.stroke();
      } else {
        const half = Math.max(5, ((mark.size ?? 0.16) / 2) * scale());
        ctx.fillStyle = "#111";
        ctx.fillRect(px(mark.x) - half, py(mark.y) - half, 2 * half, 2 * half);
        ctx.fillStyle = "#fff";
        ctx.fillRect(px(mark.x) - half / 2, py(mark.y) - half / 2, half, half);
      }
      ctx.fillStyle = "#333";
      ctx.font = "11px system-ui, sans-serif";
      const label = String(mark.id ?? "");
      const width = ctx.measureText(label).width;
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
  }

  function drawGhost() {
    if (!ghost?.points?.length) return;
    ctx.setLineDash([6, 4]);
    pathOf(ghost.points.map((/** @type {any} */ p) => [p.x, p.y]), false);
    ctx.strokeStyle = "rgba(33, 37, 41, 0.7)";
    ctx.lineWidth = 2;
    ctx.stroke();
    ctx.setLineDash([]);
    const end = ghost.points[ghost.points.length - 1];
    arrow({ x: end.x, y: end.y, heading: (end.heading_deg * Math.PI) / 180 }, "rgba(33, 37, 41, 0.6)", 12);
    if (ghost.problem) {
      const { x, y } = ghost.problem;
      ctx.beginPath();
      ctx.arc(px(x), py(y), 9, 0, 2 * Math.PI);
      ctx.strokeStyle = "#c92a2a";
      ctx.lineWidth = 3;
      ctx.stroke();
      ctx.beginPath();
      ctx.moveTo(px(x) - 6, py(y) - 6), ctx.lineTo(px(x) + 6, py(y) + 6);
      ctx.moveTo(px(x) + 6, py(y) - 6), ctx.lineTo(px(x) - 6, py(y) + 6);
      ctx.stroke();
    }
  }

  function drawScaleBar() {
    const metres = niceLength((cssWidth * 0.25) / scale());
    const length = metres * scale();
    const x0 = 12;
    const y0 = cssHeight - 12;
    ctx.fillStyle = "rgba(255, 255, 255, 0.85)";
    ctx.fillRect(x0 - 6, y0 - 20, length + 60, 26);
    ctx.strokeStyle = "#222";
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(x0, y0 - 6), ctx.lineTo(x0, y0), ctx.lineTo(x0 + length, y0), ctx.lineTo(x0 + length, y0 - 6);
    ctx.stroke();
    ctx.fillStyle = "#222";
    ctx.font = "12px system-ui, sans-serif";
    ctx.fillText(metres >= 1 ? `${metres} m` : `${Math.round(metres * 100)} cm`, x0 + length + 6, y0 - 2);
  }

  function draw() {
    pending = false;
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    drawYard();
    drawGhost();
    for (const track of Object.values(tracks)) {
      if (track.points.length > 1) {
        pathOf(track.points, false);
        ctx.strokeStyle = track.colour;
        ctx.lineWidth = 2;
        ctx.stroke();
      }
      if (track.cov && track.pose) {
        const e = ellipseOf(track.cov);
        if (e) {
          ctx.beginPath();
          ctx.ellipse(px(track.pose.x), py(track.pose.y), Math.max(2, e.a * scale()), Math.max(2, e.b * scale()), -e.angle, 0, 2 * Math.PI);
          ctx.fillStyle = "rgba(24, 100, 171, 0.15)";
          ctx.fill();
          ctx.strokeStyle = track.colour;
          ctx.lineWidth = 1;
          ctx.stroke();
        }
      }
      if (track.pose) arrow(track.pose, track.colour, 14);
    }
    drawScaleBar();
  }

  function schedule() {
    if (!pending) {
      pending = true;
      requestAnimationFrame(draw);
    }
  }

  /** @param {number} factor @param {number} [u] @param {number} [v] zoom about this canvas point */
  function zoomBy(factor, u = cssWidth / 2, v = cssHeight / 2) {
    const before = worldOf(u, v);
    zoom = Math.min(20, Math.max(0.5, zoom * factor));
    const after = worldOf(u, v);
    centre = [centre[0] + before[0] - after[0], centre[1] + before[1] - after[1]];
    schedule();
  }
  zoomIn.addEventListener("click", () => zoomBy(1.5));
  zoomOut.addEventListener("click", () => zoomBy(1 / 1.5));
  fit.addEventListener("click", () => ((zoom = 1), (centre = [size[0] / 2, size[1] / 2]), schedule()));
  canvas.addEventListener("wheel", (event) => {
    event.preventDefault();
    const box = canvas.getBoundingClientRect();
    zoomBy(event.deltaY < 0 ? 1.2 : 1 / 1.2, event.clientX - box.left, event.clientY - box.top);
  }, { passive: false });
  /** @type {{x: number, y: number, centre: number[], moved: boolean, id: number} | null} */
  let drag = null;
  canvas.addEventListener("pointerdown", (event) => {
    drag = { x: event.clientX, y: event.clientY, centre: [...centre], moved: false, id: event.pointerId };
    canvas.setPointerCapture(event.pointerId);
  });
  canvas.addEventListener("pointermove", (event) => {
    if (!drag || drag.id !== event.pointerId) return;
    const dx = event.clientX - drag.x;
    const dy = event.clientY - drag.y;
    if (!drag.moved && Math.hypot(dx, dy) < CLICK_SLOP_PX) return;
    drag.moved = true;
    centre = [drag.centre[0] - dx / scale(), drag.centre[1] + dy / scale()];
    schedule();
  });
  canvas.addEventListener("pointerup", (event) => {
    const was = drag;
    drag = null;
    if (!was || was.moved || !onPick) return;
    const box = canvas.getBoundingClientRect();
    const [x, y] = worldOf(event.clientX - box.left, event.clientY - box.top);
    if (x >= 0 && y >= 0 && x <= size[0] && y <= size[1]) onPick(Math.round(x * 100) / 100, Math.round(y * 100) / 100);
  });
  canvas.addEventListener("pointercancel", () => (drag = null));

  const observer = new ResizeObserver(() => resize());

  /** @param {string} which @param {Pose2} pose */
  function describe(which, pose) {
    const deg = Math.round(((pose.heading * 180) / Math.PI + 360) % 360);
    const text = `x ${pose.x.toFixed(2)} m, y ${pose.y.toFixed(2)} m, heading ${deg}°`;
    const words = { odom: "Odometry", loc: "Localization", truth: "True pose", record: "Last known pose" };
    readouts[/** @type {keyof typeof readouts} */ (which)].textContent = `${/** @type {any} */ (words)[which]}: ${text}.`;
    canvas.setAttribute("aria-label", `Map of ${title}; rover at ${text}`);
  }

  /** @param {string} which @param {Pose2} pose */
  function addPoint(which, pose) {
    const track = tracks[which];
    const last = track.points[track.points.length - 1];
    if (!last || Math.hypot(pose.x - last[0], pose.y - last[1]) >= MIN_STEP_M) {
      track.points.push([pose.x, pose.y]);
      if (track.points.length > MAX_PATH_POINTS) track.points.splice(0, track.points.length - MAX_PATH_POINTS);
    }
    track.pose = pose;
  }

  return {
    element,
    /** Start sizing to the page (call once the map is in the document). */
    attach() {
      observer.observe(/** @type {Element} */ (canvas.parentElement));
      resize();
      draw();
    },
    /**
     * A live pose message; false if it was not taken (no pose, or a localization without a
     * fix: the last fix stays on the map). @param {"odom" | "loc" | "truth"} which @param {any} msg
     */
    addPose(which, msg) {
      const pose = poseOf(msg);
      if (!pose || !Number.isFinite(pose.x) || !Number.isFinite(pose.y)) return false;
      if (which === "loc" && positionStd(msg) > noFixStd) {
        const last = tracks.loc.pose;
        readouts.loc.textContent = last
          ? `Localization: no fix now (last fix x ${last.x.toFixed(2)} m, y ${last.y.toFixed(2)} m).`
          : "Localization: no fix yet (looking for landmarks).";
        return false;
      }
      addPoint(which, pose);
      if (which === "loc") tracks.loc.cov = Array.isArray(msg?.pose?.covariance) ? msg.pose.covariance : null;
      if (which === "odom" && !readouts.odom.textContent?.startsWith("Odometry")) readouts.odom.textContent = "";
      describe(which, pose);
      schedule();
      return true;
    },
    /** The recorded path (poses of the run's events, {x, y, theta}), replacing what was drawn. @param {any[]} points */
    setRecordPath(points) {
      tracks.record.points = [];
      tracks.record.pose = null;
      for (const p of points) addPoint("record", { x: p.x, y: p.y, heading: p.theta });
      if (tracks.record.pose) {
        describe("record", tracks.record.pose);
        if (!tracks.odom.pose) readouts.odom.textContent = "";
      }
      schedule();
    },
    /**
     * The recorded telemetry of the run (the record's `track`: source -> [[t, x, y, theta,
     * sigma_xy, sigma_theta], ...]), drawn as the live tracks so far; live poses go on from it.
     * @param {Record<string, number[][]>} track
     */
    setTrack(track) {
      for (const [source, which] of [["odom", "odom"], ["estimate", "loc"], ["truth", "truth"]]) {
        // [t, x, y, theta, sigma_xy, sigma_theta]: localizations without a fix are left out
        const points = track?.[source]?.filter((/** @type {number[]} */ p) => !(p[4] > noFixStd));
        if (!Array.isArray(points) || !points.length) continue;
        tracks[which].points = [];
        for (const [, x, y, theta] of points) addPoint(which, { x, y, heading: theta });
        const last = points[points.length - 1];
        if (which === "loc") {
          const cov = new Array(36).fill(0);
          [cov[0], cov[7], cov[35]] = [last[4] ** 2, last[4] ** 2, last[5] ** 2];
          tracks.loc.cov = cov;
        }
        describe(which, /** @type {Pose2} */ (tracks[which].pose));
      }
      if (tracks.odom.pose || tracks.loc.pose) readouts.record.textContent = "";
      schedule();
    },
    /** Clear the live tracks (a replay draws them anew). */
    clearLive() {
      for (const key of ["odom", "loc", "truth"]) (tracks[key].points = [], (tracks[key].pose = null));
      schedule();
    },
    /** The preview of a script, or null to clear it. @param {{points: any[], problem: any} | null} value */
    setGhost(value) {
      ghost = value;
      schedule();
    },
    lastPose: () => tracks.loc.pose ?? tracks.odom.pose ?? tracks.record.pose,
    destroy: () => observer.disconnect(),
  };
}
