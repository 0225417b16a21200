// The active alarms as the telemetry stream tells them (docs/monitor.md): the `hello` lists them,
// then `alarm` messages raise, acknowledge and clear them. Pure: a map in, a map out.
import type { AlarmPublic, TelemetryMessage } from "./types";

export type AlarmMap = ReadonlyMap<string, AlarmPublic>;

/** The key of an alarm (an alarm the store could not take has no id: its rule and time). */
export function alarmKey(alarm: AlarmPublic): string {
  return alarm.id !== null ? `#${alarm.id}` : `${alarm.rule}@${alarm.raised_at}`;
}

/** The active alarms after `message` (the same map when it changes nothing). */
export function applyAlarmMessage(alarms: AlarmMap, message: TelemetryMessage): AlarmMap {
  if (message.type === "hello") {
    return new Map(message.alarms.map((a) => [alarmKey(a), a]));
  }
  if (message.type !== "alarm") return alarms;
  const next = new Map(alarms);
  const key = alarmKey(message.alarm);
  if (message.change === "cleared" || message.alarm.cleared_at) next.delete(key);
  else next.set(key, message.alarm);
  return next;
}

/** What the top bar shows: all active alarms, those nobody has acknowledged, the worst level. */
export function alarmSummary(alarms: AlarmMap): {
  active: number;
  unacknowledged: number;
  critical: boolean;
} {
  let unacknowledged = 0;
  let critical = false;
  for (const alarm of alarms.values()) {
    if (!alarm.acknowledged_by) unacknowledged += 1;
    if (alarm.level === "critical") critical = true;
  }
  return { active: alarms.size, unacknowledged, critical };
}
