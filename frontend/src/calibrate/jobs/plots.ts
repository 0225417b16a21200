// A finished job's result as plots: the version's document (`GET /api/versions/{id}`) read by
// shape.ts and drawn by svg.ts, with the figures that matter in large type and their units.
import { fmt, h } from "../../dom";
import { curveFit, decimal, marisHeatMap, refinementText, signed, vergedSeries } from "./shape";
import { heatMapChart, xyChart } from "./svg";

type Obj = Record<string, unknown>;

function table(testid: string, head: string[], rows: (string | number)[][]): HTMLTableElement {
  return h(
    "table",
    { class: "jobs-table", "data-testid": testid },
    h("tr", {}, ...head.map((c) => h("th", {}, c))),
    ...rows.map((r) => h("tr", {}, ...r.map((c) => h("td", {}, String(c))))),
  );
}

function figure(title: string, big: string, testid: string, ...content: (Node | string)[]): HTMLElement {
  return h("figure", { class: "jobs-figure", "data-testid": testid }, h("figcaption", {}, h("strong", {}, title), " ", h("span", { class: "jobs-big" }, big)), ...content);
}

/** The verged model: every parameter against S with its residuals. */
function verged(parameters: unknown): HTMLElement {
  const series = vergedSeries(parameters);
  if (!series.length) return h("p", { class: "cal-line bad" }, "this version holds no verged model to plot");
  const digits = (unit: string) => (unit === "°" ? 3 : 2);
  return h(
    "div",
    {},
    h("p", { class: "big" }, `Each extrinsic parameter fitted as a quadratic of the verge position S (steps, negative converges): ${series[0]?.points.length ?? 0} positions measured (dots), the model (line), residual = measured − model.`),
    h(
      "div",
      { class: "jobs-grid" },
      ...series.map((s) =>
        figure(
          s.label,
          `residual RMS ${fmt(s.rms, digits(s.unit) + 1, s.unit)}`,
          `jobs-verged-${s.key}`,
          xyChart({
            xLabel: "verge position S (steps)",
            yLabel: `${s.label} (${s.unit})`,
            points: s.points.map((p) => ({ x: p.steps, y: p.measured, title: `S = ${p.steps}: ${p.measured.toFixed(4)} ${s.unit}` })),
            line: s.curve,
            testid: `jobs-chart-${s.key}`,
          }),
          table(
            `jobs-residuals-${s.key}`,
            ["S (steps)", `measured (${s.unit})`, `model (${s.unit})`, `residual (${s.unit})`],
            s.points.map((p) => [signed(p.steps), decimal(p.measured, digits(s.unit)), decimal(p.fitted, digits(s.unit)), signed(p.residual, digits(s.unit) + 1)]),
          ),
        ),
      ),
    ),
  );
}

/** The MARIS objective over the grid, its minimum. */
function maris(parameters: unknown): HTMLElement {
  const map = marisHeatMap(parameters);
  if (!map) return h("p", { class: "cal-line bad" }, "this version holds no MARIS grid to plot");
  const total = map.dk1.length * map.dk2.length;
  return h(
    "div",
    { class: "jobs-heat-box" },
    h(
      "div",
      { class: "jobs-minimum", "data-testid": "jobs-maris-min" },
      h("p", { class: "jobs-big" }, `minimum: dK1 ${map.best.dk1.toFixed(4)}, dK2 ${map.best.dk2.toFixed(4)}`),
      h("p", { class: "big" }, `J ${fmt(map.best.j_mm, 2, "mm")} (J at 0, 0: ${fmt(map.zero_mm, 2, "mm")})`),
      h("p", {}, `best grid cell (outlined): dK1 ${map.cell.dk1.toFixed(3)}, dK2 ${map.cell.dk2.toFixed(3)}, J ${fmt(map.cell.j_mm, 2, "mm")}; ${refinementText(map.best.refinement)}`),
      h("p", { class: "muted" }, `J = bend of the pipes' point clouds (sum of point-to-plane distances), ${map.search} search: ${map.evaluated} of ${total} cells evaluated (dark: not evaluated), step ${map.step.toFixed(3)}; colour ${fmt(map.min_mm, 2)}–${fmt(map.max_mm, 2, "mm")}`),
      map.onBoundary.length ? h("p", { class: "cal-line warn" }, `the minimum lies on the search range's edge (${map.onBoundary.join(", ")}): widen the range there`) : null,
    ),
    heatMapChart(map),
  );
}

/** The distance curve: points, the fitted power law, residuals in mm and %. */
function curve(parameters: unknown): HTMLElement {
  const fit = curveFit(parameters);
  if (!fit) return h("p", { class: "cal-line bad" }, "this version holds no distance curve to plot");
  return h(
    "div",
    {},
    h("p", { class: "jobs-big", "data-testid": "jobs-curve-rmse" }, `RMSE ${fmt(fit.rmse_percent, 2, "%")} · ${fmt(fit.rmse_mm, 1, "mm")}`),
    h("p", { class: "big" }, `z = ${fit.a.toPrecision(5)} · d^${decimal(fit.b, 4)} (z metres, d = xL − xR pixels) · max error ${fmt(fit.max_error_percent, 2, "%")} · ${fit.used} of ${fit.points.length} points fitted`),
    h(
      "div",
      { class: "jobs-grid" },
      figure(
        "distance against disparity",
        "",
        "jobs-curve",
        xyChart({
          xLabel: "disparity d = xL − xR (px)",
          yLabel: "distance z (m)",
          points: fit.points.map((p) => ({ x: p.disparity_px, y: p.distance_m, cls: p.used ? "used" : "out", title: `${p.pair}: ${p.disparity_px.toFixed(1)} px, ${p.distance_m.toFixed(3)} m` })),
          line: fit.curve,
          testid: "jobs-chart-curve",
        }),
        h("p", { class: "muted" }, "filled: fitted · hollow amber: left out (outside the common field of view)"),
      ),
      table(
        "jobs-curve-points",
        ["pair", "d (px)", "measured (m)", "curve (m)", "residual (mm)", "error (%)"],
        fit.points.map((p) => [
          p.pair + (p.used ? "" : " ✗"),
          p.disparity_px.toFixed(2),
          p.distance_m.toFixed(4),
          fmt(p.predicted_m, 4),
          p.residual_mm === null ? "–" : signed(p.residual_mm, 1),
          p.error_percent === null ? "–" : signed(p.error_percent, 2),
        ]),
      ),
    ),
  );
}

/** The plots of a version made by a verged, underwater or curve job. */
export function resultPlots(version: Obj): HTMLElement {
  const kind = String(version.kind ?? "");
  const parameters = version.parameters;
  if (kind === "verged_model") return verged(parameters);
  if (kind === "distance_curve") return curve(parameters);
  if (kind === "stereo" && version.method === "maris") return maris(parameters);
  if (kind === "stereo" && version.medium === "water") {
    const under = (parameters as Obj | undefined)?.underwater as Obj | undefined;
    const rows: [string, string][] = [];
    for (const side of ["left", "right"] as const) {
      const cam = ((parameters as Obj)[side] ?? {}) as Obj;
      const K = Array.isArray(cam.K) ? (cam.K as number[][]) : [];
      rows.push([`${side} fx, fy`, `${fmt(K[0]?.[0], 1)} px, ${fmt(K[1]?.[1], 1)} px`]);
      const port = under?.[side] as Obj | undefined;
      if (port && typeof port.distance_m === "number") rows.push([`${side} port distance`, fmt(port.distance_m * 1000, 2, "mm")]);
    }
    return h("div", {}, h("p", { class: "big" }, `water calibration by the ${String(version.method)} method (no grid to plot)`), table("jobs-water", ["", ""], rows));
  }
  return h("p", { class: "muted" }, `a ${kind} version: no plot for it here`);
}
