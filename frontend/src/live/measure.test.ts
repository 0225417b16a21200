import { describe, expect, it } from "vitest";
import type { MeasurementPublic } from "../api/types";
import { metreDigits, rangeLine, rangeParts, rangeShort, ReadingLog, refusalLine, supportLine } from "./measure";

function measurement(over: Partial<MeasurementPublic> = {}): MeasurementPublic {
  return {
    frame: "rectified", pixel: [160.2, 119.8], rectified_pixel: [161, 120], disparity_px: 41.23,
    z_m: 2.3804, range_m: 2.4112, point_m: [0.3, 0.2, 2.3804], valid_count: 25, valid_fraction: 1,
    low_support: false, window: 5, disparity_sigma_px: 0.5, z_sigma_m: 0.029, range_sigma_m: 0.0294,
    min_disparity: 16, num_disparities: 64, seq: 7, t_left: 1, verge_steps: [0, 0],
    range_limits_m: [0.5, 10],
    calibration: { how: "exact", version_ids: [1], verge_steps: 0, key: "v1", medium: "water", warnings: [] },
    ...over,
  } as MeasurementPublic;
}

describe("rangeLine", () => {
  it("says range, sigma, depth and disparity with units", () => {
    expect(rangeLine(measurement())).toBe("2.41 m ± 0.03 m (Z 2.38 m, d 41.2 px)");
  });

  it("gives millimetres when the sigma is that small, never a zero sigma", () => {
    expect(rangeLine(measurement({ range_sigma_m: 0.004 }))).toBe("2.411 m ± 0.004 m (Z 2.380 m, d 41.2 px)");
    expect(rangeLine(measurement({ range_sigma_m: 0.0002 }))).toBe("2.411 m ± < 0.001 m (Z 2.380 m, d 41.2 px)");
    expect(rangeLine(measurement({ range_sigma_m: 0.4 }))).toBe("2.41 m ± 0.40 m (Z 2.38 m, d 41.2 px)");
  });

  it("splits into the range and its figures, and a short one for the marker", () => {
    expect(rangeParts(measurement())).toEqual(["2.41 m ± 0.03 m", "(Z 2.38 m, d 41.2 px)"]);
    expect(rangeShort(measurement({ range_sigma_m: 0.004 }))).toBe("2.411 m");
  });

  it("chooses 2 or 3 decimals from the sigma", () => {
    expect([0.2, 0.03, 0.01, 0.009, 0.0001, 0, Number.NaN].map(metreDigits)).toEqual([2, 2, 2, 3, 3, 2, 2]);
  });
});

describe("supportLine", () => {
  it("counts the window's matched pixels", () => {
    expect(supportLine(measurement())).toEqual({ text: "25 of 25 pixels around the point matched", doubt: false });
  });

  it("says low support in words", () => {
    const line = supportLine(measurement({ valid_count: 9, valid_fraction: 0.36, low_support: true }));
    expect(line.doubt).toBe(true);
    expect(line.text).toMatch(/^Low support: only 9 of 25 pixels .* doubt this range$/);
  });
});

describe("refusalLine", () => {
  it("puts the usual 422s plainly and passes the others through", () => {
    expect(refusalLine(422, "no valid disparity in the 5x5 window around pixel (2, 120) ...")).toMatch(/^No range here: nothing matched/);
    expect(refusalLine(422, "pixel (400, 10) is outside the 323x241 rectified image")).toBe("No range here: the point is outside the image");
    expect(refusalLine(422, "rectified pixel (0, 0) is in the black border: no raw left pixel maps there")).toMatch(/black border/);
    expect(refusalLine(409, "the rig moved (steps (0, 0) -> (-1, -1)) ...")).toBe("the rig moved (steps (0, 0) -> (-1, -1)) ...");
  });
});

describe("ReadingLog", () => {
  it("keeps the newest few, numbered, and settles them by number", () => {
    const log = new ReadingLog(3);
    for (let i = 0; i < 5; i++) log.add("left", { x: i, y: i }, "rectified", 1000 + i);
    expect(log.list().map((r) => r.n)).toEqual([5, 4, 3]);
    expect(log.list()[0]?.state).toBe("pending");
    expect(log.settle(4, { result: measurement() })?.state).toBe("done");
    expect(log.settle(3, { error: "No range here" })?.error).toBe("No range here");
    expect(log.settle(1, { error: "gone" })).toBeNull(); // dropped from the log meanwhile
    log.clear();
    expect(log.list()).toEqual([]);
  });
});
