// The application: the log-in page, or the shell (top bar, navigation, the chosen view).
import { ApiClient } from "./api/client";
import { may } from "./api/roles";
import { Session } from "./api/session";
import type { Role } from "./api/types";
import { h, replace } from "./dom";
import { loginPage } from "./shell/login";
import { topBar, type TopBar } from "./shell/topbar";
import { VIEWS, viewOf } from "./views/index";
import type { ViewContext } from "./views/view";

export class App {
  private readonly root: HTMLElement;
  private readonly api: ApiClient;
  private bar: TopBar | null = null;
  private unmount: (() => void) | null = null;
  private readonly onHash = () => this.showView();
  private main: HTMLElement | null = null;
  private nav: HTMLElement | null = null;
  private context: ViewContext | null = null;

  constructor(root: HTMLElement) {
    this.root = root;
    this.api = new ApiClient({
      session: new Session(window.sessionStorage),
      onUnauthorized: (message) => this.showLogin(message),
    });
  }

  start(): void {
    if (!this.api.session.token) {
      this.showLogin();
      return;
    }
    this.api
      .me()
      .then(() => this.showShell())
      .catch(() => this.showLogin(this.api.session.token ? "the service does not answer" : ""));
  }

  private teardown(): void {
    window.removeEventListener("hashchange", this.onHash);
    this.unmount?.();
    this.bar?.stop();
    this.unmount = this.bar = this.main = this.nav = this.context = null;
  }

  private showLogin(notice = ""): void {
    this.teardown();
    replace(this.root, loginPage(this.api, () => this.showShell(), notice));
  }

  private showShell(): void {
    this.teardown();
    const user = this.api.session.user;
    if (!user) {
      this.showLogin();
      return;
    }
    const role = user.role as Role;
    this.context = { api: this.api, role, may: (action) => may(role, action) };
    this.bar = topBar(this.context, user.name, () => {
      this.api.session.end();
      this.showLogin("logged out");
    });
    this.nav = h("nav", { class: "views" });
    for (const view of VIEWS) {
      if (view.action && !may(role, view.action)) continue;
      this.nav.append(h("a", { href: `#/${view.id}`, "data-view": view.id }, view.title));
    }
    this.main = h("main", { class: "view" });
    replace(this.root, this.bar.element, this.nav, this.main);
    window.addEventListener("hashchange", this.onHash);
    this.showView();
  }

  private showView(): void {
    if (!this.main || !this.nav || !this.context) return;
    this.unmount?.();
    const view = viewOf(window.location.hash);
    for (const link of this.nav.querySelectorAll("a")) {
      link.classList.toggle("current", link.dataset.view === view.id);
      if (link.dataset.view === view.id) link.setAttribute("aria-current", "page");
      else link.removeAttribute("aria-current");
    }
    replace(this.main);
    document.title = `vergecal · ${view.title}`;
    this.unmount = view.mount(this.main, this.context);
  }
}
