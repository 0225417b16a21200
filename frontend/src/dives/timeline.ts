// The dive log's pure side: how each kind of line looks (icon, colour, words), durations and
// clock times, merging lines that arrive live with those read over HTTP, a dive's title.
import type { DiveEventPublic, DivePublic } from "../api/types";

/** The colour family of a line: red, amber, green, blue (people), grey (the service's notes). */
export type Tone = "bad" | "warn" | "ok" | "note" | "system";

export interface KindStyle {
  icon: string;
  label: string;
  tone: Tone;
}

/** The kinds the service writes itself (docs/monitor.md) and the operators' usual ones. */
const KINDS: Record<string, KindStyle> = {
  note: { icon: "✎", label: "note", tone: "note" },
  post_dive_note: { icon: "✎", label: "note after the dive", tone: "system" },
  sighting: { icon: "◉", label: "sighting", tone: "note" },
  sample: { icon: "▣", label: "sample", tone: "note" },
  problem: { icon: "!", label: "problem", tone: "warn" },
  calibration: { icon: "◎", label: "calibration", tone: "system" },
  alarm: { icon: "⚠", label: "alarm", tone: "warn" },
  alarm_ack: { icon: "✔", label: "alarm acknowledged", tone: "system" },
  alarm_clear: { icon: "✓", label: "alarm cleared", tone: "ok" },
  gap: { icon: "✕", label: "telemetry lost", tone: "bad" },
  gap_end: { icon: "↻", label: "telemetry back", tone: "ok" },
  shutdown: { icon: "■", label: "SHUTDOWN", tone: "bad" },
  service_stop: { icon: "‖", label: "service stopped", tone: "warn" },
  service_restart: { icon: "↻", label: "service restarted", tone: "warn" },
  dive_start: { icon: "▶", label: "dive started", tone: "ok" },
  dive_end: { icon: "■", label: "dive ended", tone: "system" },
};

/** The quick buttons of the note box: kinds an operator adds with one press. */
export const QUICK_KINDS = ["sighting", "sample", "problem"] as const;

/** How a line of `kind` looks; an alarm whose text says critical is red; other kinds a dot. */
export function kindStyle(kind: string, text = ""): KindStyle {
  const known = KINDS[kind];
  if (known) {
    if (kind === "alarm" && /^critical\b/i.test(text)) return { ...known, label: "critical alarm", tone: "bad" };
    return known;
  }
  return { icon: "•", label: kind.replace(/_/g, " "), tone: "note" };
}

/** `65 s` -> "1 min 05 s"; `3725 s` -> "1 h 02 min"; under a minute "42 s". */
export function formatDuration(seconds: number): string {
  if (!Number.isFinite(seconds) || seconds < 0) return "–";
  const s = Math.floor(seconds);
  if (s < 60) return `${s} s`;
  const minutes = Math.floor(s / 60);
  if (minutes < 60) return `${minutes} min ${String(s % 60).padStart(2, "0")} s`;
  return `${Math.floor(minutes / 60)} h ${String(minutes % 60).padStart(2, "0")} min`;
}

/** How long a dive ran (or runs, until `now`), in seconds. */
export function diveSeconds(dive: Pick<DivePublic, "started_at" | "ended_at">, now: number = Date.now()): number {
  const end = dive.ended_at ? Date.parse(dive.ended_at) : now;
  return Math.max(0, (end - Date.parse(dive.started_at)) / 1000);
}

const pad = (n: number): string => String(n).padStart(2, "0");

/** "14:03:27", in the browser's time zone. */
export function clock(at: Date): string {
  return `${pad(at.getHours())}:${pad(at.getMinutes())}:${pad(at.getSeconds())}`;
}

/** "2026-12-15 14:03" in the browser's time zone; "today 14:03" on the day of `now`. */
export function dateTime(at: Date, now: Date = new Date()): string {
  if (at.toDateString() === now.toDateString()) return `today ${pad(at.getHours())}:${pad(at.getMinutes())}`;
  return `${at.getFullYear()}-${pad(at.getMonth() + 1)}-${pad(at.getDate())} ${pad(at.getHours())}:${pad(at.getMinutes())}`;
}

/** How far into the dive: "+12 min 05 s" ("+2 s", "+1 h 02 min"); "" before its start. */
export function sinceStart(at: Date, startedAt: Date): string {
  const s = (at.getTime() - startedAt.getTime()) / 1000;
  return s < 0 ? "" : `+${formatDuration(s)}`;
}

/** The lines of a dive in time order (ties by id), each once: HTTP reads and live lines mixed. */
export function mergeEvents(known: readonly DiveEventPublic[], incoming: readonly DiveEventPublic[]): DiveEventPublic[] {
  const byId = new Map<number, DiveEventPublic>();
  for (const event of [...known, ...incoming]) byId.set(event.id, event);
  return [...byId.values()].sort((a, b) => Date.parse(a.at) - Date.parse(b.at) || a.id - b.id);
}

/** The first line of the dive's notes (its name), or "Dive N". */
export function diveTitle(dive: Pick<DivePublic, "id" | "notes">): string {
  const first = dive.notes.split("\n")[0]?.trim() ?? "";
  return first ? first : `Dive ${dive.id}`;
}

/** The text of a quick event: what the box holds, or the kind's own word when it is empty. */
export function eventText(kind: string, typed: string): string {
  const text = typed.trim();
  return text || kindStyle(kind).label;
}
