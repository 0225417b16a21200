// The alarms the top bar counts, as the telemetry stream tells them (docs/monitor.md): the `hello`
// lists the open ones, then `alarm` messages raise, acknowledge and clear them. An alarm that
// cleared before anyone acknowledged it stays (cleared, "new") until someone does: the page reads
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

/** The top bar's line: "no alarms", "2 alarms (1 new)", "no alarms (1 cleared, new)". */
export function alarmLine(s: ReturnType<typeof alarmSummary>): string {
  const cleared = s.unacknowledged > 0 && s.active === 0;
  if (s.active === 0) return cleared ? `no alarms (${s.unacknowledged} cleared, new)` : "no alarms";
  return `${s.active} alarm${s.active > 1 ? "s" : ""}` + (s.unacknowledged ? ` (${s.unacknowledged} new)` : "");
}
