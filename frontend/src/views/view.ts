// What every view of the dashboard is: a module that fills a container and cleans up after itself.
import type { ApiClient } from "../api/client";
import type { Action } from "../api/roles";
import type { Role } from "../api/types";

export interface ViewContext {
  api: ApiClient;
  role: Role;
  /** True when the logged-in role may do `action` (controls it may not use are not shown). */
  may: (action: Action) => boolean;
}

export interface View {
  /** Its address: `#/live`. */
  id: string;
  title: string;
  /** Shown in the navigation only to roles that may do this (the view says who it is for). */
  action?: Action;
  /** Fill `root`; returns what stops the view (sockets, timers) when another is chosen. */
  mount: (root: HTMLElement, context: ViewContext) => () => void;
}
