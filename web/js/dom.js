/**
 * Small DOM helpers. Elements are built with createElement and text nodes, never innerHTML,
 * so nothing a user typed can become markup, and nothing needs an inline script or style
 * (the page's Content-Security-Policy allows neither).
 */

let counter = 0;

/** A fresh element id. @param {string} [prefix] */
export function uid(prefix = "el") {
  counter += 1;
  return `${prefix}-${counter}`;
}

/** @typedef {Node | string | number | null | undefined | false | Child[]} Child */

/**
 * Build an element. Attributes: `class`, `on<event>` handlers, the properties `value`,
 * `checked`, `disabled`, `hidden`, `selected`, `readOnly`, and anything else as an attribute
 * (`true` gives an empty attribute; null, undefined and false leave it out).
 * @param {string} tag
 * @param {Record<string, any> | null} [attrs]
 * @param {...Child} children
 * @returns {HTMLElement}
 */
export function h(tag, attrs, ...children) {
  const el = document.createElement(tag);
  // forms leave checking to the server, the one judge: its answers (naming the field) appear
  // in the form's alert region, the same way for every browser and assistive technology
  if (el instanceof HTMLFormElement) el.noValidate = true;
  for (const [key, value] of Object.entries(attrs || {})) {
    if (value === undefined || value === null || value === false) continue;
    if (key.startsWith("on") && typeof value === "function") {
      el.addEventListener(key.slice(2).toLowerCase(), value);
    } else if (key === "class") {
      el.className = value;
    } else if (["value", "checked", "disabled", "hidden", "selected", "readOnly"].includes(key)) {
      /** @type {any} */ (el)[key] = value;
    } else {
      el.setAttribute(key, value === true ? "" : String(value));
    }
  }
  append(el, children);
  return el;
}

/** Append children (flattening arrays, skipping empties). @param {Node} el @param {Child[]} children */
export function append(el, children) {
  for (const child of children.flat(Infinity)) {
    if (child === null || child === undefined || child === false) continue;
    el.appendChild(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return el;
}

/** Replace an element's content. @param {Element} el @param {...Child} children */
export function replace(el, ...children) {
  el.replaceChildren();
  return append(el, children);
}

/**
 * A labelled form control: `<div class=field><label for=id>text</label>control hint</div>`.
 * @param {string} label
 * @param {HTMLElement} control
 * @param {string} [hint] shown under the control and linked with aria-describedby
 */
export function field(label, control, hint) {
  if (!control.id) control.id = uid("f");
  const parts = [h("label", { for: control.id }, label), control];
  if (hint) {
    const hintId = uid("hint");
    control.setAttribute("aria-describedby", hintId);
    parts.push(h("small", { id: hintId, class: "hint" }, hint));
  }
  return h("div", { class: "field" }, parts);
}

/**
 * A select whose options are `[value, text]` pairs.
 * @param {Record<string, any>} attrs
 * @param {Array<[string | number, string]>} options
 * @param {string | number | null} [selected]
 */
export function select(attrs, options, selected) {
  return h(
    "select",
    attrs,
    options.map(([value, text]) =>
      h("option", { value: String(value), selected: String(value) === String(selected) }, text),
    ),
  );
}

/** An error region: empty (and hidden by CSS) until it has something to say. */
export function alertBox() {
  return h("div", { class: "alert", role: "alert" });
}

/** A notice region for results that are not errors. */
export function statusBox() {
  return h("div", { class: "status", role: "status" });
}

/**
 * A table with a caption; `rows` are arrays of cells (nodes or text).
 * @param {string} caption
 * @param {string[]} headings
 * @param {Child[][]} rows
 * @param {string} [empty] text shown when there are no rows
 */
export function table(caption, headings, rows, empty = "Nothing here yet.") {
  if (!rows.length) return h("p", { class: "empty" }, empty);
  // a heading left empty (a column of buttons) still says what the column is, to a reader
  const heading = (/** @type {string} */ text) => h("th", { scope: "col" }, text || h("span", { class: "sr-only" }, "Actions"));
  const element = h(
    "table",
    null,
    h("caption", null, caption),
    h("thead", null, h("tr", null, headings.map(heading))),
    h("tbody", null, rows.map((cells) => h("tr", null, cells.map((cell) => h("td", null, cell))))),
  );
  // wide tables scroll inside the page on a phone; a region that scrolls takes focus, so a
  // keyboard can scroll it too
  return h("div", { class: "table-wrap", role: "region", "aria-label": caption, tabindex: "0" }, element);
}

/**
 * A button that asks again before it acts: the first press arms it ("Really …?"), a second
 * press within a few seconds runs `action`. No window.confirm, so it works the same for
 * keyboards, screen readers and test drivers.
 * @param {string} text
 * @param {string} confirmText
 * @param {() => Promise<void> | void} action
 * @param {Record<string, any>} [attrs]
 */
export function confirmButton(text, confirmText, action, attrs = {}) {
  let timer = 0;
  const button = h("button", { type: "button", ...attrs }, text);
  const label = attrs["aria-label"];
  /** @param {boolean} armed */
  const show = (armed) => {
    button.classList.toggle("armed", armed);
    button.textContent = armed ? confirmText : text;
    // the question is what a screen reader says too, with what it is about
    if (label) button.setAttribute("aria-label", armed ? `${confirmText} (${label})` : label);
  };
  button.addEventListener("click", async () => {
    if (!button.classList.contains("armed")) {
      show(true);
      timer = window.setTimeout(() => show(false), 5000);
      return;
    }
    window.clearTimeout(timer);
    show(false);
    button.disabled = true;
    try {
      await action();
    } finally {
      button.disabled = false;
    }
  });
  return button;
}

/**
 * Run `work` with the form's submit button disabled, so a double click sends once.
 * @param {HTMLFormElement} form
 * @param {() => Promise<void>} work
 */
export async function busy(form, work) {
  const buttons = [...form.querySelectorAll("button")];
  buttons.forEach((b) => (b.disabled = true));
  form.setAttribute("aria-busy", "true");
  try {
    await work();
  } finally {
    buttons.forEach((b) => (b.disabled = false));
    form.removeAttribute("aria-busy");
  }
}
