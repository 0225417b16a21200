// The telemetry view's data, pure: the live window of samples, history buckets as uPlot columns,
// the thresholds of the alarm rules, the time ranges, the alarm list (docs/monitor.md).
import type { components } from "../api/schema";
import type { AlarmPublic } from "../api/types";

type Schemas = components["schemas"];
export type Rule = Schemas["Rule"];
export type HistoryPublic = Schemas["HistoryPublic"];
export type SeriesPublic = Schemas["SeriesPublic"];
export type ShutdownPublic = Schemas["ShutdownPublic"];

export interface Channel {
  id: "cpu_c" | "ssd_c" | "bat_c" | "air_c" | "rh_pct";
  label: string;
  unit: string;
  colour: string;
  /** Stored only when it changes or every `HOLD_S` (docs/monitor.md `HeldChannels`): between its
   * rows the reading held, so a bucket without one carries the last value forward. */
  held?: boolean;
}

/** The longest a held channel goes without a stored row, seconds (the recorder's keep-alive). */
export const HOLD_S = 10;

/** The temperatures (one chart, °C) and the humidity (another, %RH). */
export const TEMPERATURES: readonly Channel[] = [
  { id: "cpu_c", label: "CPU heat sink", unit: "°C", colour: "#ff7a45" },
  { id: "ssd_c", label: "SSD", unit: "°C", colour: "#ffd84a" },
  { id: "bat_c", label: "battery", unit: "°C", colour: "#c792ff" },
  { id: "air_c", label: "air", unit: "°C", colour: "#4fd1c5", held: true },
];
export const HUMIDITY: readonly Channel[] = [{ id: "rh_pct", label: "humidity", unit: "%RH", colour: "#4aa3ff", held: true }];

/** uPlot's columns: times (UTC seconds), then one series per channel (null: no reading). */
export type Columns = [number[], ...(number | null)[][]];

/** The last `windowS` seconds of live samples for some channels, as uPlot columns. */
export class LiveWindow {
  readonly time: number[] = [];
  readonly values: (number | null)[][];

  constructor(
    readonly channels: readonly Channel[],
    readonly windowS = 600,
  ) {
    this.values = channels.map(() => []);
  }

  /** Add a sample (`t_host_s` and the channels' readings); older than the window drops out. */
  push(sample: Record<string, unknown>): boolean {
    const t = sample["t_host_s"];
    if (typeof t !== "number" || !Number.isFinite(t)) return false;
    const last = this.time[this.time.length - 1];
    if (last !== undefined && t <= last) return false; // history and stream overlap
    this.time.push(t);
    this.channels.forEach((c, i) => {
      const v = sample[c.id];
      (this.values[i] as (number | null)[]).push(typeof v === "number" && Number.isFinite(v) ? v : null);
    });
    this.trim(t);
    return true;
  }

  /** Start from stored buckets (their means), then live samples follow. */
  seed(columns: Columns): void {
    const [times, ...series] = columns;
    times.forEach((t, k) => {
      this.time.push(t);
      this.values.forEach((v, i) => v.push(series[i]?.[k] ?? null));
    });
    const last = this.time[this.time.length - 1];
    if (last !== undefined) this.trim(last);
  }

  private trim(now: number): void {
    let drop = 0;
    while (drop < this.time.length && (this.time[drop] as number) < now - this.windowS) drop += 1;
    if (drop) {
      this.time.splice(0, drop);
      for (const v of this.values) v.splice(0, drop);
    }
  }

  columns(): Columns {
    return [this.time, ...this.values];
  }
}

type Bucketed = "mean" | "min" | "max";

/** Fill the nulls of a held channel's `column` on axis `times` with the last value before them,
 * up to `HOLD_S` plus one bucket after it (a longer absence is a real gap: the link was down). */
function holdForward(times: readonly number[], column: (number | null)[]): void {
  let step = Infinity;
  for (let k = 1; k < times.length; k += 1) step = Math.min(step, (times[k] as number) - (times[k - 1] as number));
  let last: number | null = null;
  let lastT = -Infinity;
  times.forEach((t, k) => {
    const v = column[k];
    if (v !== null && v !== undefined) {
      last = v;
      lastT = t;
    } else if (last !== null && t - lastT <= HOLD_S + step) column[k] = last;
  });
}

/** The bucket starts of `channels` (the union over their series), and each channel's `field`
 * on that axis (null where the channel has no bucket; a held channel's last value carried
 * forward, `holdForward`). */
function aligned(history: readonly SeriesPublic[], channels: readonly Channel[], fields: readonly Bucketed[]): [number[], (number | null)[][][]] {
  const byChannel = new Map(history.map((s) => [s.channel, s]));
  const times = [...new Set(history.filter((s) => channels.some((c) => c.id === s.channel)).flatMap((s) => s.time))]
    .sort((a, b) => a - b);
  const index = new Map(times.map((t, k) => [t, k]));
  const columns = fields.map((field) =>
    channels.map((c) => {
      const column: (number | null)[] = times.map(() => null);
      const s = byChannel.get(c.id);
      s?.time.forEach((t, k) => {
        column[index.get(t) as number] = s[field][k] ?? null;
      });
      if (c.held) holdForward(times, column);
      return column;
    }),
  );
  return [times, columns];
}

/** The stored buckets of `channels` on one time axis (the union of the buckets' starts): means. */
export function historyColumns(history: readonly SeriesPublic[], channels: readonly Channel[]): Columns {
  const [times, [means]] = aligned(history, channels, ["mean"]);
  return [times, ...(means as (number | null)[][])];
}

/** The lowest and highest reading of each bucket, per channel, on `historyColumns`' time axis. */
export interface Bands {
  min: (number | null)[][];
  max: (number | null)[][];
}

export function historyBands(history: readonly SeriesPublic[], channels: readonly Channel[]): Bands {
  const [, [min, max]] = aligned(history, channels, ["min", "max"]);
  return { min: min as (number | null)[][], max: max as (number | null)[][] };
}

/** The runs of a band without a gap, as `[t, low, high]` points (a bucket without a reading
 * ends a run, so a gap stays a gap; a run of one bucket is drawn as a bar). */
export function bandRuns(time: readonly number[], low: readonly (number | null)[], high: readonly (number | null)[]): [number, number, number][][] {
  const runs: [number, number, number][][] = [];
  let run: [number, number, number][] = [];
  time.forEach((t, k) => {
    const lo = low[k];
    const hi = high[k];
    if (lo === null || lo === undefined || hi === null || hi === undefined) {
      if (run.length) runs.push(run);
      run = [];
    } else run.push([t, Math.min(lo, hi), Math.max(lo, hi)]);
  });
  if (run.length) runs.push(run);
  return runs;
}

export interface Threshold {
  value: number;
  level: "warning" | "critical";
  label: string;
}

/** The enabled level rules (above/below) of `channels` as lines: "cpu_warning 60 °C". */
export function thresholds(rules: readonly Rule[], channels: readonly Channel[]): Threshold[] {
  const units = new Map(channels.map((c) => [c.id as string, c.unit]));
  const lines = new Map<string, { value: number; level: Threshold["level"]; names: string[]; sign: string; unit: string }>();
  for (const r of rules) {
    if (r.enabled === false || (r.kind !== "above" && r.kind !== "below") || !r.channel || !units.has(r.channel)) continue;
    const level = r.level === "critical" ? "critical" : "warning";
    const sign = r.kind === "below" ? "<" : "≥";
    const key = `${r.threshold}${level}${sign}`; // rules on one line: one label naming them all
    const line = lines.get(key) ?? { value: r.threshold, level, names: [], sign, unit: units.get(r.channel) as string };
    line.names.push(r.name);
    lines.set(key, line);
  }
  return [...lines.values()].map((l) => ({ value: l.value, level: l.level, label: `${l.names.join(", ")} ${l.sign} ${l.value} ${l.unit}` }));
}

/** A y range holding the data and the thresholds, padded: a limit is always in sight. */
export function yRange(values: readonly (readonly (number | null)[])[], lines: readonly Threshold[], pad = 2): [number, number] {
  let lo = Infinity;
  let hi = -Infinity;
  for (const column of values) for (const v of column) if (v !== null) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
  for (const t of lines) { lo = Math.min(lo, t.value); hi = Math.max(hi, t.value); }
  if (!Number.isFinite(lo)) return [0, 100];
  return [Math.floor(lo - pad), Math.ceil(hi + pad)];
}

export type RangePreset = "live" | "1h" | "8h" | "24h" | "custom";
export const PRESET_S: Record<"1h" | "8h" | "24h", number> = { "1h": 3600, "8h": 8 * 3600, "24h": 86400 };

/** `[start, end)` in UTC seconds of a preset ending `now`, or of a custom pair of local inputs. */
export function rangeOf(preset: "1h" | "8h" | "24h", nowS: number): { start: number; end: number } {
  return { start: nowS - PRESET_S[preset], end: nowS };
}

/** A custom range from two `datetime-local` values (local time), or the reason it is refused. */
export function customRange(from: string, to: string): { start: number; end: number } | string {
  const start = Date.parse(from) / 1000;
  const end = Date.parse(to) / 1000;
  if (!Number.isFinite(start) || !Number.isFinite(end)) return "give both the start and the end";
  if (end <= start) return "the end must come after the start";
  if (end - start > 366 * 86400) return "at most a year at a time";
  return { start, end };
}

/** The alarms to list: the open ones and those nobody has acknowledged, each once, newest first. */
export function alarmRows(...lists: readonly (readonly AlarmPublic[])[]): AlarmPublic[] {
  const byKey = new Map<string, AlarmPublic>();
  for (const list of lists) for (const a of list) byKey.set(a.id !== null ? `#${a.id}` : `${a.rule}@${a.raised_at}`, a);
  return [...byKey.values()].sort((a, b) => Date.parse(b.raised_at) - Date.parse(a.raised_at));
}

/** A UTC time as the local clock shows it: "14:03:07", with the date when not today. */
export function localTime(iso: string | null | undefined, now: Date = new Date()): string {
  if (!iso) return "–";
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return "–";
  const time = d.toLocaleTimeString([], { hour: "2-digit", minute: "2-digit", second: "2-digit", hour12: false });
  return d.toDateString() === now.toDateString() ? time : `${d.toLocaleDateString()} ${time}`;
}

/** "12 s", "3 min 05 s", "2 h 04 min": how long from `fromIso` to `toIso`. */
export function spanText(fromIso: string, toIso: string): string {
  const s = Math.max(0, Math.round((Date.parse(toIso) - Date.parse(fromIso)) / 1000));
  if (!Number.isFinite(s)) return "–";
  if (s < 60) return `${s} s`;
  if (s < 3600) return `${Math.floor(s / 60)} min ${String(s % 60).padStart(2, "0")} s`;
  return `${Math.floor(s / 3600)} h ${String(Math.floor((s % 3600) / 60)).padStart(2, "0")} min`;
}

/** A line of the alarm history: how it ended ("cleared after 3 min 05 s", "still active"). */
export function alarmEnd(a: AlarmPublic): string {
  return a.cleared_at === null ? "still active" : `cleared after ${spanText(a.raised_at, a.cleared_at)}`;
}

/** A shutdown record in words: "SHUTDOWN sent (cpu_critical)" or "SHUTDOWN not sent (…): why". */
export function shutdownText(s: ShutdownPublic): string {
  const head = `SHUTDOWN ${s.sent ? "sent" : "not sent"} (${s.rule})`;
  return s.detail ? `${head}: ${s.detail}` : head;
}
