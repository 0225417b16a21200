import { describe, expect, it } from "vitest";
import { againBody, againLabel, againState, barWidth, coverageHints, coverageRows, initialMarks, metricWarnings, pairsText, parseBoard, percent, rangeAt, readResults, rowsLine, sameViews, simulatedBoardHint, timeLeft, warningsText, wildK3 } from "./logic";

describe("calibrate logic", () => {
  it("parses boards", () => {
    expect(parseBoard("9x6")).toEqual({ cols: 9, rows: 6 });
    expect(parseBoard(" 7 X 5 ")).toEqual({ cols: 7, rows: 5 });
    expect(parseBoard("9")).toBeNull();
    expect(parseBoard("2x6")).toBeNull();
    expect(parseBoard("9x6x2")).toBeNull();
  });
  it("says the missing poses in words, from the bars' own rows", () => {
    const cov = (x: number, y: number, size: number, skew: number) => ({ x, y, size, skew, low: ["x", "y", "size", "skew"] });
    expect(coverageHints(coverageRows(null, null), 0, 6, false)[0]?.text).toMatch(/first pair/);
    // the trial: skew at 100 % / 98 % was listed as missing (the server's low is "below 1")
    const rows = coverageRows(cov(0.5, 1, 0.3, 1), cov(0.9, 0.85, 0.95, 0.98));
    expect(rows.map((r) => [r.left, r.right, r.low])).toEqual([[50, 90, true], [100, 85, false], [30, 95, true], [100, 98, false]]);
    const hints = coverageHints(rows, 4, 6);
    expect(hints.map((h) => h.text)).toEqual([
      "move the board across the image: to the left and the right edges (X: left 50 %, right 90 %)",
      "bring the board nearer and take it farther away (size: left 30 %, right 95 %)",
    ]);
    // every hint is for a bar below 80 %, every bar below 80 % has a hint
    expect(coverageHints(coverageRows(cov(0.57, 0.79, 0.8, 1), cov(1, 1, 1, 1)), 8, 6).map((h) => h.text)).toEqual([
      expect.stringMatching(/^move the board across/),
      expect.stringMatching(/^move the board up and down/),
    ]);
    expect(coverageHints(coverageRows(cov(1, 1, 0.9, 1), cov(1, 1, 1, 1)), 3, 6)).toEqual([{ text: "coverage is good: finish when you have 6 pairs (3 now)", tone: "ok" }]);
    expect(coverageHints(coverageRows(cov(1, 1, 1, 1), cov(1, 1, 1, 1)), 7, 6)).toEqual([{ text: "coverage is complete: finish now (7 pairs kept)", tone: "ok" }]);
    expect(pairsText(1)).toBe("1 pair");
    expect(pairsText(2)).toBe("2 pairs");
  });
  it("reads the warnings and names them", () => {
    expect(metricWarnings({ rms_px: 0.2 })).toEqual([]);
    expect(metricWarnings(null)).toEqual([]);
    expect(metricWarnings({ warnings: ["baseline 0.05 m is 6x off the rig's 0.29 m", ""] })).toEqual(["baseline 0.05 m is 6x off the rig's 0.29 m"]);
    expect(warningsText(1, [])).toBe("");
    expect(warningsText(1, ["a", "b"])).toBe("v1 has 2 warnings: a; b");
    expect(warningsText(3, ["a"])).toBe("v3 has 1 warning: a");
    const r = readResults({ rms_px: 0.246, epipolar_rms_px: 3.5, warnings: ["x"] });
    expect(r.epipolar_rms_px).toBe(3.5);
    expect(r.warnings).toEqual(["x"]);
    expect(readResults({ rms_px: 0.2 }).warnings).toEqual([]);
  });
  it("tells how to start the simulated chessboard when the simulated cameras show another scene", () => {
    expect(simulatedBoardHint("sim://?target=scene&medium=water&scale=0.5&fps=5")).toMatch(/VERGECAL_CAMERAS='sim:\/\/\?target=chessboard&medium=water&scale=0.5&fps=5&view_every=3' make run/);
    expect(simulatedBoardHint("sim://?medium=water: opening")).toMatch(/no chessboard/);
    expect(simulatedBoardHint("sim://?target=chessboard&medium=water")).toBe("");
    expect(simulatedBoardHint("sim://?target=chessboard: no frame for 7 s")).toBe("");
    expect(simulatedBoardHint("v4l2://0,1")).toBe("");
    expect(simulatedBoardHint(undefined)).toBe("");
  });
  it("sees when calibrating again would leave out the same views", () => {
    expect(sameViews(new Set(["0002"]), ["0002"])).toBe(true);
    expect(sameViews(new Set(["0002", "0003"]), ["0002"])).toBe(false);
    expect(sameViews(new Set<string>(), [])).toBe(true);
  });
  it("percent and time left", () => {
    expect(percent(0.684)).toBe(68);
    expect(percent(1.7)).toBe(100);
    expect(percent(null)).toBe(0);
    expect(timeLeft(null)).toMatch(/not known/);
    expect(timeLeft(4.4)).toBe("4 s left");
    expect(timeLeft(125)).toBe("2 min 5 s left");
  });
  it("reads a stereo version's metrics", () => {
    const r = readResults({
      rms_px: 0.36,
      per_view_rms_px: { "0000": 0.3, "0001": 0.6 },
      views_rejected: ["0001", "0005"],
      uncertainty: { range_error: [{ distance_m: 1, sigma_m: 0.002, percent: 0.2 }, { distance_m: 2, sigma_m: 0.008, percent: 0.4 }, { distance_m: 5, sigma_m: 0.05, percent: 1 }] },
    });
    expect(r.rms_px).toBe(0.36);
    expect(r.views).toEqual([
      { name: "0000", rms_px: 0.3, rejected: false },
      { name: "0001", rms_px: 0.6, rejected: true },
    ]);
    expect(r.rejectedOnly).toEqual(["0005"]);
    expect(rangeAt(r.range).map((x) => x.distance_m)).toEqual([1, 2]);
    expect(barWidth(0.3, r.views)).toBe(50);
  });
  it("takes the rejected views' errors from the document's rejections", () => {
    const r = readResults(
      { rms_px: 0.3, per_view_rms_px: { "0000": 0.3, "0002": 0.2 }, views_rejected: ["0001"] },
      { rejections: [{ name: "0001", rms_px: 2.5, threshold_px: 1.0 }] },
    );
    expect(r.views.map((v) => [v.name, v.rejected])).toEqual([["0000", false], ["0001", true], ["0002", false]]);
    expect(r.views[1]?.rms_px).toBe(2.5);
    expect(r.rejectedOnly).toEqual([]);
  });
  it("reads empty metrics", () => {
    expect(readResults(null)).toEqual({ rms_px: null, epipolar_rms_px: null, warnings: [], views: [], rejectedOnly: [], excluded: [], range: [] });
    expect(readResults({ per_view_rms_px: { a: "x" } }).views).toEqual([]);
  });
  it("marks the rejected and hand-excluded views, and builds the job that leaves them out", () => {
    const r = readResults(
      { rms_px: 0.3, per_view_rms_px: { "0000": 0.3, "0002": 0.2 }, views_rejected: ["0001", "0009"], views_excluded: ["0004"] },
      { rejections: [{ name: "0001", rms_px: 2.5, threshold_px: 1.0 }] },
    );
    expect(r.excluded).toEqual(["0004"]);
    const marks = initialMarks(r);
    expect([...marks].sort()).toEqual(["0001", "0004", "0009"]);
    expect(againLabel(1)).toBe("Calibrate again without 1 view");
    expect(againLabel(3)).toBe("Calibrate again without 3 views");
    expect(againLabel(2, "held")).toBe("Calibrate again without 2 views, k3 held at 0");
    expect(againLabel(0, "held")).toBe("Calibrate again with k3 held at 0");
    expect(againLabel(1, "freed")).toBe("Calibrate again without 1 view, k3 fitted");
    expect(againLabel(0, "free")).toBe("Calibrate again without 0 views");
    expect(wildK3({ wild_distortion: ["k2", "k3"] })).toBe(true);
    expect(wildK3({ wild_distortion: ["k1"] })).toBe(false);
    expect(wildK3({ warnings: [] })).toBe(false); // a version from before wild_distortion
    expect(wildK3(null)).toBe(false);
    marks.add("0000");
    const inputs = { dataset: 7, cols: 9, rows: 6, square_m: 0.034, medium: "air", verge_steps: 0, rig: "tank", subpix_window: 5 };
    expect(againBody(inputs, { id: 12, dataset: 15, rig: "tank" }, marks)).toEqual({
      kind: "stereo",
      dataset: 15,
      board: "9x6",
      square_m: 0.034,
      medium: "air",
      verge_steps: 0,
      rig: "tank",
      exclude_views: ["0000", "0001", "0004", "0009"],
      parent: 12,
      fix_k3: false,
    });
    expect(againBody(inputs, { id: 12, dataset: 15 }, [], true)?.fix_k3).toBe(true);
    expect(againBody({ ...inputs, verge_steps: null }, { id: 12 }, [])?.dataset).toBe(7);
    expect(againBody({ intrinsics: 3 }, { id: 12 }, [])).toBeNull();
  });
  it("enables Calibrate again only when the solve would change", () => {
    const base = { marked: [] as string[], excluded: [] as string[], total: 6, held: false, heldBefore: false, versionId: 8 };
    const state = (o: Partial<typeof base>) => againState({ ...base, ...o });
    expect(state({})).toEqual({ label: "Calibrate again without 0 views", disabled: true, title: "click the views to leave out, or change k3" });
    expect(state({ marked: ["0001"] })).toEqual({ label: "Calibrate again without 1 view", disabled: false, title: "" });
    // only the box changed: enabled, either way
    expect(state({ held: true })).toEqual({ label: "Calibrate again with k3 held at 0", disabled: false, title: "" });
    expect(state({ heldBefore: true })).toEqual({ label: "Calibrate again with k3 fitted", disabled: false, title: "" });
    // k3 held before and still: the views decide
    expect(state({ held: true, heldBefore: true }).disabled).toBe(true);
    expect(state({ held: true, heldBefore: true, marked: ["0002"] }).label).toBe("Calibrate again without 1 view, k3 held at 0");
    // exactly the views this version left out: the same version, unless k3 changes
    const same = state({ marked: ["0003", "0001"], excluded: ["0001", "0003"] });
    expect(same.disabled).toBe(true);
    expect(same.title).toBe("version 8 already left out these views: mark another view or change k3 to change the solve");
    expect(state({ marked: ["0003", "0001"], excluded: ["0001", "0003"], held: true }).disabled).toBe(false);
    // too few views left: disabled whatever k3 does
    const few = state({ marked: ["a", "b", "c", "d"], held: true });
    expect(few).toEqual({ label: "Calibrate again without 4 views, k3 held at 0", disabled: true, title: "a calibration needs 3 views; 2 would be left" });
  });
  it("says how well the rectified rows agree", () => {
    const headers = (values: Record<string, string>) => ({ get: (name: string) => values[name] ?? null });
    expect(rowsLine(headers({ "X-Rows-Rms-Px": "0.2134", "X-Rows-Max-Px": "0.61", "X-Rows-Corners": "54" }))).toEqual({
      text: "rows agree to 0.21 px (RMS over 54 corners, largest 0.61 px)",
      tone: "ok",
    });
    expect(rowsLine(headers({ "X-Rows-Rms-Px": "0.8" })).tone).toBe("warn");
    expect(rowsLine(headers({ "X-Rows-Rms-Px": "2.5" })).tone).toBe("bad");
    expect(rowsLine(headers({})).text).toMatch(/not seen whole/);
  });
});
