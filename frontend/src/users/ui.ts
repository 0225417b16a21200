// Small pieces the Users view and the own-password form share: the one-line status under a form
// (pending, done, the server's one line) and a labelled input.
import { ApiError } from "../api/errors";
import { h } from "../dom";

export type Tone = "pending" | "done" | "error";

export interface Status {
  element: HTMLElement;
  set: (text: string, tone?: Tone) => void;
}

/** A `role=status` line: muted while pending, green when done, red with the error. */
export function statusLine(testid: string): Status {
  const element = h("p", { class: "form-message users-status", "data-testid": testid, role: "status" }, "");
  return {
    element,
    set(text, tone = "done") {
      element.className = `form-message users-status users-${tone}${tone === "error" ? " error" : ""}`;
      element.textContent = text;
    },
  };
}

/** The line of a failed request (the server's `detail`, or what went wrong). */
export function errorText(error: unknown): string {
  return error instanceof ApiError || error instanceof Error ? error.message : String(error);
}

/** A label over its field, with an optional rule line under it. */
export function field(label: string, input: HTMLElement, rule = ""): HTMLElement {
  return h("label", { class: "users-field" }, h("span", {}, label), input, rule ? h("span", { class: "users-rule" }, rule) : null);
}

/** A password input, `id` = `name` (one a page: each form names its own), `new-password` unless
 * said (a password manager offers to make one instead of filling the admin's own in). */
export function passwordInput(name: string, autocomplete = "new-password"): HTMLInputElement {
  return h("input", { type: "password", name, id: name, autocomplete, maxlength: 1024 });
}
