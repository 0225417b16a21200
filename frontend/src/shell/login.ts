// The log-in box: user and password -> token (sessionStorage) and role, or one clear error line.
import type { ApiClient } from "../api/client";
import { ApiError } from "../api/errors";
import { h, replace } from "../dom";

export function loginPage(api: ApiClient, onLoggedIn: () => void, notice = ""): HTMLElement {
  const user = h("input", { name: "username", autocomplete: "username", required: true, autofocus: true });
  const password = h("input", { name: "password", type: "password", autocomplete: "current-password", required: true });
  const error = h("p", { class: "login-error", role: "alert", "data-testid": "login-error" }, notice);
  const button = h("button", { type: "submit", class: "primary big" }, "Log in");
  const form = h(
    "form",
    { class: "login panel", "data-testid": "login-form" },
    h("h1", {}, "vergecal"),
    h("p", { class: "muted" }, "Calibration and monitoring of the stereo rig"),
    h("label", {}, "User", user),
    h("label", {}, "Password", password),
    button,
    error,
    h(
      "p",
      { class: "muted small" },
      "First start: the password of the user admin is in the service's log " +
        "(or set VERGECAL_ADMIN_PASSWORD).",
    ),
  );
  form.addEventListener("submit", (event) => {
    event.preventDefault();
    button.disabled = true;
    replace(error, "");
    api
      .login(user.value.trim(), password.value)
      .then(() => onLoggedIn())
      .catch((e: unknown) => {
        password.value = "";
        password.focus();
        const line = e instanceof ApiError ? e.message : String(e);
        replace(error, `Log-in failed: ${line}`);
      })
      .finally(() => {
        button.disabled = false;
      });
  });
  return h("main", { class: "login-page" }, form);
}
