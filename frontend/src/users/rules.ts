// The Users view's pure checks and words: the server's rules for names and passwords (the same
// numbers as the OpenAPI document: rules.test.ts compares them), checked in the page before a
// request is sent, and the lines the view shows.
import type { Role, UserPublic } from "../api/types";

/** `accounts.MIN_PASSWORD_CHARS` of the service (`minLength` of every new password). */
export const MIN_PASSWORD_CHARS = 8;
/** `maxLength` of a password. */
export const MAX_PASSWORD_CHARS = 1024;
/** `accounts.NAME_PATTERN`: letters, digits, `.`, `_`, `-`, up to 64, not starting with a sign. */
export const NAME_PATTERN = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$";

/** The roles, in the order the page offers them, with what each may do (docs/service.md). */
export const ROLES: readonly { role: Role; does: string }[] = [
  { role: "operator", does: "the rig, capture, jobs, dives, alarms" },
  { role: "lab", does: "calibration versions; stop the motors" },
  { role: "support", does: "reads everything, changes nothing" },
  { role: "admin", does: "users, and everything else" },
];

/** The rules shown beside a password field before anything is sent. */
export const PASSWORD_RULE = `at least ${MIN_PASSWORD_CHARS} characters`;
export const NAME_RULE = "letters, digits, . _ - (up to 64; starts with a letter or digit)";

/** What is wrong with a new password and its repeat, or null. */
export function passwordProblem(password: string, repeat: string, what = "the password"): string | null {
  if (password.length < MIN_PASSWORD_CHARS) {
    return `${what} needs ${PASSWORD_RULE} (${password.length} typed)`;
  }
  if (password.length > MAX_PASSWORD_CHARS) return `${what} may have at most ${MAX_PASSWORD_CHARS} characters`;
  if (password !== repeat) return `${what} and its repeat differ: type the same twice`;
  return null;
}

/** What is wrong with a new user's name, or null. */
export function nameProblem(name: string): string | null {
  if (name === "") return "give the user a name";
  if (!new RegExp(NAME_PATTERN).test(name)) return `the name "${name}" is not allowed: ${NAME_RULE}`;
  return null;
}

/** A new user's form: the first problem, or null (the name is taken as typed, trimmed). */
export function newUserProblem(name: string, password: string, repeat: string, users: readonly UserPublic[]): string | null {
  const bad = nameProblem(name);
  if (bad) return bad;
  if (users.some((u) => u.name === name)) return `a user "${name}" exists already`;
  const twin = users.find((u) => u.name.toLowerCase() === name.toLowerCase());
  if (twin) return `"${name}" differs from the user "${twin.name}" only by case: pick another name`;
  return passwordProblem(password, repeat);
}

/** The own-password form: old, new and repeat; the first problem, or null. */
export function changeProblem(old: string, password: string, repeat: string): string | null {
  if (old === "") return "type your current password first";
  const bad = passwordProblem(password, repeat, "the new password");
  if (bad) return bad;
  if (password === old) return "the new password is the same as the current one";
  return null;
}

/** Enabled admins other than `name` (none: the server refuses to disable or demote `name`). */
export function otherAdmins(users: readonly UserPublic[], name: string): number {
  return users.filter((u) => u.role === "admin" && !u.disabled && u.name !== name).length;
}

/** The confirm question of a disable, naming the user (and saying when it is you). */
export function disableQuestion(name: string, me: string): string {
  return name === me
    ? `Disable ${name}? That is you: you are logged out at once.`
    : `Disable ${name}? Their log-in stops and they are logged out at once.`;
}

/** The list's order: enabled first, then by name. */
export function sortUsers(users: readonly UserPublic[]): UserPublic[] {
  return [...users].sort((a, b) => Number(a.disabled) - Number(b.disabled) || a.name.localeCompare(b.name));
}

/** `2026-12-15 03:37 UTC` of an ISO time (UTC, as the other views' lists). */
export function utcLine(iso: string): string {
  const t = new Date(iso);
  if (Number.isNaN(t.getTime())) return iso;
  return `${t.toISOString().slice(0, 16).replace("T", " ")} UTC`;
}

/** "last log-in 2026-12-15 04:03 UTC", or "never logged in". */
export function lastLoginLine(iso: string | null | undefined): string {
  return iso ? `last log-in ${utcLine(iso)}` : "never logged in";
}

/** The counts above the list: "5 users: 4 enabled (1 admin), 1 disabled". */
export function countLine(users: readonly UserPublic[]): string {
  const enabled = users.filter((u) => !u.disabled);
  const admins = enabled.filter((u) => u.role === "admin").length;
  const off = users.length - enabled.length;
  const noun = users.length === 1 ? "user" : "users";
  return `${users.length} ${noun}: ${enabled.length} enabled (${admins} admin${admins === 1 ? "" : "s"})${off ? `, ${off} disabled` : ""}`;
}
