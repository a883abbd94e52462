/**
 * The latest camera picture: `sensor_msgs/CompressedImage` (JPEG, base64 in rosbridge JSON)
 * from `/camera/NAME/image/compressed`; the camera is chosen from the rover's own ("front")
 * and the yard's fixed cameras.
 */

import { h, replace } from "../dom.js";
import { formatClock } from "../format.js";
import { timeMs } from "./link-state.js";

const TYPE = "sensor_msgs/CompressedImage";
export const topicOf = (/** @type {string} */ name) => `/camera/${name}/image/compressed`;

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
 * @param {{names: string[], subscribe: (topic: string, type: string, cb: (msg: any) => void) => () => void}} args
 */
export function cameraView({ names, subscribe }) {
  const choice = /** @type {HTMLSelectElement} */ (h("select", { id: "camera-choice" }));
  const picture = /** @type {HTMLImageElement} */ (h("img", { class: "camera", alt: "No picture yet", hidden: true }));
  const caption = h("figcaption", null, "No picture has arrived yet.");
  /** @type {() => void} */
  let unsubscribe = () => {};
  const known = new Set();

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
      const stampMs = timeMs(msg.header?.stamp);
      const when = Number.isFinite(stampMs) ? new Date(stampMs) : new Date();
      picture.src = url;
      picture.alt = `Latest picture from camera ${name}, taken at ${formatClock(when)}`;
      picture.hidden = false;
      replace(caption, `${name} · taken ${formatClock(when)} · received ${formatClock(new Date())}`);
    });
  }

  addNames(names);
  choice.addEventListener("change", watch);
  const element = h("section", { class: "panel camera-panel", "aria-labelledby": "camera-title" },
    h("h2", { id: "camera-title" }, "Camera"),
    h("div", { class: "field" }, h("label", { for: "camera-choice" }, "Camera"), choice),
    h("figure", null, picture, caption));
  if (names.length) watch();
  return {
    element,
    destroy: () => unsubscribe(),
  };
}
