import { describe, expect, it } from "vitest";
import type { AlarmPublic } from "../api/types";
import {
  alarmEnd, alarmRows, bandRuns, customRange, historyBands, historyColumns, HUMIDITY, LiveWindow, rangeOf, shutdownText,
  spanText, TEMPERATURES, thresholds, yRange, type Rule, type SeriesPublic,
} from "./data";

function rule(extra: Partial<Rule>): Rule {
  return { name: "r", kind: "above", channel: "cpu_c", level: "warning", threshold: 60, hysteresis: 2, confirm: 3,
    window_s: 60, enabled: true, title: "", ...extra };
}

function alarm(id: number, raised_at: string, extra: Partial<AlarmPublic> = {}): AlarmPublic {
  return { id, rule: "cpu_warning", level: "warning", value: 61, message: "CPU 61 C", dive_id: null, raised_at,
    acknowledged_by: null, acknowledged_at: null, cleared_at: null, ...extra };
}

describe("the live window", () => {
  it("keeps the last window of samples as uPlot columns, null for a missing reading", () => {
    const w = new LiveWindow(HUMIDITY, 10);
    expect(w.push({ t_host_s: 100, rh_pct: 40 })).toBe(true);
    expect(w.push({ t_host_s: 105, rh_pct: null })).toBe(true);
    expect(w.push({ t_host_s: 105, rh_pct: 41 })).toBe(false); // not newer
    expect(w.push({ rh_pct: 41 })).toBe(false); // no time
    w.push({ t_host_s: 112, rh_pct: 42 });
    expect(w.columns()).toEqual([[105, 112], [null, 42]]);
  });

  it("starts from stored buckets, then live samples follow them", () => {
    const w = new LiveWindow(TEMPERATURES, 600);
    w.seed([[10, 20], [1, 2], [null, 3], [5, 6], [7, 8]]);
    w.push({ t_host_s: 15, cpu_c: 9 }); // older than the stored part: dropped
    w.push({ t_host_s: 25, cpu_c: 9, ssd_c: 9, bat_c: 9, air_c: 9 });
    expect(w.columns()).toEqual([[10, 20, 25], [1, 2, 9], [null, 3, 9], [5, 6, 9], [7, 8, 9]]);
  });
});

describe("history and thresholds", () => {
  it("puts each channel's bucket means on the union of the bucket starts (a gap stays a gap)", () => {
    const s = (channel: string, time: number[], mean: number[]): SeriesPublic =>
      ({ channel, unit: "C", bucket_s: 6, time, min: mean, max: mean, mean, count: mean.map(() => 1) });
    const columns = historyColumns([s("cpu_c", [0, 6, 18], [40, 41, 43]), s("air_c", [6, 12], [20, 21]), s("rh_pct", [0], [35])], TEMPERATURES);
    // air_c is held (stored on change or every 10 s): 21 carries on to 18 s
    expect(columns).toEqual([[0, 6, 12, 18], [40, 41, null, 43], [null, null, null, null], [null, null, null, null], [null, 20, 21, 21]]);
  });

  it("carries a held channel over buckets without a row, but not over a gap longer than the hold", () => {
    const s = (channel: string, time: number[], mean: number[]): SeriesPublic =>
      ({ channel, unit: "C", bucket_s: 6, time, min: mean, max: mean, mean, count: mean.map(() => 1) });
    const cpu = s("cpu_c", [0, 6, 12, 18, 24, 30, 36, 42], [40, 40, 40, 40, 40, 40, 40, 40]);
    const columns = historyColumns([cpu, s("air_c", [0, 42], [20, 22])], TEMPERATURES);
    // 6 and 12 are within 10 s + one 6 s bucket of the row at 0; 18..36 are a gap (no keep-alive)
    expect(columns[4]).toEqual([20, 20, 20, null, null, null, null, 22]);
    expect(historyBands([cpu, s("air_c", [0, 42], [20, 22])], TEMPERATURES).max[3]).toEqual([20, 20, 20, null, null, null, null, 22]);
  });

  it("draws the enabled level rules of the chart's channels, with their units", () => {
    const rules = [
      rule({ name: "cpu_warning" }),
      rule({ name: "cpu_critical", level: "critical", threshold: 70 }),
      rule({ name: "rh_rise", kind: "rise", channel: "rh_pct", threshold: 5 }),
      rule({ name: "rh_warning", channel: "rh_pct" }),
      rule({ name: "air_cold", kind: "below", channel: "air_c", threshold: 2 }),
      rule({ name: "off", enabled: false }),
      rule({ name: "bat_warning", channel: "bat_c", threshold: 45 }),
      rule({ name: "air_warning", channel: "air_c", threshold: 45 }),
      rule({ name: "telemetry_lost", kind: "silence", channel: null, threshold: 3 }),
    ];
    expect(thresholds(rules, TEMPERATURES)).toEqual([
      { value: 60, level: "warning", label: "cpu_warning ≥ 60 °C" },
      { value: 70, level: "critical", label: "cpu_critical ≥ 70 °C" },
      { value: 2, level: "warning", label: "air_cold < 2 °C" },
      { value: 45, level: "warning", label: "bat_warning, air_warning ≥ 45 °C" },
    ]);
    expect(thresholds(rules, HUMIDITY).map((t) => t.label)).toEqual(["rh_warning ≥ 60 %RH"]);
  });

  it("keeps the thresholds in sight on the y axis", () => {
    expect(yRange([[30, null, 35]], [{ value: 60, level: "warning", label: "" }])).toEqual([28, 62]);
    expect(yRange([[null]], [])).toEqual([0, 100]);
  });
});

describe("time ranges and the alarm list", () => {
  it("gives presets ending now and checks a custom range", () => {
    expect(rangeOf("8h", 100_000)).toEqual({ start: 100_000 - 28_800, end: 100_000 });
    expect(customRange("2026-12-15T10:00", "2026-12-15T09:00")).toBe("the end must come after the start");
    expect(customRange("", "2026-12-15T09:00")).toBe("give both the start and the end");
    const r = customRange("2026-12-15T09:00", "2026-12-15T10:30");
    expect(typeof r !== "string" && r.end - r.start).toBe(5400);
  });

  it("lists open and unacknowledged alarms once each, newest first", () => {
    const open = [alarm(1, "2026-12-15T01:00:00Z"), alarm(3, "2026-12-15T01:10:00Z", { acknowledged_by: "op" })];
    const unacknowledged = [alarm(2, "2026-12-15T01:05:00Z", { cleared_at: "2026-12-15T01:06:00Z" }), alarm(1, "2026-12-15T01:00:00Z")];
    expect(alarmRows(open, unacknowledged).map((a) => a.id)).toEqual([3, 2, 1]);
  });
});

describe("min/max bands, the alarm history and shutdowns", () => {
  it("gives each bucket's lowest and highest reading on the means' time axis", () => {
    const s = (channel: string, time: number[], min: number[], max: number[]): SeriesPublic =>
      ({ channel, unit: "C", bucket_s: 6, time, min, max, mean: min.map((m, k) => (m + (max[k] as number)) / 2), count: min.map(() => 3) });
    const history = [s("cpu_c", [0, 6, 18], [39, 40, 42], [41, 43, 44]), s("air_c", [6, 12], [19, 20], [21, 22])];
    const bands = historyBands(history, TEMPERATURES);
    expect(historyColumns(history, TEMPERATURES)[0]).toEqual([0, 6, 12, 18]);
    expect(bands.min[0]).toEqual([39, 40, null, 42]);
    expect(bands.max[0]).toEqual([41, 43, null, 44]);
    expect(bands.max[3]).toEqual([null, 21, 22, 22]); // air_c held over the 6 s bucket
    expect(bands.min[1]).toEqual([null, null, null, null]);
  });

  it("cuts a band at a bucket without readings", () => {
    expect(bandRuns([0, 6, 12, 18, 24], [39, 40, null, 42, 41], [41, 43, null, 44, 40])).toEqual([
      [[0, 39, 41], [6, 40, 43]],
      [[18, 42, 44], [24, 40, 41]],
    ]);
    expect(bandRuns([0, 6], [null, null], [null, null])).toEqual([]);
  });

  it("says how long an alarm lasted and what a shutdown did", () => {
    expect(spanText("2026-12-15T01:00:00Z", "2026-12-15T01:00:12Z")).toBe("12 s");
    expect(spanText("2026-12-15T01:00:00Z", "2026-12-15T01:03:05Z")).toBe("3 min 05 s");
    expect(spanText("2026-12-15T01:00:00Z", "2026-12-15T03:04:00Z")).toBe("2 h 04 min");
    expect(alarmEnd(alarm(1, "2026-12-15T01:00:00Z"))).toBe("still active");
    expect(alarmEnd(alarm(1, "2026-12-15T01:00:00Z", { cleared_at: "2026-12-15T01:00:40Z" }))).toBe("cleared after 40 s");
    expect(shutdownText({ at: "2026-12-15T01:00:00Z", rule: "cpu_critical", sent: true, detail: "" })).toBe("SHUTDOWN sent (cpu_critical)");
    expect(shutdownText({ at: "2026-12-15T01:00:00Z", rule: "cpu_critical", sent: false, detail: "the controller was in SHUTDOWN already" }))
      .toBe("SHUTDOWN not sent (cpu_critical): the controller was in SHUTDOWN already");
  });
});
