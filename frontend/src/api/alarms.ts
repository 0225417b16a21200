// The alarms the top bar counts, as the telemetry stream tells them (docs/monitor.md): the `hello`
// lists the open ones, then `alarm` messages raise, acknowledge and clear them. An alarm that
// cleared before anyone acknowledged it stays (cleared, unacknowledged) until someone does: the page reads
// `GET /api/alarms?state=unacknowledged` for those (`mergeAlarms`). Pure: a map in, a map out.
import type { AlarmPublic, TelemetryMessage } from "./types";

export type AlarmMap = ReadonlyMap<string, AlarmPublic>;

/** The key of an alarm (an alarm the store could not take has no id: its rule and time). */
export function alarmKey(alarm: AlarmPublic): string {
  return alarm.id !== null ? `#${alarm.id}` : `${alarm.rule}@${alarm.raised_at}`;
}

/** Still to show: open, or cleared but nobody has acknowledged it (and it can be: it has an id). */
function kept(alarm: AlarmPublic): boolean {
  return !alarm.cleared_at || (!alarm.acknowledged_by && alarm.id !== null);
}

/** The alarms after `message` (the same map when it changes nothing). */
export function applyAlarmMessage(alarms: AlarmMap, message: TelemetryMessage): AlarmMap {
  if (message.type === "hello") {
    // the hello lists the open ones; keep the cleared, unacknowledged ones known already
    const next = new Map(message.alarms.map((a) => [alarmKey(a), a]));
    for (const [key, a] of alarms) if (a.cleared_at && kept(a) && !next.has(key)) next.set(key, a);
    return next;
  }
  if (message.type !== "alarm") return alarms;
  const next = new Map(alarms);
  const key = alarmKey(message.alarm);
  const known = alarms.get(key);
  let alarm = message.alarm;
  if (message.change === "cleared" && !alarm.cleared_at) alarm = { ...alarm, cleared_at: new Date().toISOString() };
  if (known?.acknowledged_by && !alarm.acknowledged_by) {
    // an acknowledgement known already stands (messages may cross)
    alarm = { ...alarm, acknowledged_by: known.acknowledged_by, acknowledged_at: known.acknowledged_at };
  }
  if (kept(alarm)) next.set(key, alarm);
  else next.delete(key);
  return next;
}

/** Add the alarms of `GET /api/alarms?state=unacknowledged` not known yet (the stream is newer). */
export function mergeAlarms(alarms: AlarmMap, listed: readonly AlarmPublic[]): AlarmMap {
  const fresh = listed.filter((a) => kept(a) && !alarms.has(alarmKey(a)));
  if (!fresh.length) return alarms;
  const next = new Map(alarms);
  for (const a of fresh) next.set(alarmKey(a), a);
  return next;
}

/** What the top bar shows: the open alarms, those nobody has acknowledged (open or cleared), the
 * worst open level. */
export function alarmSummary(alarms: AlarmMap): {
  active: number;
  unacknowledged: number;
  critical: boolean;
} {
  let active = 0;
  let unacknowledged = 0;
  let critical = false;
  for (const alarm of alarms.values()) {
    if (!alarm.acknowledged_by) unacknowledged += 1;
    if (alarm.cleared_at) continue;
    active += 1;
    if (alarm.level === "critical") critical = true;
  }
  return { active, unacknowledged, critical };
}

/** The top bar's alarm pill: its words and its colour (a `.pill` class; "unknown" is grey).
 *
 * - the stream is not live (offline or stale): "alarms: unknown (offline)", grey: what the page
 *   knew may be out of date, so it claims nothing;
 * - "no active alarms" (green); "no active alarms · 3 cleared unacknowledged" (amber);
 * - "2 active alarms" (all acknowledged) or "2 active · 3 to acknowledge" (open or cleared ones
 *   nobody has acknowledged yet), red when an open one is critical, else amber.
 */
export function alarmPill(
  s: ReturnType<typeof alarmSummary>,
  link: "connected" | "stale" | "offline",
): { text: string; tone: "connected" | "stale" | "offline" | "unknown" } {
  if (link !== "connected") return { text: `alarms: unknown (${link})`, tone: "unknown" };
  if (s.active === 0) {
    if (s.unacknowledged === 0) return { text: "no active alarms", tone: "connected" };
    return { text: `no active alarms · ${s.unacknowledged} cleared unacknowledged`, tone: "stale" };
  }
  const tone = s.critical ? "offline" : "stale";
  if (s.unacknowledged === 0) return { text: `${s.active} active alarm${s.active > 1 ? "s" : ""}`, tone };
  return { text: `${s.active} active · ${s.unacknowledged} to acknowledge`, tone };
}
