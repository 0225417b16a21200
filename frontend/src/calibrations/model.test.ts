import { describe, expect, it } from "vitest";
import {
  confirmWithWarnings,
  importFieldError,
  historyLines,
  rowMetricText,
  versionHash,
  versionOfHash,
  changedFirst,
  changesFor,
  confirmText,
  deltaText,
  filterQuery,
  keyMetric,
  lineageTree,
  metricText,
  NO_FILTERS,
  parameterSummary,
  parseDiff,
  parseVersion,
  parseVersions,
  rangeText,
  rollbackTarget,
  stateClass,
  timeLabel,
  valueText,
  vergeLabel,
  type Version,
} from "./model";
import { attachmentName } from "./transfer";

const base = {
  rig: "tank", kind: "stereo", medium: "water", method: "chessboard", state: "draft", parent: null,
  created_at: "2026-12-15T01:58:28+00:00", created_by: "lab", verge_steps: 0, dataset: 1, notes: "",
};
const v = (id: number, more: Partial<Version> = {}): Version => ({ ...base, id, ...more });

describe("versions from the API's JSON", () => {
  it("reads a version object and drops what is not one", () => {
    expect(parseVersion({ ...base, id: 7, code_version: "x" })).toEqual(v(7));
    expect(parseVersion({ rig: "tank" })).toBeNull();
    expect(parseVersions([{ ...base, id: 1 }, "junk", null, { ...base, id: 2, verge_steps: null }]).map((x) => x.id)).toEqual([1, 2]);
    expect(parseVersions({ not: "a list" })).toEqual([]);
  });

  it("builds the list query from the filters, leaving the empty ones out", () => {
    expect(filterQuery(NO_FILTERS)).toEqual({ limit: 200 });
    expect(filterQuery({ ...NO_FILTERS, rig: " tank ", state: "active", since: "2026-12-01" }, 50)).toEqual({
      limit: 50, rig: "tank", state: "active", since: "2026-12-01",
    });
  });

  it("labels states, verge positions and times", () => {
    expect(stateClass("active")).toBe("state-active");
    expect(stateClass("weird")).toBe("state-unknown");
    expect(vergeLabel(-2)).toBe("-2 steps");
    expect(vergeLabel(1)).toBe("1 step");
    expect(vergeLabel(null)).toBe("none recorded");
    expect(timeLabel("2026-12-15T01:58:28+00:00")).toBe("2026-12-15 01:58 UTC");
    expect(timeLabel("not a time")).toBe("not a time");
  });
});

describe("metrics", () => {
  it("shows rms_px first, with its unit", () => {
    expect(keyMetric({ epipolar_rms_px: 0.1, rms_px: 0.2 })).toEqual(["rms_px", 0.2]);
    expect(keyMetric({ left: { rms_px: 0.3 } })).toEqual(["left.rms_px", 0.3]);
    expect(keyMetric({ fit_error_m: 0.01 })).toEqual(["fit_error_m", 0.01]);
    expect(keyMetric({})).toBeNull();
    expect(metricText("rms_px", 0.2)).toBe("0.200 px");
    expect(metricText("range_error_m", 0.012)).toBe("0.012 m");
    expect(metricText("yaw_deg", 1.5)).toBe("1.50°");
    expect(metricText("views", 20)).toBe("20.00");
  });
});

describe("state changes", () => {
  it("offers what the store accepts", () => {
    expect(changesFor("draft")).toEqual(["approve", "activate", "retire", "delete"]);
    expect(changesFor("active")).toEqual(["retire", "rollback"]);
    expect(changesFor("retired")).toEqual(["activate"]);
  });

  it("names what changes in the confirm step", () => {
    expect(confirmText("activate", v(7, { state: "approved" }), 5)).toBe(
      "activate v7 as the water stereo calibration of rig tank: replaces v5, which retires",
    );
    expect(confirmText("activate", v(7), null)).toBe(
      "activate v7 (approving the draft) as the water stereo calibration of rig tank: none is active now",
    );
    expect(confirmText("retire", v(7, { state: "active" }), 7)).toContain("left with none active");
    expect(confirmText("rollback", v(7, { state: "active" }), 7, 5)).toBe(
      "roll back the water stereo calibration of rig tank: v7 retires, v5 returns",
    );
    expect(confirmText("approve", v(7), null)).toContain("does not become active");
    expect(confirmText("delete", v(7), null)).toBe(
      "delete draft v7 of the water stereo calibration of rig tank and its dataset (refused when a version derives from it)",
    );
  });

  it("finds the version a roll back returns to", () => {
    expect(rollbackTarget([{ action: "activate", version: 5, previous: null }, { action: "activate", version: 7, previous: 5 }])).toBe(5);
    expect(rollbackTarget([{ action: "activate", version: 5, previous: 3 }, { action: "retire", version: 5, previous: null }])).toBe(3);
    expect(rollbackTarget([])).toBeNull();
  });
});

describe("lineage", () => {
  it("draws the tree from the oldest ancestor, children by parent", () => {
    const tree = lineageTree([v(3, { parent: 1 }), v(1)], [v(4, { parent: 3 }), v(5, { parent: 3 }), v(6, { parent: 4 })]);
    expect(tree?.version.id).toBe(1);
    expect(tree?.children.map((c) => c.version.id)).toEqual([3]);
    expect(tree?.children[0]?.children.map((c) => c.version.id)).toEqual([4, 5]);
    expect(tree?.children[0]?.children[0]?.children.map((c) => c.version.id)).toEqual([6]);
    expect(lineageTree([], [])).toBeNull();
  });
});

describe("diff", () => {
  const diff = parseDiff({
    a: 1, b: 2, warnings: ["A is in air, B in water"],
    parameters: [
      { name: "left.fx", a: 1625, b: 1625, delta: 0, unit: "px" },
      { name: "baseline_mm", a: 290, b: 292.9, delta: 2.9, unit: "mm" },
      { name: "R.yaw_deg", a: 0, b: null, delta: null, unit: "deg" },
    ],
    metrics: [],
    range_changes: [{ distance_m: 1, z_b_m: 1.01, change_m: 0.01, percent: 1.0 }],
  });

  it("reads the answer and puts the changed rows first", () => {
    expect(diff.warnings).toEqual(["A is in air, B in water"]);
    expect(changedFirst(diff.parameters).map((r) => r.name)).toEqual(["baseline_mm", "R.yaw_deg", "left.fx"]);
  });

  it("gives every value its unit and every change its sign", () => {
    expect(valueText(1625, "px")).toBe("1625.00 px");
    expect(valueText(-0.12, "")).toBe("-0.1200");
    expect(valueText(0.5, "deg")).toBe("0.5000°");
    expect(valueText(null, "px")).toBe("–");
    expect(deltaText(2.9, "mm")).toBe("+2.900 mm");
    expect(deltaText(-2.9, "mm")).toBe("-2.900 mm");
    expect(deltaText(0, "mm")).toBe("0");
    expect(rangeText(diff.range_changes[0]!)).toBe("1.010 m (+10 mm, +1.00 %)");
    expect(rangeText({ distance_m: 2, z_b_m: 1.98, change_m: -0.02, percent: -1 })).toBe("1.980 m (-20 mm, -1.00 %)");
  });
});

describe("parameters and downloads", () => {
  it("summarises a stereo document", () => {
    const summary = Object.fromEntries(
      parameterSummary({ image_size: [1292, 964], baseline_m: 0.29, left: { K: [[1625, 0, 646], [0, 1626, 482], [0, 0, 1]], dist: [-0.12, 0.05, 0, 0, 0] } }),
    );
    expect(summary["image size"]).toBe("1292 × 964 px");
    expect(summary.baseline).toBe("290.0 mm");
    expect(summary["left focal"]).toBe("1625.0 / 1626.0 px");
  });

  it("reads the download's name from Content-Disposition", () => {
    expect(attachmentName('attachment; filename="version-7-opencv.yaml"', "x")).toBe("version-7-opencv.yaml");
    expect(attachmentName(null, "version-7-ros")).toBe("version-7-ros");
  });
});

describe("deep links, history and the list's metrics", () => {
  it("reads a version from the address and writes it back", () => {
    expect(versionOfHash("#/calibrations/7")).toBe(7);
    expect(versionOfHash("#calibrations/12/")).toBe(12);
    expect(versionOfHash("#/calibrations")).toBeNull();
    expect(versionOfHash("#/calibrations/0")).toBeNull();
    expect(versionOfHash("#/calibrations/x7")).toBeNull();
    expect(versionOfHash("#/rig/7")).toBeNull();
    expect(versionHash(7)).toBe("#/calibrations/7");
    expect(versionHash(null)).toBe("#/calibrations");
  });

  it("says who activated what, when and from which, newest first", () => {
    const lines = historyLines([
      { version: 2, action: "activate", by: "lab", at: "2026-12-15T01:00:00+00:00", previous: null },
      { version: 3, action: "activate", by: "olga", at: "2026-12-15T02:00:00+00:00", previous: 2 },
      { version: 2, action: "rollback", by: "lab", at: "2026-12-15T03:00:00+00:00", previous: 3 },
      { version: 2, action: "retire", by: "admin", at: "2026-12-15T04:00:00+00:00", previous: 2 },
    ]);
    expect(lines.map((l) => l.text)).toEqual([
      "v2 retired by admin: none active after it",
      "rolled back to v2 by lab (v3 retired)",
      "v3 activated by olga (v2 retired)",
      "v2 activated by lab (none was active)",
    ]);
    expect(lines[0]?.at).toBe("2026-12-15T04:00:00+00:00");
    expect(historyLines([])).toEqual([]);
  });

  it("shows the RMS of a row from the list's summary", () => {
    expect(rowMetricText({ epipolar_rms_px: 0.1, rms_px: 0.2 })).toBe("0.200 px");
    expect(rowMetricText({ rmse_percent: 1.5 })).toBe("1.50% (rmse_percent)");
    expect(rowMetricText({})).toBe("–");
    expect(rowMetricText(undefined)).toBe("–");
  });
  it("names a version's warnings in the approve and activate confirms", () => {
    const text = "activate v1 as the water stereo calibration of rig default: none is active now";
    expect(confirmWithWarnings("activate", text, 1, ["baseline 0.05 m, the rig says 0.29 m", "epipolar RMS 3.1 px"])).toBe(
      `${text} · v1 has 2 warnings: baseline 0.05 m, the rig says 0.29 m; epipolar RMS 3.1 px. Activate anyway?`,
    );
    expect(confirmWithWarnings("approve", "approve v1", 1, ["a"])).toBe("approve v1 · v1 has 1 warning: a. Approve anyway?");
    expect(confirmWithWarnings("activate", text, 1, [])).toBe(text);
    expect(confirmWithWarnings("retire", "retire v1", 1, ["a"])).toBe("retire v1");
  });
  it("checks the import form's numbers itself", () => {
    expect(importFieldError({ verge_steps: "", parent: "" })).toBe("");
    expect(importFieldError({ verge_steps: "-3", parent: "2" })).toBe("");
    expect(importFieldError({ verge_steps: "2.5", parent: "" })).toMatch(/^verge position: a whole number of steps .* not 2\.5$/);
    expect(importFieldError({ verge_steps: "20000", parent: "" })).toMatch(/^verge position/);
    expect(importFieldError({ verge_steps: "", parent: "0" })).toMatch(/^parent version: .* not 0$/);
  });
});
