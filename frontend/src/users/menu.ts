// The top bar's user menu: "ann · lab ▾" opens a small Account panel with the own-password form
// (every role). Closes with the button, Escape or a click outside.
import { h } from "../dom";
import type { ViewContext } from "../views/view";
import { passwordForm } from "./password-form";
import "./users.css";

export function userMenu(context: ViewContext, userName: string): { element: HTMLElement; stop: () => void } {
  const button = h(
    "button",
    { type: "button", class: "quiet who", "data-testid": "who", "aria-haspopup": "true", "aria-expanded": "false", title: "your account: change your password" },
    `${userName} · ${context.role}`,
  );
  const panel = h(
    "div",
    { class: "user-menu-panel", "data-testid": "account-panel", hidden: true },
    h("h2", {}, `Account: ${userName} (${context.role})`),
    context.may("password") ? passwordForm(context.api) : null,
  );
  const element = h("div", { class: "user-menu" }, button, panel);
  const show = (open: boolean) => {
    panel.hidden = !open;
    button.setAttribute("aria-expanded", String(open));
    element.classList.toggle("open", open);
    if (open) panel.querySelector("input")?.focus();
  };
  button.addEventListener("click", () => show(panel.hidden));
  const outside = (event: MouseEvent) => {
    if (!panel.hidden && !element.contains(event.target as Node)) show(false);
  };
  const escape = (event: KeyboardEvent) => {
    if (event.key === "Escape" && !panel.hidden) show(false);
  };
  document.addEventListener("mousedown", outside);
  document.addEventListener("keydown", escape);
  return {
    element,
    stop: () => {
      document.removeEventListener("mousedown", outside);
      document.removeEventListener("keydown", escape);
    },
  };
}
