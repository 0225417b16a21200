import { describe, expect, it } from "vitest";
import { settingsSummary } from "../live/settings-panel";
import { tickLabel, TURBO_STOPS } from "../live/scale";
import type { LiveSettings } from "../api/types";
import { VIEWS, viewOf } from "./index";

describe("views", () => {
  it("has the six views of the issue and Users, in order, each with its own address", () => {
    expect(VIEWS.map((v) => v.title)).toEqual(["Live", "Rig", "Calibrate", "Calibrations", "Telemetry", "Dives", "Users"]);
    expect(VIEWS.filter((v) => v.action).map((v) => [v.id, v.action])).toEqual([["users", "users"]]);
    expect(new Set(VIEWS.map((v) => v.id)).size).toBe(VIEWS.length);
  });

  it("finds a view by its hash, Live otherwise", () => {
    expect(viewOf("#/dives").id).toBe("dives");
    expect(viewOf("#/rig/extra?x=1").id).toBe("rig");
    expect(viewOf("").id).toBe("live");
    expect(viewOf("#/nothing").id).toBe("live");
  });
});

describe("live helpers", () => {
  it("labels scale ticks in metres, or pixels without a depth", () => {
    expect(tickLabel({ disparity_px: 15, z_m: 10.56 })).toBe("11 m");
    expect(tickLabel({ disparity_px: 90, z_m: 1.73 })).toBe("1.7 m");
    expect(tickLabel({ disparity_px: 0, z_m: null })).toBe("0 px");
    expect(TURBO_STOPS).toHaveLength(11);
  });

  it("summarises the settings in one line", () => {
    const settings = {
      matcher: { algorithm: "bm", block_size: 15, range_m: [0.5, 10] },
      enhance: { contrast_mask: false, clahe: true, attenuation_per_m: 0.2 },
    } as unknown as LiveSettings;
    expect(settingsSummary(settings)).toBe(
      "BM block 15, range 0.5–10 m; enhancement: CLAHE, attenuation 0.2 /m; cloud: voxel 1.0 cm",
    );
  });
});
