import { describe, expect, it } from "vitest";
import type { AutoVergePublic, RigState } from "../api/types";
import {
  autoVergeSummary,
  calibrationLine,
  convergenceDeg,
  latchedShutdown,
  limitsText,
  parseDistance,
  parseLimits,
  parseTable,
  pollDelay,
  signed,
  sliderPreview,
  sliderRange,
  stateLabel,
  vergeCommand,
} from "./model";

const calibration: RigState["calibration"] = {
  how: "exact", version_ids: [1], verge_steps: 0, key: "v1", medium: "water", warnings: [],
};
function state(over: Partial<RigState> = {}): RigState {
  return {
    connected: true, controller: "sim", positions: { L: 0, R: 0 }, targets: { L: 0, R: 0 }, state: "IDLE",
    limits: { L: [-8, 8], R: [-8, 8] }, verge_steps: 0,
    angles: {
      deg_per_step: 5.625, commanded_deg: { L: 0, R: 0 }, target_deg: { L: 0, R: 0 },
      commanded_convergence_deg: 0, estimated_convergence_deg: null, estimate_source: null,
    },
    calibration, ...over,
  };
}

describe("slider", () => {
  it("spans the overlap of both soft ranges, the defaults before STATUS", () => {
    expect(sliderRange({ L: [-4, 8], R: [-8, 3] })).toEqual([-4, 3]);
    expect(sliderRange(null)).toEqual([-8, 8]);
  });
  it("previews the target and its commanded angle before sending", () => {
    expect(sliderPreview(-2, 5.625)).toBe("target −2 steps · 22.5° converged");
    expect(sliderPreview(1, 5.625)).toBe("target +1 steps · 11.3° diverged");
    expect(sliderPreview(0, 5.625)).toBe("target 0 steps · 0.0° parallel");
  });
  it("sends a verge by the difference, goto when the axes are apart, nothing when there", () => {
    expect(vergeCommand({ L: 0, R: 0 }, -2)).toEqual({ kind: "verge", steps: -2 });
    expect(vergeCommand({ L: -2, R: -2 }, 1)).toEqual({ kind: "verge", steps: 3 });
    expect(vergeCommand({ L: -1, R: 2 }, 0)).toEqual({ kind: "goto", positions: { L: 0, R: 0 } });
    expect(vergeCommand({ L: -2, R: -2 }, -2)).toBeNull();
  });
});

describe("readouts", () => {
  it("commanded convergence is -(L+R) x deg per step, positive converged", () => {
    expect(convergenceDeg(-2, -2, 5.625)).toBe(22.5);
    expect(convergenceDeg(0, 0, 5.625)).toBe(0);
    expect(Object.is(convergenceDeg(0, 0, 5.625), -0)).toBe(false);
    expect(convergenceDeg(1, 0, 5.625)).toBe(-5.625);
  });
  it("signs every number", () => {
    expect(signed(-2)).toBe("−2");
    expect(signed(3)).toBe("+3");
    expect(signed(0)).toBe("0");
    expect(signed(-0.01, 1)).toBe("0.0");
  });
  it("labels the controller's state with a colour", () => {
    expect(stateLabel(state())).toEqual({ text: "idle", tone: "connected" });
    expect(stateLabel(state({ state: "MOVING" })).tone).toBe("stale");
    expect(stateLabel(state({ state: "SHUTDOWN" })).tone).toBe("offline");
    expect(stateLabel(state({ connected: false })).text).toBe("controller not connected");
    expect(stateLabel(state({ state: "UNKNOWN" })).tone).toBe("");
  });
  it("polls fast while moving or just after a command, slowly otherwise", () => {
    expect(pollDelay(state(), 10_000)).toBe(1000);
    expect(pollDelay(state(), 500)).toBe(250);
    expect(pollDelay(state({ targets: { L: -2, R: -2 } }), 10_000)).toBe(250);
    expect(pollDelay(null, 10_000)).toBe(1000);
  });
  it("names the calibration in use", () => {
    expect(calibrationLine(calibration)).toBe("v1 (exact, water)");
    expect(calibrationLine({ ...calibration, how: "other_position", key: "v1@S=0" })).toBe("v1@S=0 (other position, water)");
    expect(calibrationLine({ ...calibration, how: "none", version_ids: [] })).toMatch(/^none/);
  });
});

describe("auto-verge", () => {
  it("says where, why and which calibration, plainly", () => {
    const answer = {
      distance_m: 1.5, medium: "water", verge_steps: -2, expected_error_percent: 1.0,
      best: { verge_steps: -2, expected_error_percent: 1.0, rows: [
        { verge_steps: -2, distance_m: 1.0, range_error_percent: 0.5, line: 3 },
        { verge_steps: -2, distance_m: 2.0, range_error_percent: 1.5, line: 4 }] },
      runner_up: { verge_steps: -4, expected_error_percent: -1.4, rows: [] },
      figures: "request",
      candidates: [{ verge_steps: 0, source: "stereo", version_id: 1 }, { verge_steps: -2, source: "stereo", version_id: 2 }, { verge_steps: -4, source: "stereo", version_id: 3 }],
      refused: [{ verge_steps: 2, reason: "no calibration at this position" }],
      calibration: { ...calibration, how: "other_position", key: "v1", warnings: ["calibration for S=0 used at S=-2"] },
      not_active: [2], notes: [], command: {} as AutoVergePublic["command"],
    } as AutoVergePublic;
    const s = autoVergeSummary(answer);
    expect(s.headline).toBe("verged to −2 steps for 1.5 m");
    expect(s.why[0]).toContain("+1.0 % at 1.5 m");
    expect(s.why[0]).toContain("3 positions");
    expect(s.why[0]).toContain("your table");
    expect(s.why[1]).toBe("runner-up: −4 steps, −1.4 %");
    expect(s.why[2]).toBe("from +0.5 % at 1 m (line 3) and +1.5 % at 2 m (line 4)");
    expect(s.why[3]).toBe("left out +2 steps: no calibration at this position");
    expect(s.calibration).toBe("the pipeline will use: v1 (other position, water)");
    expect(s.notes).toContain("calibration for S=0 used at S=-2");
    expect(s.notes.at(-1)).toContain("v2");
  });
  it("reads a distance in metres or says what is wrong", () => {
    expect(parseDistance("1.5")).toBe(1.5);
    expect(parseDistance("2,5")).toBe(2.5);
    expect(parseDistance("")).toMatch(/metres/);
    expect(parseDistance("abc")).toMatch(/metres/);
    expect(parseDistance("0")).toMatch(/more than 0/);
    expect(parseDistance("2000")).toMatch(/1000/);
  });
});

describe("measured table", () => {
  it("reads one row a line, comments and blanks skipped; empty is the store's figures", () => {
    expect(parseTable("0 1 2\n# S=-2\n-2, 2.0; 1.5\n\n")).toEqual([
      { verge_steps: 0, distance_m: 1, range_error_percent: 2 },
      { verge_steps: -2, distance_m: 2, range_error_percent: 1.5 },
    ]);
    expect(parseTable("  \n# nothing\n")).toBeNull();
  });
  it("names the bad line", () => {
    expect(parseTable("0 1 2\n0 2")).toMatch(/^table line 2: give three numbers/);
    expect(parseTable("0.5 1 2")).toMatch(/line 1: .*whole number/);
    expect(parseTable("0 0 2")).toMatch(/line 1: .*more than 0 m/);
  });
});

describe("soft limits", () => {
  it("reads the typed limits as the route takes them, or says why not", () => {
    expect(parseLimits("-4", "4")).toEqual({ min: -4, max: 4 });
    expect(parseLimits("−3", "+5")).toEqual({ min: -3, max: 5 });
    expect(parseLimits(" 0 ", "0")).toEqual({ min: 0, max: 0 });
    expect(parseLimits("-64", "64")).toEqual({ min: -64, max: 64 });
    expect(parseLimits("", "4")).toBe("give whole steps, e.g. −4 and +4");
    expect(parseLimits("-2.5", "4")).toBe("give whole steps, e.g. −4 and +4");
    expect(parseLimits("2", "4")).toBe("the lower limit must be 0 or below (− converges)");
    expect(parseLimits("-4", "-1")).toBe("the upper limit must be 0 or above");
    expect(parseLimits("-65", "4")).toBe("soft limits lie within ±64 steps");
    expect(limitsText([-8, 8])).toBe("−8 … +8 steps");
  });

  it("lets the slider range follow the limits of both axes", () => {
    expect(sliderRange({ L: [-4, 4], R: [-3, 5] })).toEqual([-3, 4]);
    expect(sliderRange({ L: [0, 0], R: [-8, 8] })).toEqual([0, 0]);
  });
});

describe("a latched SHUTDOWN", () => {
  it("is the health's line, apart from the port", () => {
    const controller = "firmware simulator on /dev/pts/0: SHUTDOWN latched by cpu_critical at 04:31 UTC: restart the service";
    expect(latchedShutdown({ state: "SHUTDOWN", controller })).toEqual({
      line: "SHUTDOWN latched by cpu_critical at 04:31 UTC: restart the service",
      port: "firmware simulator on /dev/pts/0",
    });
    expect(latchedShutdown({ state: "SHUTDOWN", controller: "/dev/ttyUSB0" })?.line).toMatch(/^SHUTDOWN latched: only a controller reset/);
    expect(latchedShutdown({ state: "IDLE", controller })).toBeNull();
  });
});
