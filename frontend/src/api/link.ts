// The state of a live connection, as the top bar shows it: connected (messages arrive), stale (the
// socket is open but nothing came for a while), offline (no socket: reconnecting). Pure: the
// caller passes the clock, so tests drive it without waiting.

export type LinkState = "connected" | "stale" | "offline";

export class LinkMonitor {
  /** Milliseconds without a message after which an open link is stale. */
  readonly staleAfterMs: number;
  private open = false;
  private lastMs = 0;

  constructor(staleAfterMs: number) {
    this.staleAfterMs = staleAfterMs;
  }

  /** The socket opened at `nowMs` (counts as a message: stale only after a quiet period). */
  opened(nowMs: number): void {
    this.open = true;
    this.lastMs = nowMs;
  }

  message(nowMs: number): void {
    this.lastMs = Math.max(this.lastMs, nowMs);
  }

  closed(): void {
    this.open = false;
  }

  /** Milliseconds since the last message (or the opening), Infinity when offline. */
  ageMs(nowMs: number): number {
    return this.open ? Math.max(0, nowMs - this.lastMs) : Infinity;
  }

  state(nowMs: number): LinkState {
    if (!this.open) return "offline";
    return this.ageMs(nowMs) > this.staleAfterMs ? "stale" : "connected";
  }
}

/** Delay before reconnect attempt `attempt` (0, 1, ...): 0.5 s doubling to at most `maxMs`. */
export function backoffMs(attempt: number, maxMs = 8000): number {
  return Math.min(maxMs, 500 * 2 ** Math.max(0, attempt));
}

/** The words of a state for people (the top bar's pill). */
export function stateLabel(state: LinkState, ageMs: number): string {
  if (state === "connected") return "connected";
  if (state === "stale") return `stale: nothing for ${Math.round(ageMs / 1000)} s`;
  return "offline: reconnecting";
}
