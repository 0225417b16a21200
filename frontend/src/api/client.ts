// The typed client of the service's HTTP API: fetch with the bearer token, errors as one readable
// line (ApiError), and a 401 on any authenticated call ends the session (back to the log-in).
import { ApiError, errorLine } from "./errors";
import type { paths } from "./schema";
import type { Session } from "./session";
import type { LoginPublic, UserBrief } from "./types";

type Method = "get" | "post" | "put" | "delete";
type Json<R> = R extends { content: { "application/json": infer T } } ? T : unknown;
type Ok<Op> = Op extends { responses: infer Rs }
  ? 200 extends keyof Rs
    ? Json<Rs[200]>
    : 201 extends keyof Rs
      ? Json<Rs[201]>
      : unknown
  : unknown;
type Body<Op> = Op extends { requestBody: { content: { "application/json": infer B } } }
  ? B
  : Op extends { requestBody?: { content: { "application/json": infer B } } }
    ? B | undefined
    : undefined;

/** Paths of the API that have `method`. */
export type PathWith<M extends Method> = {
  [P in keyof paths]: paths[P] extends Record<M, object> ? P : never;
}[keyof paths];

/** The JSON of a 200 (or 201) answer of `method path`, as the OpenAPI document describes it. */
export type Answer<M extends Method, P extends keyof paths> = Ok<paths[P][M]>;

/** The JSON body `method path` takes. */
export type RequestBody<M extends Method, P extends keyof paths> = Body<paths[P][M]>;

export type Query = Record<string, string | number | boolean | null | undefined>;

export interface RequestOptions {
  /** Values of the `{name}` parts of the path. */
  params?: Record<string, string | number>;
  query?: Query;
  body?: unknown;
  /** Send without the token, and do not end the session on 401 (the log-in itself). */
  anonymous?: boolean;
}

/** `/api/alarms/{alarm_id}/acknowledge` with `{alarm_id: 3}` -> `/api/alarms/3/acknowledge`. */
export function fillPath(template: string, params: Record<string, string | number> = {}): string {
  return template.replace(/\{(\w+)\}/g, (_, name: string) => {
    const value = params[name];
    if (value === undefined) throw new Error(`no value for {${name}} in ${template}`);
    return encodeURIComponent(String(value));
  });
}

/** `?a=1&b=x` of the defined values of `query` (repeated for arrays is not needed yet). */
export function queryString(query: Query = {}): string {
  const parts = Object.entries(query)
    .filter(([, v]) => v !== undefined && v !== null)
    .map(([k, v]) => `${encodeURIComponent(k)}=${encodeURIComponent(String(v))}`);
  return parts.length ? `?${parts.join("&")}` : "";
}

export interface ClientOptions {
  session: Session;
  /** Called once when an authenticated request gets 401: the page goes back to the log-in. */
  onUnauthorized: (message: string) => void;
  /** Origin of the service ("" = the page's own). */
  base?: string;
  fetch?: typeof fetch;
}

export class ApiClient {
  readonly session: Session;
  private readonly onUnauthorized: (message: string) => void;
  private readonly base: string;
  private readonly fetchImpl: typeof fetch;

  constructor(options: ClientOptions) {
    this.session = options.session;
    this.onUnauthorized = options.onUnauthorized;
    this.base = options.base ?? "";
    this.fetchImpl = options.fetch ?? ((input, init) => fetch(input, init));
  }

  /** Send a request; the parsed JSON answer (null for an empty one), or ApiError. */
  async request<T = unknown>(method: Method, path: string, options: RequestOptions = {}): Promise<T> {
    const headers: Record<string, string> = { Accept: "application/json" };
    const token = this.session.token;
    if (!options.anonymous && token) headers.Authorization = `Bearer ${token}`;
    let body: string | undefined;
    if (options.body !== undefined) {
      headers["Content-Type"] = "application/json";
      body = JSON.stringify(options.body);
    }
    const url = this.base + fillPath(path, options.params) + queryString(options.query);
    let response: Response;
    try {
      response = await this.fetchImpl(url, { method: method.toUpperCase(), headers, body });
    } catch {
      throw new ApiError(0, errorLine(0, "", null));
    }
    const text = await response.text();
    let parsed: unknown = null;
    if (text) {
      try {
        parsed = JSON.parse(text);
      } catch {
        parsed = text;
      }
    }
    if (!response.ok) {
      const line = errorLine(response.status, response.statusText, parsed);
      if (response.status === 401 && !options.anonymous) {
        this.session.end();
        this.onUnauthorized(`session ended (${line}): log in again`);
      }
      throw new ApiError(response.status, line);
    }
    return parsed as T;
  }

  get<P extends PathWith<"get">>(path: P, options?: RequestOptions): Promise<Answer<"get", P>> {
    return this.request("get", path, options);
  }

  post<P extends PathWith<"post">>(
    path: P,
    body?: RequestBody<"post", P>,
    options: RequestOptions = {},
  ): Promise<Answer<"post", P>> {
    return this.request("post", path, { ...options, body });
  }

  put<P extends PathWith<"put">>(
    path: P,
    body: RequestBody<"put", P>,
    options: RequestOptions = {},
  ): Promise<Answer<"put", P>> {
    return this.request("put", path, { ...options, body });
  }

  /** Log in; the session holds the token and the user afterwards. */
  async login(username: string, password: string): Promise<LoginPublic> {
    const answer = await this.request<LoginPublic>("post", "/api/auth/login", {
      body: { username, password },
      anonymous: true,
    });
    this.session.start(answer.access_token, answer.user);
    return answer;
  }

  /** The user of the saved token (a 401 ends the session). */
  async me(): Promise<UserBrief> {
    const user = await this.get("/api/auth/me");
    this.session.setUser(user);
    return user;
  }

  /** `ws://host/path?token=...&query`: a browser cannot set a WebSocket's headers. */
  socketUrl(path: string, query: Query = {}, location: { protocol: string; host: string } = window.location): string {
    const scheme = location.protocol === "https:" ? "wss:" : "ws:";
    const origin = this.base ? this.base.replace(/^http/, "ws") : `${scheme}//${location.host}`;
    return origin + path + queryString({ token: this.session.token, ...query });
  }
}
