// What each role may do, so the page shows only the controls a user can use. The server enforces
// the same rules (docs/service.md, "Policy"); this table only hides what would be refused.
import type { Role } from "./types";

/** A kind of state-changing action of the dashboard. */
export type Action =
  | "rig.move" // move, verge, home, limits, auto-verge
  | "rig.stop"
  | "live.settings"
  | "capture"
  | "jobs"
  | "dives"
  | "alarms.acknowledge"
  | "versions.manage"
  | "versions.backup" // the store's backup download (admin only)
  | "users" // the Users view: accounts, roles, resets, disable (admin only)
  | "password"; // one's own password (every role: the self-service route)

const ALLOWED: Record<Action, readonly Role[]> = {
  "rig.move": ["operator"],
  "rig.stop": ["operator", "lab"],
  "live.settings": ["operator"],
  capture: ["operator"],
  jobs: ["operator"],
  dives: ["operator"],
  "alarms.acknowledge": ["operator"],
  "versions.manage": ["lab"],
  "versions.backup": [],
  users: [],
  password: ["operator", "lab", "support"],
};

/** True when `role` may do `action` (admin may do everything, as on the server). */
export function may(role: Role | null, action: Action): boolean {
  if (role === null) return false;
  return role === "admin" || ALLOWED[action].includes(role);
}
