// Small SVG charts of the other jobs' results: an x-y chart (measured points and a fitted curve,
// axes with round ticks and their units) and the MARIS heat map with its colour scale. SVG in a
// viewBox, so a chart scales to its panel's width (1280 px screens and 390 px phones alike).
import { TURBO_STOPS } from "../../live/scale";
import { type HeatMap, type XY, colourAt, extent, ticks } from "./shape";

const NS = "http://www.w3.org/2000/svg";
/** Turbo without its darkest stop, so the smallest J stays apart from the cells not evaluated. */
const HEAT_STOPS = TURBO_STOPS.slice(1);
type Attrs = Record<string, string | number>;

function el<K extends keyof SVGElementTagNameMap>(tag: K, attrs: Attrs = {}, text?: string): SVGElementTagNameMap[K] {
  const e = document.createElementNS(NS, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, String(v));
  if (text !== undefined) e.textContent = text;
  return e;
}

/** A tick's value, short, with a real minus sign. */
function label(value: number): string {
  const a = Math.abs(value);
  if (a === 0) return "0";
  let text: string;
  if (Number.isInteger(a)) text = a.toFixed(0);
  else if (a >= 100) text = a.toFixed(0);
  else if (a >= 10) text = a.toFixed(1).replace(/\.0$/, "");
  else if (a >= 0.1) text = a.toFixed(2).replace(/0$/, "");
  else text = a.toPrecision(2);
  return value < 0 ? `−${text}` : text;
}

export interface XYChart {
  xLabel: string;
  yLabel: string;
  /** Measured points; `cls` "used" (filled), "out" (hollow amber); `title` their tooltip. */
  points: (XY & { cls?: string; title?: string })[];
  /** The fitted curve. */
  line: XY[];
  testid: string;
}

const W = 560;
const H = 320;
const M = { left: 90, right: 14, top: 14, bottom: 58 };

/** An x-y chart: round ticks on both axes, the fitted line, the measured points over it. */
export function xyChart(chart: XYChart): SVGSVGElement {
  const all = [...chart.points, ...chart.line];
  const [x0, x1] = extent(all.map((p) => p.x), 0.05);
  const [y0, y1] = extent(all.map((p) => p.y), 0.1);
  const sx = (x: number) => M.left + ((x - x0) / (x1 - x0)) * (W - M.left - M.right);
  const sy = (y: number) => H - M.bottom - ((y - y0) / (y1 - y0)) * (H - M.top - M.bottom);
  const svg = el("svg", { viewBox: `0 0 ${W} ${H}`, class: "jobs-chart", role: "img", "data-testid": chart.testid });
  svg.append(el("rect", { x: M.left, y: M.top, width: W - M.left - M.right, height: H - M.top - M.bottom, class: "frame" }));
  for (const t of ticks(x0, x1, 6)) {
    svg.append(el("line", { x1: sx(t), x2: sx(t), y1: M.top, y2: H - M.bottom, class: "grid" }));
    svg.append(el("text", { x: sx(t), y: H - M.bottom + 20, "text-anchor": "middle" }, label(t)));
  }
  for (const t of ticks(y0, y1, 5)) {
    svg.append(el("line", { x1: M.left, x2: W - M.right, y1: sy(t), y2: sy(t), class: "grid" }));
    svg.append(el("text", { x: M.left - 6, y: sy(t) + 5, "text-anchor": "end" }, label(t)));
  }
  svg.append(el("text", { x: (M.left + W - M.right) / 2, y: H - 8, "text-anchor": "middle", class: "axis" }, chart.xLabel));
  svg.append(el("text", { x: 16, y: (M.top + H - M.bottom) / 2, "text-anchor": "middle", class: "axis", transform: `rotate(-90 16 ${(M.top + H - M.bottom) / 2})` }, chart.yLabel));
  if (chart.line.length > 1) svg.append(el("polyline", { points: chart.line.map((p) => `${sx(p.x).toFixed(1)},${sy(p.y).toFixed(1)}`).join(" "), class: "fit" }));
  for (const p of chart.points) {
    const c = el("circle", { cx: sx(p.x).toFixed(1), cy: sy(p.y).toFixed(1), r: 7, class: `point ${p.cls ?? "used"}` });
    if (p.title) c.append(el("title", {}, p.title));
    svg.append(c);
  }
  return svg;
}

const HW = 560;
const HH = 440;
const HM = { left: 74, right: 110, top: 40, bottom: 58 };

/** The heat map of J over dK1 (x) x dK2 (y, up), turbo from the smallest J (blue) to the
 * largest (red), cells not evaluated dark; the grid's best cell outlined, the job's refined
 * minimum crossed; the colour scale with its values in mm on the right. */
export function heatMapChart(map: HeatMap): SVGSVGElement {
  const n1 = map.dk1.length;
  const n2 = map.dk2.length;
  const pw = HW - HM.left - HM.right;
  const ph = HH - HM.top - HM.bottom;
  const cw = pw / n1;
  const ch = ph / n2;
  const half = map.step / 2;
  const lo1 = (map.dk1[0] as number) - half;
  const lo2 = (map.dk2[0] as number) - half;
  const span1 = (map.dk1[n1 - 1] as number) + half - lo1;
  const span2 = (map.dk2[n2 - 1] as number) + half - lo2;
  const sx = (v: number) => HM.left + ((v - lo1) / (span1 || 1)) * pw;
  const sy = (v: number) => HH - HM.bottom - ((v - lo2) / (span2 || 1)) * ph;
  const t = (j: number) => (map.max_mm > map.min_mm ? (j - map.min_mm) / (map.max_mm - map.min_mm) : 0);
  const svg = el("svg", { viewBox: `0 0 ${HW} ${HH}`, class: "jobs-chart jobs-heat", role: "img", "data-testid": "jobs-heatmap" });
  svg.append(el("rect", { x: HM.left, y: HM.top, width: pw, height: ph, class: "unevaluated" }));
  for (const c of map.cells) {
    if (c.j_mm === null) continue;
    const r = el("rect", { x: (HM.left + c.i * cw).toFixed(2), y: (HH - HM.bottom - (c.j + 1) * ch).toFixed(2), width: (cw + 0.4).toFixed(2), height: (ch + 0.4).toFixed(2), fill: colourAt(t(c.j_mm), HEAT_STOPS) });
    r.append(el("title", {}, `dK1 ${c.dk1.toFixed(3)}, dK2 ${c.dk2.toFixed(3)}: J ${c.j_mm.toFixed(2)} mm`));
    svg.append(r);
  }
  for (const v of ticks(lo1, lo1 + span1, 6)) svg.append(el("text", { x: sx(v), y: HH - HM.bottom + 20, "text-anchor": "middle" }, label(v)));
  for (const v of ticks(lo2, lo2 + span2, 6)) svg.append(el("text", { x: HM.left - 6, y: sy(v) + 5, "text-anchor": "end" }, label(v)));
  svg.append(el("text", { x: HM.left + pw / 2, y: HH - 8, "text-anchor": "middle", class: "axis" }, "dK1 (added to k1)"));
  svg.append(el("text", { x: 16, y: HM.top + ph / 2, "text-anchor": "middle", class: "axis", transform: `rotate(-90 16 ${HM.top + ph / 2})` }, "dK2 (added to k2)"));
  // the grid's best cell and the refined minimum
  svg.append(el("rect", { x: HM.left + map.cell.i * cw - 2, y: HH - HM.bottom - (map.cell.j + 1) * ch - 2, width: cw + 4, height: ch + 4, class: "best-cell", "data-testid": "jobs-heat-cell" }));
  const bx = sx(map.best.dk1);
  const by = sy(map.best.dk2);
  const cross = el("g", { class: "minimum", "data-testid": "jobs-heat-min", "data-dk1": map.best.dk1, "data-dk2": map.best.dk2 });
  cross.append(el("circle", { cx: bx, cy: by, r: 11 }), el("line", { x1: bx - 16, x2: bx + 16, y1: by, y2: by }), el("line", { x1: bx, x2: bx, y1: by - 16, y2: by + 16 }));
  svg.append(cross);
  // colour scale
  const gx = HW - HM.right + 16;
  const defs = el("defs");
  const gradient = el("linearGradient", { id: "jobs-turbo", x1: 0, y1: 1, x2: 0, y2: 0 });
  HEAT_STOPS.forEach((c, i) => gradient.append(el("stop", { offset: `${(i * 100) / (HEAT_STOPS.length - 1)}%`, "stop-color": c })));
  defs.append(gradient);
  svg.append(defs, el("rect", { x: gx, y: HM.top, width: 18, height: ph, fill: "url(#jobs-turbo)", class: "scale" }));
  const sj = (j: number) => HH - HM.bottom - t(j) * ph;
  for (const v of ticks(map.min_mm, map.max_mm, 5)) svg.append(el("text", { x: gx + 24, y: sj(v) + 5 }, label(v)));
  svg.append(el("text", { x: gx + 9, y: HM.top - 14, "text-anchor": "middle", class: "axis" }, "J (mm)"));
  return svg;
}
