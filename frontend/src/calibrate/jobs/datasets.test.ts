import { describe, expect, it } from "vitest";
import type { DatasetPublic } from "../../api/types";
import { datasetLabel, pairsLine } from "./datasets";

const row = (over: Partial<DatasetPublic> = {}): DatasetPublic => ({
  id: 12,
  created_at: "2026-12-15T03:10:42.123456Z",
  notes: "capture session 3 by operator: 13 pairs at S=-2",
  pair_count: 13,
  file_count: 26,
  jobs: [7],
  versions: [3, 4],
  ...over,
});

describe("datasetLabel", () => {
  it("says the id, pairs, origin, time and the versions made from it", () => {
    expect(datasetLabel(row())).toBe("dataset 12 · 13 pairs · capture session 3 by operator: 13 pairs at S=-2 · 2026-12-15 03:10 · made v3, v4");
  });
  it("leaves out empty notes and no versions; one pair is singular", () => {
    expect(datasetLabel(row({ notes: " ", versions: [], pair_count: 1 }))).toBe("dataset 12 · 1 pair · 2026-12-15 03:10");
  });
});

describe("pairsLine", () => {
  it("names the first three pairs", () => {
    expect(pairsLine(["01", "02", "03", "04"])).toBe("4 pairs (01, 02, 03, …)");
    expect(pairsLine(["a", "b"])).toBe("2 pairs (a, b)");
    expect(pairsLine([])).toBe("0 pairs");
  });
});
