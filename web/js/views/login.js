/** The login form: username and password -> session cookie and CSRF token. */

import { describeError, post, setCsrfToken } from "../api.js";
import { alertBox, busy, field, h, replace } from "../dom.js";

/**
 * @param {{main: HTMLElement, onLoggedIn: (user: any) => void, notify: (text: string) => void}} ctx
 */
export function render({ main, onLoggedIn }) {
  const username = h("input", { name: "username", autocomplete: "username", required: true, autocapitalize: "none", spellcheck: "false" });
  const password = h("input", { name: "password", type: "password", autocomplete: "current-password", required: true });
  const errors = alertBox();
  const form = /** @type {HTMLFormElement} */ (
    h(
      "form",
      { class: "card narrow", "aria-labelledby": "login-title" },
      h("h1", { id: "login-title" }, "Log in to Mars Yard"),
      field("Username", username),
      field("Password", password),
      errors,
      h("button", { type: "submit" }, "Log in"),
    )
  );
  form.addEventListener("submit", (event) => {
    event.preventDefault();
    busy(form, async () => {
      replace(errors);
      try {
        const answer = await post("/api/auth/login", {
          username: /** @type {HTMLInputElement} */ (username).value.trim(),
          password: /** @type {HTMLInputElement} */ (password).value,
        });
        setCsrfToken(answer.csrf_token);
        onLoggedIn(answer.user);
      } catch (error) {
        replace(errors, describeError(error));
        /** @type {HTMLInputElement} */ (password).select();
      }
    });
  });
  replace(main, form);
  username.focus();
}
