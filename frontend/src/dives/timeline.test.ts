import { describe, expect, it } from "vitest";
import type { DiveEventPublic } from "../api/types";
import { clock, dateTime, diveSeconds, diveTitle, eventText, formatDuration, kindStyle, mergeEvents, sinceStart } from "./timeline";

const event = (id: number, at: string, kind = "note"): DiveEventPublic => ({ id, dive_id: 1, at, kind, text: `e${id}`, by: "olga" });

describe("dive timeline", () => {
  it("styles the service's kinds, critical alarms red, unknown kinds in words", () => {
    expect(kindStyle("gap").tone).toBe("bad");
    expect(kindStyle("gap_end").tone).toBe("ok");
    expect(kindStyle("alarm", "warning: cpu_c 61 C").tone).toBe("warn");
    expect(kindStyle("alarm", "critical: cpu_c 71 C")).toMatchObject({ tone: "bad", label: "critical alarm" });
    expect(kindStyle("service_restart").label).toBe("service restarted");
    expect(kindStyle("fish_count")).toMatchObject({ label: "fish count", icon: "•" });
  });

  it("formats durations with units", () => {
    expect(formatDuration(42.7)).toBe("42 s");
    expect(formatDuration(65)).toBe("1 min 05 s");
    expect(formatDuration(3725)).toBe("1 h 02 min");
    expect(formatDuration(-1)).toBe("–");
    expect(diveSeconds({ started_at: "2026-12-15T01:00:00Z", ended_at: "2026-12-15T01:10:30Z" })).toBe(630);
    expect(diveSeconds({ started_at: "2026-12-15T01:00:00Z", ended_at: null }, Date.parse("2026-12-15T01:00:05Z"))).toBe(5);
  });

  it("gives clock times and the time into the dive", () => {
    const start = new Date(2026, 11, 15, 9, 5, 0);
    expect(clock(new Date(2026, 11, 15, 9, 5, 7))).toBe("09:05:07");
    expect(sinceStart(new Date(2026, 11, 15, 9, 17, 5), start)).toBe("+12 min 05 s");
    expect(sinceStart(new Date(2026, 11, 15, 10, 7, 5), start)).toBe("+1 h 02 min");
    expect(sinceStart(new Date(2026, 11, 15, 9, 4, 0), start)).toBe("");
    expect(dateTime(new Date(2026, 11, 15, 9, 5, 0), new Date(2026, 11, 15, 23, 0, 0))).toBe("today 09:05");
    expect(dateTime(new Date(2026, 11, 14, 9, 5, 0), new Date(2026, 11, 15, 1, 0, 0))).toBe("2026-12-14 09:05");
  });

  it("merges live and read lines once each, in time order", () => {
    const read = [event(1, "2026-12-15T01:00:00Z"), event(3, "2026-12-15T01:00:02Z")];
    const live = [event(3, "2026-12-15T01:00:02Z"), event(2, "2026-12-15T01:00:01Z"), event(4, "2026-12-15T01:00:02Z")];
    expect(mergeEvents(read, live).map((e) => e.id)).toEqual([1, 2, 3, 4]);
  });

  it("names a dive by its notes' first line and fills empty quick events", () => {
    expect(diveTitle({ id: 7, notes: "Pipe survey\nnorth wall" })).toBe("Pipe survey");
    expect(diveTitle({ id: 7, notes: "  " })).toBe("Dive 7");
    expect(eventText("sighting", "  ")).toBe("sighting");
    expect(eventText("sighting", " cod at 2 m ")).toBe("cod at 2 m");
  });
});
