import { describe, expect, it } from "vitest";
import { colourAt, curveFit, curvePrefill, decimal, refinementText, extent, marisHeatMap, parseDistances, polynomial, signed, ticks, vergedPositions, vergedSeries } from "./shape";

const DEG = Math.PI / 180;

/** A verged model as the job saves it: yaw exactly quadratic, Tx off the fit by +1 mm at S = 0. */
function model(): Record<string, unknown> {
  const yaw = [-0.01, 0.1 * DEG, 0.002 * DEG];
  const tx = [-0.1, 0.0005, 0];
  const calibrated = [-2, -1, 0, 1].map((s) => ({
    verge_steps: s,
    yaw: polynomial(yaw, s),
    pitch: 0,
    roll: 0,
    Tx: polynomial(tx, s) + (s === 0 ? 0.001 : 0),
    Ty: 0,
    Tz: 0.002,
  }));
  return {
    kind: "verged_model",
    coefficients: { yaw, pitch: [0, 0, 0], roll: [0, 0, 0], Tx: tx, Ty: [0, 0, 0], Tz: [0.002, 0, 0] },
    calibrated,
  };
}

describe("verged series", () => {
  it("measured points, fitted quadratic and residuals per parameter, in degrees and mm", () => {
    const series = vergedSeries(model(), 5);
    expect(series.map((s) => s.key)).toEqual(["yaw", "baseline", "pitch", "roll", "Tx", "Ty", "Tz"]);
    const yaw = series[0]!;
    expect(yaw.unit).toBe("°");
    expect(yaw.points.map((p) => p.steps)).toEqual([-2, -1, 0, 1]);
    expect(yaw.points[2]!.measured).toBeCloseTo(-0.01 / DEG, 9);
    expect(yaw.rms).toBeCloseTo(0, 9);
    expect(yaw.curve.map((p) => p.x)).toEqual([-2, -1.25, -0.5, 0.25, 1]);
    const tx = series.find((s) => s.key === "Tx")!;
    expect(tx.unit).toBe("mm");
    expect(tx.points[2]!.residual).toBeCloseTo(1, 9); // calibrated - fitted, mm
    expect(tx.rms).toBeCloseTo(0.5, 9); // sqrt(1/4)
    const baseline = series[1]!;
    expect(baseline.points[3]!.fitted).toBeCloseTo(1000 * Math.hypot(-0.0995, 0.002), 9);
  });

  it("nothing for another document", () => {
    expect(vergedSeries({ kind: "stereo" })).toEqual([]);
    expect(vergedSeries(null)).toEqual([]);
  });
});

describe("MARIS heat map", () => {
  const parameters = {
    underwater: {
      method: "maris",
      dk1: 0.0071,
      dk2: 0.0043,
      j_best_m: 0.0101,
      j_zero_m: 0.05,
      refinement: "paraboloid",
      search: "fast",
      boundary: [],
      grid: { dk1: [0, 0.006, 0.012], dk2: [0, 0.006], j_m: [[0.05, null], [0.02, 0.0102], [null, 0.03]] },
    },
  };

  it("cells in mm, unevaluated ones null, the grid's minimum and the job's refined one", () => {
    const map = marisHeatMap(parameters)!;
    expect(map.cells).toHaveLength(6);
    expect(map.evaluated).toBe(4);
    expect(map.cells.find((c) => c.i === 0 && c.j === 1)!.j_mm).toBeNull();
    expect(map.min_mm).toBeCloseTo(10.2, 9);
    expect(map.max_mm).toBe(50);
    expect(map.cell).toMatchObject({ i: 1, j: 1, dk1: 0.006, dk2: 0.006 });
    expect(map.best).toMatchObject({ dk1: 0.0071, dk2: 0.0043, refinement: "paraboloid" });
    expect(map.best.j_mm).toBeCloseTo(10.1, 9);
    expect(map.zero_mm).toBe(50);
    expect(map.step).toBeCloseTo(0.006);
  });

  it("the refinement in words", () => {
    expect(refinementText("paraboloid")).toContain("paraboloid fit");
    expect(refinementText("worse_than_cell")).toContain("best cell kept");
  });

  it("null for a version of another method", () => {
    expect(marisHeatMap({ underwater: { method: "scale" } })).toBeNull();
    expect(marisHeatMap({})).toBeNull();
  });

  it("colours along the stops", () => {
    expect(colourAt(0, ["#000000", "#ffffff"])).toBe("#000000");
    expect(colourAt(1, ["#000000", "#ffffff"])).toBe("#ffffff");
    expect(colourAt(0.5, ["#000000", "#ff0000", "#ffffff"])).toBe("#ff0000");
    expect(colourAt(Number.NaN, ["#102030", "#ffffff"])).toBe("#102030");
  });
});

describe("distance curve", () => {
  it("points, the power law over their disparities, residuals in mm and %", () => {
    const fit = curveFit({
      a: 416,
      b: -1,
      rmse_m: 0.0071,
      rmse_percent: 0.71,
      max_error_percent: 1.2,
      points: [
        { label: "row 1 (left/0002.png)", disparity_px: 416, distance_m: 1.01, predicted_m: 1.0, residual_m: -0.01, error_percent: -0.99, used: true, outside_reasons: [] },
        { label: "0003", disparity_px: 208, distance_m: 2.0, predicted_m: 2.0, residual_m: 0, error_percent: 0, used: true, outside_reasons: [] },
        { label: "0004", disparity_px: 104, distance_m: 4.2, predicted_m: 4.0, residual_m: -0.2, error_percent: -4.8, used: false, outside_reasons: ["touches_border"] },
      ],
    })!;
    expect(fit.points.map((p) => p.residual_mm)).toEqual([-10, 0, -200]);
    expect(fit.used).toBe(2);
    expect(fit.rmse_mm).toBeCloseTo(7.1);
    expect(fit.points[2]!.outside).toEqual(["touches_border"]);
    expect(fit.points.map((p) => p.pair)).toEqual(["0002", "0003", "0004"]);
    expect(fit.curve[0]!.x).toBeCloseTo(104 * 0.9);
    expect(fit.curve.at(-1)!.x).toBeCloseTo(416 * 1.1);
    expect(fit.curve[0]!.y).toBeCloseTo(416 / (104 * 0.9));
    expect(curveFit({ kind: "verged_model" })).toBeNull();
  });

  it("distances typed one pair a line", () => {
    expect(parseDistances("0002 = 0.95\n0003: 1,4\n0004 2.1 m\n\n0005 =\n# note")).toEqual({ distances: { "0002": 0.95, "0003": 1.4, "0004": 2.1 }, errors: [] });
    const bad = parseDistances("0002 = -1\n0003 = x\n0004 = 1\n0004 = 2");
    expect(bad.errors).toHaveLength(3);
    expect(bad.errors[0]).toContain("line 1");
    expect(bad.errors[2]).toContain("pair 0004 is given twice");
  });
});

describe("verged inputs and axes", () => {
  it("positions from versions: sorted, each once, 3 or more", () => {
    const v = (id: number, s: number | null, d: number | null = id + 10) => ({ id, verge_steps: s, dataset: d });
    expect(vergedPositions([v(1, 0), v(2, -2), v(3, -1)])).toEqual({ positions: [{ verge_steps: -2, dataset: 12 }, { verge_steps: -1, dataset: 13 }, { verge_steps: 0, dataset: 11 }], error: "" });
    expect(vergedPositions([v(1, 0), v(2, -2)]).error).toContain("3 or more");
    expect(vergedPositions([v(1, 0), v(2, 0), v(3, 1)]).error).toContain("picked twice (v1 and v2)");
    expect(vergedPositions([v(1, null)]).error).toContain("no verge position");
    expect(vergedPositions([v(1, 0, null)]).error).toContain("no dataset");
  });

  it("round ticks, padded extents, signed numbers", () => {
    expect(ticks(0, 1, 5)).toEqual([0, 0.2, 0.4, 0.6, 0.8, 1]);
    expect(ticks(-2.1, 0.1, 4)).toEqual([-2, -1, 0]);
    expect(ticks(-2.1, 0.1, 5)).toEqual([-2, -1.5, -1, -0.5, 0]);
    expect(ticks(3, 3)).toEqual([3]);
    expect(extent([1, 3], 0)).toEqual([1, 3]);
    expect(extent([2, 2], 0)).toEqual([1.98, 2.02]);
    expect(signed(-2)).toBe("−2");
    expect(decimal(-30.4812, 3)).toBe("−30.481");
    expect(decimal(-0.0001, 2)).toBe("0.00");
    expect(decimal(null)).toBe("–");
    expect(signed(0.004, 2)).toBe("+0.00");
    expect(signed(1.25, 1)).toBe("+1.3");
  });
});

describe("curvePrefill", () => {
  it("takes the first pair as the background and lists the others to fill in", () => {
    expect(curvePrefill(["0001", "0002", "0003"], "", "")).toEqual({ background: "0001", text: "0002 = \n0003 = " });
  });
  it("keeps a background of the dataset and the metres typed for its pairs", () => {
    expect(curvePrefill(["0001", "0002", "0003"], "0002", "0001 = 0.9\nold = 2")).toEqual({ background: "0002", text: "0001 = 0.9\n0003 = " });
  });
  it("replaces a background the new dataset does not hold", () => {
    expect(curvePrefill(["b1", "t1"], "0001", "").background).toBe("b1");
    expect(curvePrefill([], "0001", "")).toEqual({ background: "", text: "" });
  });
});
