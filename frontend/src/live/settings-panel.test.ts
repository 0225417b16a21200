import { describe, expect, it } from "vitest";
import type { LiveSettings } from "../api/types";
import { fieldNumber, settingsSummary } from "./settings-panel";

describe("settingsSummary", () => {
  it("names the cloud: its voxel in cm, or off", () => {
    const base = { matcher: { algorithm: "sgbm", block_size: 5, range_m: [0.5, 10] }, enhance: {} };
    const on = { ...base, cloud: { enabled: true, voxel_m: 0.02 } } as unknown as LiveSettings;
    const off = { ...base, cloud: { enabled: false, voxel_m: 0.02 } } as unknown as LiveSettings;
    expect(settingsSummary(on)).toBe("SGBM block 5, range 0.5–10 m; enhancement: off; cloud: voxel 2.0 cm");
    expect(settingsSummary(off)).toMatch(/; cloud: off$/);
  });
});

describe("fieldNumber", () => {
  it("reads numbers, and an empty field as NaN (null in JSON), never 0", () => {
    expect(fieldNumber("15")).toBe(15);
    expect(fieldNumber(" 0.01 ")).toBe(0.01);
    expect(fieldNumber("")).toBeNaN();
    expect(JSON.stringify({ voxel_m: fieldNumber("  ") })).toBe('{"voxel_m":null}');
  });
});
