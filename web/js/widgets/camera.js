/**
 * The latest camera picture: `sensor_msgs/CompressedImage` (JPEG, base64 in rosbridge JSON)
 * from `/camera/NAME/image/compressed`; the camera is chosen from the rover's own ("front")
 * and the yard's fixed cameras. Pictures are painted newest-wins (one decoding at a time), and
 * the full-quality pictures a `capture` step takes are kept below it (`addPicture`: the
 * server's stored picture, once it has come down the mission's downlink).
 */

import { h, replace } from "../dom.js";
import { formatClock } from "../format.js";
import { timeMs } from "./link-state.js";

const TYPE = "sensor_msgs/CompressedImage";
// a ROS name holds no '-': the yard camera "north-east" is on /camera/north_east/...
export const topicOf = (/** @type {string} */ name) => `/camera/${name.replaceAll("-", "_")}/image/compressed`;

/** Bytes (a base64 string, or a list of numbers) as a data: URL. @param {any} msg */
export function imageUrl(msg) {
  const format = String(msg?.format ?? "jpeg").toLowerCase();
  const mime = format.includes("png") ? "image/png" : "image/jpeg";
  let data = msg?.data;
  if (Array.isArray(data)) {
    let binary = "";
    for (let i = 0; i < data.length; i += 0x8000) binary += String.fromCharCode(...data.slice(i, i + 0x8000));
    data = btoa(binary);
  }
  return typeof data === "string" && data ? `data:${mime};base64,${data}` : null;
}

/**
 * @param {{names: string[], subscribe: (topic: string, type: string, cb: (msg: any) => void, options?: {replay?: boolean}) => () => void}} args
 */
export function cameraView({ names, subscribe }) {
  const choice = /** @type {HTMLSelectElement} */ (h("select", { id: "camera-choice" }));
  const picture = /** @type {HTMLImageElement} */ (h("img", { class: "camera", alt: "No picture yet", hidden: true }));
  const caption = h("figcaption", null, "No picture has arrived yet.");
  /** @type {() => void} */
  let unsubscribe = () => {};
  const known = new Set();
  const captures = h("ul", { class: "captures", "aria-label": "Pictures taken", hidden: true });

  /** @param {string[]} more */
  function addNames(more) {
    for (const name of more) {
      if (known.has(name)) continue;
      known.add(name);
      choice.append(h("option", { value: name }, name));
    }
  }

  function watch() {
    unsubscribe();
    const name = choice.value;
    picture.hidden = true;
    replace(caption, `Waiting for a picture from ${name}…`);
    unsubscribe = subscribe(topicOf(name), TYPE, (msg) => {
      const url = imageUrl(msg);
      if (!url) return;
      received += 1;
      picture.dataset.received = String(received);
      const stampMs = timeMs(msg.header?.stamp);
      const when = Number.isFinite(stampMs) ? new Date(stampMs) : new Date();
      // newest wins: a frame that arrives while the last one decodes replaces it
      latest = { url, name, when };
      if (!painting) paint();
    }, { replay: true });
  }

  /** @type {{url: string, name: string, when: Date} | null} */
  let latest = null;
  let painting = false;
  let painted = 0;
  let received = 0; // pictures that came, painted or passed over by a newer one
  function paint() {
    const next = latest;
    latest = null;
    if (!next) return;
    painting = true;
    picture.src = next.url;
    picture.alt = `Latest picture from camera ${next.name}, taken at ${formatClock(next.when)}`;
    picture.hidden = false;
    replace(caption, `${next.name} · taken ${formatClock(next.when)} · received ${formatClock(new Date())}`);
    picture.decode().catch(() => {}).finally(() => {
      painted += 1;
      picture.dataset.painted = String(painted);
      painting = false;
      // at once, not a frame later: a frame's wait is long enough on a busy machine for the
      // next picture to replace this one unseen
      if (latest) paint();
    });
  }

  const shown = new Set();
  /**
   * A full-quality picture the rover took (`capture`), as the server keeps it: in the strip
   * below, newest first, each a link to the whole picture.
   * @param {{name: string, url: string, camera: string, stamp: number | null, received_at: string}} kept
   */
  function addPicture(kept) {
    if (shown.has(kept.name)) return;
    shown.add(kept.name);
    const when = new Date(kept.stamp ? kept.stamp * 1000 : kept.received_at);
    captures.hidden = false;
    captures.prepend(h("li", null, h("a", { href: kept.url, download: `capture-${kept.camera}-${kept.name}.jpg` },
      h("img", { src: kept.url, alt: `Picture taken by ${kept.camera} at ${formatClock(when)}`, class: "capture", width: 160, height: 120 })),
      h("span", null, `${kept.camera} ${formatClock(when)}`)));
  }

  addNames(names);
  choice.addEventListener("change", watch);
  const element = h("section", { class: "panel camera-panel", "aria-labelledby": "camera-title" },
    h("div", { class: "row center spread" }, h("h2", { id: "camera-title" }, "Camera"),
      h("span", { class: "camera-choice" }, h("label", { for: "camera-choice" }, "Camera"), " ", choice)),
    h("figure", null, h("div", { class: "camera-frame" }, picture), caption),
    captures);
  if (names.length) watch();
  return {
    element,
    addNames,
    addPicture,
    destroy: () => unsubscribe(),
  };
}
