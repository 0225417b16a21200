// A WebSocket that reconnects (with back-off) and tracks its LinkState. The token goes in the
// query (`?token=`): the backend's WebSocket routes read it there (docs/service.md); a refused
// token is an HTTP 401 before the upgrade, which a browser sees only as a closed socket, so
// `onRefused` lets the page check the session after a connection that never opened.
import { backoffMs, LinkMonitor, type LinkState } from "./link";
import type { TelemetryMessage } from "./types";

/** A text message of `WS /api/ws/telemetry`, or null when it is not JSON. */
export function parseTelemetry(text: string): TelemetryMessage | null {
  try {
    return JSON.parse(text) as TelemetryMessage;
  } catch {
    return null;
  }
}

export interface SocketOptions {
  /** The URL of each attempt (built anew: the token may have changed). */
  url: () => string;
  staleAfterMs: number;
  onText?: (text: string) => void;
  onBinary?: (data: ArrayBuffer) => void;
  onState?: (state: LinkState) => void;
  /** An attempt closed without opening (code and reason as the browser gives them). */
  onRefused?: (code: number, reason: string) => void;
  /** Close codes after which no reconnect is tried (e.g. 1008: bad options). */
  finalCodes?: number[];
}

export class LiveSocket {
  readonly link: LinkMonitor;
  private readonly options: SocketOptions;
  private socket: WebSocket | null = null;
  private attempt = 0;
  private retry: ReturnType<typeof setTimeout> | null = null;
  private ticker: ReturnType<typeof setInterval> | null = null;
  private lastState: LinkState = "offline";
  private stopped = false;
  /** The reason of the last close, for the page ("" while none). */
  lastClose = "";

  constructor(options: SocketOptions) {
    this.options = options;
    this.link = new LinkMonitor(options.staleAfterMs);
  }

  start(): void {
    this.stopped = false;
    this.connect();
    this.ticker = setInterval(() => this.report(), 500);
  }

  stop(): void {
    this.stopped = true;
    if (this.retry) clearTimeout(this.retry);
    if (this.ticker) clearInterval(this.ticker);
    this.retry = this.ticker = null;
    const socket = this.socket;
    this.socket = null;
    socket?.close(1000, "page left");
    this.link.closed();
    this.report();
  }

  /** Send a text message when open (false otherwise). */
  send(text: string): boolean {
    if (this.socket?.readyState !== WebSocket.OPEN) return false;
    this.socket.send(text);
    return true;
  }

  state(): LinkState {
    return this.link.state(Date.now());
  }

  /** Close and open again at once (new options in the URL). */
  reopen(): void {
    const socket = this.socket;
    this.socket = null;
    socket?.close(1000, "reopened");
    this.link.closed();
    this.attempt = 0;
    if (this.retry) clearTimeout(this.retry);
    this.connect();
  }

  private connect(): void {
    if (this.stopped) return;
    let opened = false;
    const socket = new WebSocket(this.options.url());
    socket.binaryType = "arraybuffer";
    this.socket = socket;
    socket.onopen = () => {
      if (this.socket !== socket) return;
      opened = true;
      this.attempt = 0;
      this.link.opened(Date.now());
      this.report();
    };
    socket.onmessage = (event: MessageEvent) => {
      if (this.socket !== socket) return;
      this.link.message(Date.now());
      if (typeof event.data === "string") this.options.onText?.(event.data);
      else if (event.data instanceof ArrayBuffer) this.options.onBinary?.(event.data);
      this.report();
    };
    socket.onclose = (event: CloseEvent) => {
      if (this.socket !== socket) return;
      this.socket = null;
      this.link.closed();
      this.lastClose = event.reason || (opened ? "" : "could not connect");
      this.report();
      if (!opened) this.options.onRefused?.(event.code, event.reason);
      if (this.stopped || this.options.finalCodes?.includes(event.code)) return;
      this.retry = setTimeout(() => this.connect(), backoffMs(this.attempt++));
    };
  }

  private report(): void {
    const state = this.state();
    if (state !== this.lastState) {
      this.lastState = state;
      this.options.onState?.(state);
    }
  }
}
