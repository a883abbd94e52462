/** The once-only display of a rover's token, with a copy button and a warning. */

import { h } from "../dom.js";

/**
 * @param {string} roverName
 * @param {string} token
 * @param {() => void} onDone called when the user says they saved it
 */
export function tokenPanel(roverName, token, onDone) {
  const input = /** @type {HTMLInputElement} */ (h("input", { id: "rover-token", readOnly: true, value: token, class: "token", spellcheck: "false" }));
  const copied = h("span", { role: "status", class: "inline-status" });
  const copy = h("button", { type: "button" }, "Copy token");
  copy.addEventListener("click", async () => {
    input.select();
    try {
      await navigator.clipboard.writeText(token);
      copied.textContent = "Copied.";
    } catch {
      // no clipboard permission (or not a secure context): the text is selected for Ctrl+C
      copied.textContent = "Press Ctrl+C (or ⌘C) to copy the selected token.";
    }
  });
  return h(
    "section",
    { class: "card token-panel", "aria-labelledby": "token-title" },
    h("h2", { id: "token-title" }, `Token for ${roverName}`),
    h("p", { class: "warning", role: "alert" }, "Copy this token now: it is shown only once. The server keeps only a hash of it; if it is lost, make a new one."),
    h("div", { class: "field" }, h("label", { for: "rover-token" }, "Rover token"), input),
    h("div", { class: "row center" }, copy, copied),
    h("p", { class: "hint" }, "On the rover, save it to a file and start the daemon with ", h("code", null, `marsyard-rover --server ${location.origin} --rover ${roverName} --token-file rover.token`)),
    h("button", { type: "button", class: "secondary", onclick: onDone }, "I have saved it"),
  );
}
