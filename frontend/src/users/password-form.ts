// Every user's own password (`POST /api/auth/password`): current, new and repeat, checked in the
// page first; the service answers with a new token (every older one ends), which this tab keeps.
import type { ApiClient } from "../api/client";
import { h } from "../dom";
import { changeProblem, PASSWORD_RULE } from "./rules";
import { errorText, field, passwordInput, statusLine } from "./ui";

/** The form; `onDone` after a change (the tab already holds the new token). */
export function passwordForm(api: ApiClient, onDone: () => void = () => undefined): HTMLFormElement {
  const old = passwordInput("my-old-password", "current-password");
  const next = passwordInput("my-new-password");
  const repeat = passwordInput("my-repeat-password");
  const send = h("button", { type: "submit", class: "primary", "data-testid": "password-change" }, "Change my password");
  const status = statusLine("password-status");
  const form = h(
    "form",
    { class: "users-form password-form", "data-testid": "password-form" },
    field("Current password", old),
    field("New password", next, PASSWORD_RULE),
    field("New password again", repeat),
    send,
    status.element,
  );
  form.addEventListener("submit", (event) => {
    event.preventDefault();
    const problem = changeProblem(old.value, next.value, repeat.value);
    if (problem) {
      status.set(problem, "error");
      return;
    }
    send.disabled = true;
    status.set("changing your password…", "pending");
    api
      .post("/api/auth/password", { old_password: old.value, new_password: next.value })
      .then((answer) => {
        api.session.start(answer.access_token, answer.user);
        old.value = next.value = repeat.value = "";
        status.set("password changed: use the new one from now on (other log-ins of yours ended)");
        onDone();
      })
      .catch((e: unknown) => {
        old.value = "";
        status.set(errorText(e), "error");
      })
      .finally(() => {
        send.disabled = false;
      });
  });
  return form;
}
