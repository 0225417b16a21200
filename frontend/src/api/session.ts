// Who is logged in: the token in sessionStorage (one tab, gone with it), the user and role.
import type { Role, UserBrief } from "./types";

const TOKEN_KEY = "vergecal-token";
const USER_KEY = "vergecal-user";

/** Storage as the browser has it (an interface, so tests can give a Map-backed one). */
export interface KeyValueStore {
  getItem(key: string): string | null;
  setItem(key: string, value: string): void;
  removeItem(key: string): void;
}

/** The logged-in user, or nobody. */
export class Session {
  private readonly store: KeyValueStore;

  constructor(store: KeyValueStore) {
    this.store = store;
  }

  get token(): string | null {
    return this.store.getItem(TOKEN_KEY);
  }

  /** The user saved at log-in (checked again with `GET /api/auth/me` when the page loads). */
  get user(): UserBrief | null {
    const text = this.store.getItem(USER_KEY);
    if (!text) return null;
    try {
      const user = JSON.parse(text) as UserBrief;
      return typeof user.name === "string" && typeof user.role === "string" ? user : null;
    } catch {
      return null;
    }
  }

  get role(): Role | null {
    return (this.user?.role as Role | undefined) ?? null;
  }

  start(token: string, user: UserBrief): void {
    this.store.setItem(TOKEN_KEY, token);
    this.store.setItem(USER_KEY, JSON.stringify(user));
  }

  setUser(user: UserBrief): void {
    this.store.setItem(USER_KEY, JSON.stringify(user));
  }

  end(): void {
    this.store.removeItem(TOKEN_KEY);
    this.store.removeItem(USER_KEY);
  }
}
