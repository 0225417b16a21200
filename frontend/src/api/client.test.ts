import { describe, expect, it } from "vitest";
import { ApiClient, fillPath, queryString } from "./client";
import { ApiError } from "./errors";
import { Session, type KeyValueStore } from "./session";

class MemoryStore implements KeyValueStore {
  private readonly map = new Map<string, string>();
  getItem(key: string) { return this.map.get(key) ?? null; }
  setItem(key: string, value: string) { this.map.set(key, value); }
  removeItem(key: string) { this.map.delete(key); }
}

/** A client whose fetch answers `status` with `body`, recording the requests. */
function client(status: number, body: unknown) {
  const calls: { url: string; init: RequestInit }[] = [];
  const ended: string[] = [];
  const session = new Session(new MemoryStore());
  const api = new ApiClient({
    session,
    onUnauthorized: (m) => ended.push(m),
    fetch: async (url, init) => {
      calls.push({ url: String(url), init: init ?? {} });
      return new Response(body === undefined ? "" : JSON.stringify(body), { status });
    },
  });
  return { api, session, calls, ended };
}

describe("paths and queries", () => {
  it("fills path parameters, encoded, and refuses a missing one", () => {
    expect(fillPath("/api/alarms/{alarm_id}/acknowledge", { alarm_id: 3 })).toBe("/api/alarms/3/acknowledge");
    expect(fillPath("/api/users/{name}/role", { name: "a b" })).toBe("/api/users/a%20b/role");
    expect(() => fillPath("/api/users/{name}/role")).toThrow(/name/);
  });

  it("leaves out undefined and null values", () => {
    expect(queryString({ a: 1, b: undefined, c: null, d: "x y", e: true })).toBe("?a=1&d=x%20y&e=true");
    expect(queryString({})).toBe("");
  });
});

describe("ApiClient", () => {
  it("logs in without a token and keeps the token and the user", async () => {
    const { api, session, calls } = client(200, {
      access_token: "T", token_type: "bearer", expires_at: "2026-12-15T12:00:00Z", user: { name: "ann", role: "lab" },
    });
    await api.login("ann", "pw");
    expect(session.token).toBe("T");
    expect(session.role).toBe("lab");
    expect((calls[0]?.init.headers as Record<string, string>).Authorization).toBeUndefined();
    expect(calls[0]?.init.body).toBe('{"username":"ann","password":"pw"}');
  });

  it("sends the bearer token and turns a 4xx into one line", async () => {
    const { api, session, calls } = client(403, { detail: "role 'support' may not do this" });
    session.start("T", { name: "sam", role: "support" });
    await expect(api.post("/api/rig/stop")).rejects.toEqual(new ApiError(403, "role 'support' may not do this"));
    expect((calls[0]?.init.headers as Record<string, string>).Authorization).toBe("Bearer T");
    expect(session.token).toBe("T"); // a 403 keeps the session
  });

  it("ends the session on a 401 and sends the page back to the log-in", async () => {
    const { api, session, ended } = client(401, { detail: "token expired" });
    session.start("T", { name: "sam", role: "support" });
    await expect(api.me()).rejects.toBeInstanceOf(ApiError);
    expect(session.token).toBeNull();
    expect(ended).toEqual(["session ended (token expired): log in again"]);
  });

  it("does not end anything on a failed log-in", async () => {
    const { api, ended } = client(401, { detail: "wrong user name or password" });
    await expect(api.login("x", "y")).rejects.toThrow("wrong user name or password");
    expect(ended).toEqual([]);
  });

  it("builds WebSocket URLs with the token in the query", () => {
    const { api, session } = client(200, {});
    session.start("a.b", { name: "ann", role: "operator" });
    expect(api.socketUrl("/api/ws/live", { ack: true, lines: 0 }, { protocol: "http:", host: "rig:8000" }))
      .toBe("ws://rig:8000/api/ws/live?token=a.b&ack=true&lines=0");
    expect(api.socketUrl("/api/ws/telemetry", {}, { protocol: "https:", host: "lab" }))
      .toBe("wss://lab/api/ws/telemetry?token=a.b");
  });
});
