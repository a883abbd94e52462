/**
 * The script editor: a text area with line numbers, "Send script", and each validation error
 * the server answers (422, every issue with its 1-based line and column) shown in a list and
 * marked at its line; choosing an error puts the caret there, and focus goes to the list when a
 * script is refused. "Preview" asks the server for the expected path (drawn on the map as a
 * ghost) and marks the first step that would hit an obstacle or leave the yard at its line.
 */

import { ApiError, describeError, post } from "../api.js";
import { h, replace } from "../dom.js";
import { countdown, formatClock } from "../format.js";

/** @typedef {{line: number, column: number, message: string}} Issue */

const EXAMPLE = `# forward/back in metres, turn/face in degrees (left positive)
speed 0.2
forward 1.0
turn 90
capture
`;

/**
 * The issues of a refused script, whichever of the likely shapes the answer has.
 * @param {unknown} error
 * @returns {Issue[] | null}
 */
export function scriptIssues(error) {
  if (!(error instanceof ApiError) || error.status !== 422) return null;
  const detail = error.detail;
  const list = Array.isArray(detail?.issues) ? detail.issues : Array.isArray(detail) ? detail : null;
  if (!list) return null;
  const issues = list.filter((i) => i && typeof i === "object" && "line" in i);
  return issues.length ? issues.map((i) => ({ line: Number(i.line), column: Number(i.column ?? 1), message: String(i.message ?? i.msg ?? "") })) : null;
}

/** Character offset of a 1-based line and column. @param {string} text @param {number} line @param {number} column */
export function offsetOf(text, line, column) {
  const lines = text.split("\n");
  let offset = 0;
  for (let i = 0; i < Math.min(line - 1, lines.length); i += 1) offset += lines[i].length + 1;
  const current = lines[Math.min(line, lines.length) - 1] ?? "";
  return offset + Math.min(Math.max(column - 1, 0), current.length);
}

/**
 * @param {{runId: number, onSent: (answer: any) => void, storageKey: string,
 *   onPreview?: (answer: any | null) => void, startPose?: () => ({x: number, y: number, heading: number} | null)}} args
 */
export function scriptEditor({ runId, onSent, storageKey, onPreview, startPose }) {
  const textarea = /** @type {HTMLTextAreaElement} */ (h("textarea", { id: "script-text", class: "code", rows: 12, spellcheck: "false", autocapitalize: "none", wrap: "off" }));
  textarea.value = localStorage.getItem(storageKey) ?? EXAMPLE;
  const gutter = h("div", { class: "gutter", "aria-hidden": "true" });
  const issuesBox = h("div", { class: "alert issues", role: "alert", tabindex: "-1", id: "script-issues" });
  const previewButton = /** @type {HTMLButtonElement} */ (h("button", { type: "button", class: "secondary" }, "Preview"));
  const previewNote = h("p", { class: "status", role: "status", id: "preview-note" });
  const result = h("p", { class: "status", role: "status" });
  const send = /** @type {HTMLButtonElement} */ (h("button", { type: "submit" }, "Send script"));
  /** @type {Set<number>} */
  let badLines = new Set();
  /** @type {{id: string, dueMs: number} | null} */
  let lastSent = null;

  function drawGutter() {
    const count = textarea.value.split("\n").length;
    const numbers = [];
    for (let i = 1; i <= count; i += 1) numbers.push(h("div", { class: badLines.has(i) ? "bad" : null }, badLines.has(i) ? `! ${i}` : String(i)));
    replace(gutter, numbers);
    gutter.scrollTop = textarea.scrollTop;
  }

  /** @param {Issue[]} issues */
  function showIssues(issues) {
    badLines = new Set(issues.map((i) => i.line));
    textarea.setAttribute("aria-invalid", "true");
    replace(issuesBox,
      h("p", null, issues.length === 1 ? "The server refused the script: 1 problem." : `The server refused the script: ${issues.length} problems.`),
      h("ul", null, issues.map((issue) => h("li", null, h("button", {
        type: "button",
        class: "link",
        onclick: () => {
          const at = offsetOf(textarea.value, issue.line, issue.column);
          textarea.focus();
          textarea.setSelectionRange(at, at);
        },
      }, `Line ${issue.line}, column ${issue.column}: ${issue.message}`)))));
    drawGutter();
    issuesBox.focus(); // the person reads the problems next, not the page body
  }

  function clearIssues() {
    badLines = new Set();
    textarea.removeAttribute("aria-invalid");
    replace(issuesBox);
    drawGutter();
  }

  textarea.addEventListener("input", () => {
    localStorage.setItem(storageKey, textarea.value);
    drawGutter();
    if (previewed) clearPreview();
  });

  let previewed = false;
  function clearPreview() {
    previewed = false;
    replace(previewNote);
    previewNote.classList.remove("bad");
    onPreview?.(null);
  }

  previewButton.addEventListener("click", async () => {
    previewButton.disabled = true;
    replace(previewNote, "Previewing…");
    const pose = startPose?.();
    const start = pose ? { x: pose.x, y: pose.y, heading_deg: (pose.heading * 180) / Math.PI } : undefined;
    try {
      const answer = await post(`/api/runs/${runId}/script/preview`, start ? { text: textarea.value, start } : { text: textarea.value });
      clearIssues();
      previewed = true;
      onPreview?.(answer);
      const problem = answer.first_problem;
      const seconds = Math.round(answer.duration_s);
      if (problem) {
        badLines = new Set([problem.line]);
        drawGutter();
        previewNote.classList.add("bad");
        replace(previewNote, `Line ${problem.line} (step ${problem.step + 1}) would ${problem.in_obstacle ? "hit an obstacle" : "leave the yard"} at x ${problem.x.toFixed(2)} m, y ${problem.y.toFixed(2)} m.`);
      } else {
        previewNote.classList.remove("bad");
        replace(previewNote, `Preview: the dashed path on the map, about ${seconds} s of driving; no step hits a wall or leaves the yard.`);
      }
    } catch (error) {
      const issues = scriptIssues(error);
      onPreview?.(null);
      if (issues) showIssues(issues);
      else replace(previewNote, describeError(error, "preview the script"));
    } finally {
      previewButton.disabled = false;
    }
  });
  textarea.addEventListener("scroll", () => (gutter.scrollTop = textarea.scrollTop));

  const form = /** @type {HTMLFormElement} */ (
    h("form", { class: "panel script", "aria-labelledby": "script-title" },
      h("h2", { id: "script-title" }, "Send a script"),
      h("label", { for: "script-text" }, "Script"),
      h("div", { class: "editor" }, gutter, textarea),
      issuesBox,
      h("div", { class: "row center" }, send, previewButton, result),
      previewNote,
      h("details", null, h("summary", null, "Script language"),
        h("p", null, "One operation a line, # starts a comment; metres, degrees, seconds:"),
        h("code", { class: "block" }, "forward D · back D · turn A · goto X Y · face A · speed V · wait S · capture [CAMERA] · scan · repeat N { … }")))
  );
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    send.disabled = true;
    replace(result, "Sending…");
    try {
      const answer = await post(`/api/runs/${runId}/script`, { text: textarea.value });
      clearIssues();
      result.classList.remove("bad");
      const id = String(answer?.message_id ?? "?");
      if (answer?.due_at) {
        lastSent = { id, dueMs: new Date(answer.due_at).getTime() };
        drawResult();
      } else {
        lastSent = null;
        replace(result, `Sent as message ${id}: it waits for the uplink window to open.`);
      }
      onSent(answer);
    } catch (error) {
      const issues = scriptIssues(error);
      result.classList.add("bad");
      if (issues) {
        showIssues(issues);
        replace(result, "Not sent: fix the script and send again.");
      } else {
        replace(result, describeError(error, "send the script"));
      }
    } finally {
      send.disabled = false;
      // disabling the button dropped focus to the body: give it back
      if (document.activeElement === document.body) send.focus();
    }
  });

  function drawResult() {
    if (!lastSent) return;
    const { id, dueMs } = lastSent;
    replace(result, dueMs > Date.now()
      ? `Sent as message ${id}: due at the rover ${countdown(dueMs, Date.now())} (at ${formatClock(dueMs)}).`
      : `Sent as message ${id}: it was due at the rover at ${formatClock(dueMs)}; watch the events.`);
  }
  const timer = window.setInterval(() => lastSent && lastSent.dueMs > Date.now() - 1000 && drawResult(), 1000);
  drawGutter();
  return {
    element: form,
    /** Append a step (a "goto" picked on the map) as a new line. @param {string} line */
    addLine(line) {
      const text = textarea.value.replace(/\n*$/, "");
      textarea.value = `${text}${text ? "\n" : ""}${line}\n`;
      textarea.dispatchEvent(new Event("input"));
      replace(previewNote, `Added “${line}” to the script.`);
    },
    destroy: () => window.clearInterval(timer),
  };
}
