// Users (admins only): every account with its role, enabled or disabled and when it was made;
// create one (name, role, password: the server's rules shown and checked first), change a role,
// reset a password (which also enables a disabled user), disable with a confirm naming the user.
// Other roles reach #/users only by typing it: they get one line saying it is for admins.
import type { Role, UserPublic } from "../api/types";
import { h, replace } from "../dom";
import { countLine, lastLoginLine, utcLine, disableQuestion, NAME_RULE, newUserProblem, otherAdmins, passwordProblem, PASSWORD_RULE, ROLES, sortUsers } from "../users/rules";
import { errorText, field, passwordInput, statusLine, type Status } from "../users/ui";
import "../users/users.css";
import type { View, ViewContext } from "./view";

function roleSelect(name: string, selected: string): HTMLSelectElement {
  const select = h("select", { name });
  for (const { role, does } of ROLES) {
    select.append(h("option", { value: role, selected: role === selected, title: does }, role));
  }
  return select;
}

function adminsOnly(root: HTMLElement, context: ViewContext): () => void {
  replace(
    root,
    h(
      "section",
      { class: "panel users-refused", "data-testid": "view-users" },
      h("h2", {}, "Users"),
      h("p", { class: "big", "data-testid": "users-admins-only" }, `Users: admins only. You are logged in as ${context.role}.`),
      h("p", {}, "Ask an admin to create or change accounts. Your own password: the menu under your name in the top bar."),
    ),
  );
  return () => undefined;
}

export const usersView: View = {
  id: "users",
  title: "Users",
  action: "users",
  mount(root, context) {
    if (!context.may("users")) return adminsOnly(root, context);
    const me = context.api.session.user?.name ?? "";
    let users: UserPublic[] = [];
    let stopped = false;
    /** The row whose reset or disable is open, and which. */
    let open: { name: string; what: "reset" | "disable" } | null = null;

    // --- create ---------------------------------------------------------------------------
    const name = h("input", { name: "new-name", autocomplete: "off", maxlength: 64, placeholder: "e.g. olga" });
    const role = roleSelect("new-role", "operator");
    const roleHint = h("span", { class: "users-rule" }, ROLES[0]?.does ?? "");
    role.addEventListener("change", () => {
      roleHint.textContent = ROLES.find((r) => r.role === role.value)?.does ?? "";
    });
    const password = passwordInput("new-user-password");
    const repeat = passwordInput("new-user-repeat");
    const create = h("button", { type: "submit", class: "primary big", "data-control": "user-create" }, "Create user");
    const createStatus = statusLine("user-create-status");
    const form = h(
      "form",
      { class: "users-form users-create", "data-testid": "user-create-form" },
      field("Name", name, NAME_RULE),
      h("label", { class: "users-field" }, h("span", {}, "Role"), role, roleHint),
      field("Password", password, PASSWORD_RULE),
      field("Password again", repeat),
      create,
    );
    form.addEventListener("submit", (event) => {
      event.preventDefault();
      const typed = name.value.trim();
      const problem = newUserProblem(typed, password.value, repeat.value, users);
      if (problem) {
        createStatus.set(problem, "error");
        return;
      }
      create.disabled = true;
      createStatus.set(`creating ${typed}…`, "pending");
      context.api
        .post("/api/users", { name: typed, role: role.value as Role, password: password.value })
        .then((made) => {
          name.value = password.value = repeat.value = "";
          createStatus.set(`user ${made.name} created (${made.role}): they can log in now`);
          void load();
        })
        .catch((e: unknown) => createStatus.set(`not created: ${errorText(e)}`, "error"))
        .finally(() => {
          create.disabled = false;
        });
    });

    // --- the list -------------------------------------------------------------------------
    const count = h("p", { class: "users-count", "data-testid": "users-count" }, "reading the users…");
    const list = h("div", { class: "users-list", "data-testid": "users-list" });
    const listStatus = statusLine("users-status");
    replace(
      root,
      h(
        "div",
        { class: "users", "data-testid": "view-users" },
        h("section", { class: "panel" }, h("h2", {}, "New user"), form, createStatus.element),
        h("section", { class: "panel" }, h("h2", {}, "Users"), count, listStatus.element, list),
      ),
    );

    /** Send one change of a row; its status line says pending, done or the server's line. */
    function change(status: Status, pending: string, send: () => Promise<UserPublic>, done: (u: UserPublic) => string, button: HTMLButtonElement): void {
      button.disabled = true;
      status.set(pending, "pending");
      send()
        .then((u) => {
          open = null;
          listStatus.set(done(u));
          void load();
        })
        .catch((e: unknown) => {
          status.set(errorText(e), "error");
          button.disabled = false;
        });
    }

    function row(user: UserPublic): HTMLElement {
      const self = user.name === me;
      const status = statusLine(`user-status-${user.name}`);
      const select = roleSelect(`role-${user.name}`, user.role);
      const setRole = h("button", { type: "button", class: "quiet", "data-control": "user-role", disabled: true }, "Change role");
      select.addEventListener("change", () => {
        setRole.disabled = select.value === user.role;
      });
      setRole.addEventListener("click", () =>
        change(
          status,
          `changing ${user.name} to ${select.value}…`,
          () => context.api.put("/api/users/{name}/role", { role: select.value as Role }, { params: { name: user.name } }),
          (u) => `${u.name} is now ${u.role} (logged out: they log in again with the new role)`,
          setRole,
        ),
      );
      const reset = h("button", { type: "button", class: "quiet", "data-control": "user-reset" }, user.disabled ? "Enable with a new password" : "Reset password");
      reset.addEventListener("click", () => {
        open = open?.name === user.name && open.what === "reset" ? null : { name: user.name, what: "reset" };
        render();
      });
      const disable = h("button", { type: "button", class: "quiet danger", "data-control": "user-disable" }, "Disable");
      disable.addEventListener("click", () => {
        open = open?.name === user.name && open.what === "disable" ? null : { name: user.name, what: "disable" };
        render();
      });
      const extra: HTMLElement[] = [];
      if (open?.name === user.name && open.what === "reset") {
        const pw = passwordInput(`reset-${user.name}`);
        const again = passwordInput(`reset-again-${user.name}`);
        const go = h("button", { type: "submit", class: "primary", "data-control": "user-reset-send" }, user.disabled ? `Enable ${user.name}` : `Set ${user.name}'s password`);
        const resetForm = h(
          "form",
          { class: "users-form users-reset", "data-testid": `user-reset-${user.name}` },
          field(`New password for ${user.name}`, pw, PASSWORD_RULE + (self ? " · that is you: you log in again" : "")),
          field("Again", again),
          go,
        );
        resetForm.addEventListener("submit", (event) => {
          event.preventDefault();
          const problem = passwordProblem(pw.value, again.value);
          if (problem) return status.set(problem, "error");
          change(
            status,
            `setting ${user.name}'s password…`,
            () => context.api.put("/api/users/{name}/password", { password: pw.value }, { params: { name: user.name } }),
            (u) => `${u.name}'s password set${user.disabled ? ": enabled again" : ""} (their older log-ins ended)`,
            go,
          );
        });
        extra.push(resetForm);
      }
      if (open?.name === user.name && open.what === "disable") {
        const yes = h("button", { type: "button", class: "stop", "data-control": "user-disable-confirm" }, `Yes, disable ${user.name}`);
        yes.addEventListener("click", () =>
          change(status, `disabling ${user.name}…`, () => context.api.post("/api/users/{name}/disable", undefined, { params: { name: user.name } }), (u) => `${u.name} disabled: logged out, cannot log in`, yes),
        );
        const no = h("button", { type: "button", class: "quiet", onclick: () => { open = null; render(); } }, "Cancel");
        const last = user.role === "admin" && otherAdmins(users, user.name) === 0;
        extra.push(
          h(
            "div",
            { class: "users-confirm", "data-testid": `user-confirm-${user.name}` },
            h("span", { class: "users-question" }, disableQuestion(user.name, me)),
            last ? h("span", { class: "users-rule" }, "the only enabled admin: the service will refuse") : null,
            yes,
            no,
          ),
        );
      }
      return h(
        "article",
        { class: `users-row${user.disabled ? " is-disabled" : ""}`, "data-testid": `user-${user.name}`, "data-user": user.name },
        h(
          "div",
          { class: "users-who" },
          h("span", { class: "users-name" }, user.name, self ? h("span", { class: "users-you" }, " (you)") : null),
          h("span", { class: `pill users-role role-${user.role}`, "data-testid": "user-role" }, user.role),
          h("span", { class: `pill ${user.disabled ? "offline" : "connected"}`, "data-testid": "user-state" }, user.disabled ? "disabled" : "enabled"),
          h(
            "span",
            { class: "muted users-created", "data-testid": "user-times" },
            `created ${utcLine(user.created_at)} · ${lastLoginLine(user.last_login_at)}`,
          ),
        ),
        h("div", { class: "users-actions" }, select, setRole, reset, user.disabled ? null : disable),
        ...extra,
        status.element,
      );
    }

    function render(): void {
      count.textContent = countLine(users);
      replace(list, ...sortUsers(users).map(row));
    }

    async function load(): Promise<void> {
      try {
        const answer = await context.api.get("/api/users");
        if (stopped) return;
        users = answer;
        render();
      } catch (e) {
        if (!stopped) listStatus.set(`the users could not be read: ${errorText(e)}`, "error");
      }
    }

    void load();
    return () => {
      stopped = true;
    };
  },
};
