import { describe, expect, it } from "vitest";
import { alarmPill, alarmSummary, applyAlarmMessage, mergeAlarms, type AlarmMap } from "./alarms";
import type { AlarmPublic } from "./types";

function alarm(id: number | null, level = "warning", extra: Partial<AlarmPublic> = {}): AlarmPublic {
  return {
    id, rule: `rule${id}`, level, value: 61, message: "CPU 61 C", dive_id: null,
    raised_at: "2026-12-15T00:00:00Z", acknowledged_by: null, acknowledged_at: null, cleared_at: null,
    ...extra,
  };
}

describe("alarms from the telemetry stream", () => {
  it("starts from the hello, then raises, acknowledges and clears", () => {
    let map: AlarmMap = new Map();
    map = applyAlarmMessage(map, { type: "hello", user: "ann", alarms: [alarm(1)], dive_id: null, latest: null });
    expect(alarmSummary(map)).toEqual({ active: 1, unacknowledged: 1, critical: false });
    map = applyAlarmMessage(map, { type: "alarm", change: "raised", alarm: alarm(2, "critical") });
    expect(alarmSummary(map)).toEqual({ active: 2, unacknowledged: 2, critical: true });
    map = applyAlarmMessage(map, {
      type: "alarm", change: "acknowledged", alarm: alarm(2, "critical", { acknowledged_by: "op" }),
    });
    expect(alarmSummary(map)).toEqual({ active: 2, unacknowledged: 1, critical: true });
    map = applyAlarmMessage(map, { type: "alarm", change: "cleared", alarm: alarm(2, "critical", { cleared_at: "x" }) });
    expect(alarmSummary(map)).toEqual({ active: 1, unacknowledged: 1, critical: false });
  });

  it("keys an alarm without an id by its rule and time, and ignores other messages", () => {
    const map = applyAlarmMessage(new Map(), { type: "alarm", change: "raised", alarm: alarm(null) });
    expect([...map.keys()]).toEqual(["rulenull@2026-12-15T00:00:00Z"]);
    expect(applyAlarmMessage(map, { type: "sample", sample: {} })).toBe(map);
  });
});

describe("an alarm that cleared before anyone acknowledged it", () => {
  it("stays (cleared, unacknowledged) until acknowledged, across a reconnect, and from the unacknowledged list", () => {
    let map: AlarmMap = applyAlarmMessage(new Map(), { type: "alarm", change: "raised", alarm: alarm(5) });
    map = applyAlarmMessage(map, { type: "alarm", change: "cleared", alarm: alarm(5, "warning", { cleared_at: "x" }) });
    expect(alarmSummary(map)).toEqual({ active: 0, unacknowledged: 1, critical: false });
    expect(alarmPill(alarmSummary(map), "connected").text).toBe("no active alarms · 1 cleared unacknowledged");
    map = applyAlarmMessage(map, { type: "hello", user: "ann", alarms: [alarm(6)], dive_id: null, latest: null });
    expect([...map.keys()].sort()).toEqual(["#5", "#6"]);
    expect(alarmPill(alarmSummary(map), "connected").text).toBe("1 active · 2 to acknowledge");
    map = applyAlarmMessage(map, {
      type: "alarm", change: "acknowledged", alarm: alarm(5, "warning", { cleared_at: "x", acknowledged_by: "op" }),
    });
    expect([...map.keys()]).toEqual(["#6"]);
    const listed = [alarm(7, "warning", { cleared_at: "y" }), alarm(6), alarm(8, "warning", { cleared_at: "y", acknowledged_by: "op" })];
    map = mergeAlarms(map, listed);
    expect([...map.keys()].sort()).toEqual(["#6", "#7"]);
    expect(mergeAlarms(map, listed)).toBe(map);
  });
});

describe("the top bar's alarm pill", () => {
  const s = (active: number, unacknowledged: number, critical = false) => ({ active, unacknowledged, critical });
  it("says plainly what is active and what is left to acknowledge", () => {
    expect(alarmPill(s(0, 0), "connected")).toEqual({ text: "no active alarms", tone: "connected" });
    expect(alarmPill(s(0, 3), "connected")).toEqual({ text: "no active alarms · 3 cleared unacknowledged", tone: "stale" });
    expect(alarmPill(s(1, 0), "connected")).toEqual({ text: "1 active alarm", tone: "stale" });
    expect(alarmPill(s(2, 0), "connected")).toEqual({ text: "2 active alarms", tone: "stale" });
    expect(alarmPill(s(2, 3, true), "connected")).toEqual({ text: "2 active · 3 to acknowledge", tone: "offline" });
  });
  it("claims nothing while the stream is not live", () => {
    expect(alarmPill(s(0, 0), "offline")).toEqual({ text: "alarms: unknown (offline)", tone: "unknown" });
    expect(alarmPill(s(2, 1, true), "stale")).toEqual({ text: "alarms: unknown (stale)", tone: "unknown" });
  });
});
