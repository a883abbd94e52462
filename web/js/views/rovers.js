/**
 * Rovers: register one (its token and the command that starts its daemon are shown once),
 * see which are online, rotate a token, delete a rover.
 */

import { describeError, del, getAll, post } from "../api.js";
import { alertBox, busy, confirmButton, field, h, replace, select, statusBox, table } from "../dom.js";
import { formatDateTime } from "../format.js";

/**
 * The rover daemon's command line for this server and this rover, and its rover.json (which
 * names the rover's yard: the daemon simulates that yard).
 * @param {string} roverName
 * @param {any} yard
 */
export function startCommand(roverName, yard) {
  const config = JSON.stringify({ yard: yard?.name ?? "mini" });
  return {
    config,
    command: `marsyard-rover --server ${location.origin} --rover ${roverName} --token-file rover.token --backend sim --config rover.json`,
  };
}

/**
 * The once-only token, with a copy button, and how to start the rover with it.
 * @param {string} roverName
 * @param {string} token
 * @param {any} yard
 * @param {() => void} onDone
 */
function tokenPanel(roverName, token, yard, onDone) {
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
  const { config, command } = startCommand(roverName, yard);
  return h(
    "section",
    { class: "card token-panel", "aria-labelledby": "token-title" },
    h("h2", { id: "token-title" }, `Token for ${roverName}`),
    h("p", { class: "warning", role: "alert" }, "Copy this token now: it is shown only once. The server keeps only a hash of it; if it is lost, make a new one."),
    h("div", { class: "field" }, h("label", { for: "rover-token" }, "Rover token"), input),
    h("div", { class: "row center" }, copy, copied),
    h("h3", null, "Start the rover"),
    h("p", null, "On the rover's computer, save the token in a file ", h("code", null, "rover.token"), ", this in ", h("code", null, "rover.json"), ":"),
    h("code", { class: "block", "data-file": "rover.json" }, config),
    h("p", null, "and start the daemon (simulated, in ", yard?.title ?? "its yard", "):"),
    h("code", { class: "block", "data-command": "start" }, command),
    h("button", { type: "button", class: "secondary", onclick: onDone }, "I have saved it"),
  );
}

/** "online", or when it was last seen. @param {any} rover */
export function roverStatus(rover) {
  if (rover.online) return h("span", { class: "online" }, "online");
  return h("span", { class: "offline" }, rover.last_seen_at ? `offline, last seen ${formatDateTime(rover.last_seen_at)}` : "never connected");
}

/** @param {import("../app.js").ViewContext} ctx */
export async function render({ main, setTitle }) {
  setTitle("Rovers");
  const notice = statusBox();
  const tokenArea = h("div");
  const formArea = h("div");
  const listArea = h("div");
  replace(main, h("h1", null, "Rovers"), notice, tokenArea, formArea, h("section", { "aria-label": "Registered rovers" }, listArea));

  /** @type {any[]} */
  let yards = [];
  try {
    yards = await getAll("/api/yards");
  } catch (error) {
    replace(formArea, h("p", { class: "alert", role: "alert" }, describeError(error, "load the yards")));
  }
  const yardOf = (/** @type {number} */ id) => yards.find((y) => y.id === id);
  const yardName = (/** @type {number} */ id) => yardOf(id)?.title || yardOf(id)?.name || "a yard no longer listed";

  /** @param {any} rover @param {string} token */
  function showToken(rover, token) {
    replace(tokenArea, tokenPanel(rover.name, token, yardOf(rover.yard_id), () => replace(tokenArea)));
    tokenArea.querySelector("input")?.focus();
  }

  if (yards.length) {
    const name = h("input", { name: "name", required: true, autocomplete: "off" });
    const yard = select({ name: "yard_id" }, yards.map((y) => [y.id, `${y.title || y.name} (${y.kind})`]));
    const errors = alertBox();
    const form = /** @type {HTMLFormElement} */ (
      h("form", { class: "card", "aria-labelledby": "new-rover" },
        h("h2", { id: "new-rover" }, "Register a rover"),
        h("div", { class: "row" }, field("Rover name", name, "the name everyone sees, and the daemon's --rover"), field("Yard", yard)),
        errors,
        h("button", { type: "submit" }, "Register rover"))
    );
    form.addEventListener("submit", (event) => {
      event.preventDefault();
      busy(form, async () => {
        replace(errors);
        try {
          const rover = await post("/api/rovers", {
            name: /** @type {HTMLInputElement} */ (name).value.trim(),
            yard_id: Number(/** @type {HTMLSelectElement} */ (yard).value),
          });
          form.reset();
          showToken(rover, rover.token);
          await load();
        } catch (error) {
          replace(errors, describeError(error, "register the rover"));
        }
      });
    });
    replace(formArea, form);
  }

  async function load() {
    try {
      const rovers = await getAll("/api/rovers");
      replace(listArea, table("Rovers", ["Rover", "Yard", "Status", "Token", ""], rovers.map((rover) => [
        rover.name,
        yardName(rover.yard_id),
        roverStatus(rover),
        confirmButton("New token", `Really replace the token of ${rover.name}?`, async () => {
          try {
            const answer = await post(`/api/rovers/${rover.id}/token`);
            showToken(rover, answer.token);
          } catch (error) {
            replace(notice, describeError(error, "make a new token"));
          }
        }, { class: "secondary", "aria-label": `New token for ${rover.name}` }),
        confirmButton("Delete", `Really delete ${rover.name}?`, async () => {
          try {
            await del(`/api/rovers/${rover.id}`);
            replace(notice, `Deleted ${rover.name}.`);
            await load();
          } catch (error) {
            replace(notice, describeError(error, "delete the rover"));
          }
        }, { class: "danger", "aria-label": `Delete ${rover.name}` }),
      ]), "No rovers registered yet."));
    } catch (error) {
      replace(listArea, h("p", { class: "alert", role: "alert" }, describeError(error, "load the rovers")));
    }
  }
  await load();
  // the online column follows the daemons while the page is open
  const timer = window.setInterval(() => {
    // not under a person's hands: a table rebuilt while they press a button would lose it
    if (!tokenArea.childElementCount && !listArea.contains(document.activeElement) && !listArea.querySelector(".armed")) load();
  }, 5000);
  return () => window.clearInterval(timer);
}
