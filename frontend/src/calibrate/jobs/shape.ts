// The other jobs' results as plot data (pure: no DOM, vitest runs it in node). A verged model's
// parameters against the verge position (measured at each input position, the fitted quadratic,
// residuals), the MARIS objective J over the dK1 x dK2 grid with its minimum, a distance curve's
// (disparity, distance) points with the fitted power law and residuals in mm and %. Each reads
// the version's document (`GET /api/versions/{id}`: `parameters`) as the job saved it
// (backend/calibration/verged.py, underwater.py, curve.py `to_dict`).

export interface XY {
  x: number;
  y: number;
}

type Obj = Record<string, unknown>;

function obj(value: unknown): Obj {
  return value !== null && typeof value === "object" && !Array.isArray(value) ? (value as Obj) : {};
}

function num(value: unknown): number | null {
  return typeof value === "number" && Number.isFinite(value) ? value : null;
}

function nums(value: unknown): number[] {
  return Array.isArray(value) ? value.map((v) => num(v) ?? Number.NaN) : [];
}

function rms(values: number[]): number | null {
  const finite = values.filter(Number.isFinite);
  return finite.length ? Math.sqrt(finite.reduce((s, v) => s + v * v, 0) / finite.length) : null;
}

/** Evenly spaced samples of [lo, hi] (n >= 2). */
export function linspace(lo: number, hi: number, n: number): number[] {
  return Array.from({ length: n }, (_, i) => lo + ((hi - lo) * i) / (n - 1));
}

/** About `count` round tick values covering [lo, hi] (1, 2, 5 x 10^k steps). */
export function ticks(lo: number, hi: number, count = 5): number[] {
  if (!Number.isFinite(lo) || !Number.isFinite(hi)) return [];
  if (hi <= lo) return [lo];
  const raw = (hi - lo) / Math.max(1, count);
  const power = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * power).find((s) => s >= raw) ?? 10 * power;
  const out: number[] = [];
  for (let v = Math.ceil(lo / step - 1e-9) * step; v <= hi + step * 1e-9; v += step) out.push(+v.toFixed(12));
  return out;
}

/** [lo, hi] of the values padded by `pad` of the span (a flat set gets a span of its own). */
export function extent(values: number[], pad = 0.08): [number, number] {
  const finite = values.filter(Number.isFinite);
  if (!finite.length) return [0, 1];
  let lo = Math.min(...finite);
  let hi = Math.max(...finite);
  if (hi - lo < 1e-12) {
    const d = Math.abs(lo) > 1e-9 ? Math.abs(lo) * 0.01 : 1;
    lo -= d;
    hi += d;
  }
  const p = (hi - lo) * pad;
  return [lo - p, hi + p];
}

// --- verged model ---

/** One fitted parameter of a verged model against the verge position S (steps). */
export interface FitSeries {
  key: string;
  label: string;
  unit: string;
  /** The input positions: S, the measured value, the model's value there, measured - fitted. */
  points: { steps: number; measured: number; fitted: number; residual: number }[];
  /** The fitted curve sampled over the positions' range. */
  curve: XY[];
  /** RMS of the residuals (display unit). */
  rms: number | null;
}

const VERGED: { key: string; label: string; unit: string; scale: number }[] = [
  { key: "yaw", label: "yaw (verge angle)", unit: "°", scale: 180 / Math.PI },
  { key: "pitch", label: "pitch", unit: "°", scale: 180 / Math.PI },
  { key: "roll", label: "roll", unit: "°", scale: 180 / Math.PI },
  { key: "Tx", label: "Tx", unit: "mm", scale: 1000 },
  { key: "Ty", label: "Ty", unit: "mm", scale: 1000 },
  { key: "Tz", label: "Tz", unit: "mm", scale: 1000 },
];

/** The quadratic (lowest power first) at S. */
export function polynomial(coefficients: number[], steps: number): number {
  return coefficients.reduce((sum, c, k) => sum + c * steps ** k, 0);
}

/** A verged model's parameters (yaw, pitch, roll in °; Tx, Ty, Tz and the baseline |T| in mm)
 * against S: the calibrated value at each input position, the fitted quadratic and its
 * residuals (calibrated - fitted, as the model's `fit_residuals`). Empty when not a model. */
export function vergedSeries(parameters: unknown, samples = 41): FitSeries[] {
  const p = obj(parameters);
  const coefficients = obj(p.coefficients);
  const calibrated = (Array.isArray(p.calibrated) ? p.calibrated : []).map(obj);
  const steps = calibrated.map((row) => num(row.verge_steps)).filter((s): s is number => s !== null);
  if (!steps.length || steps.length !== calibrated.length) return [];
  const grid = linspace(Math.min(...steps), Math.max(...steps), samples);
  const raw = (key: string, row: Obj) => num(row[key]) ?? Number.NaN;
  const fit = (key: string, s: number) => polynomial(nums(coefficients[key]), s);
  const series: FitSeries[] = VERGED.filter((v) => Array.isArray(coefficients[v.key])).map((v) => {
    const points = calibrated.map((row, i) => {
      const measured = raw(v.key, row) * v.scale;
      const fitted = fit(v.key, steps[i] as number) * v.scale;
      return { steps: steps[i] as number, measured, fitted, residual: measured - fitted };
    });
    return { key: v.key, label: v.label, unit: v.unit, points, curve: grid.map((s) => ({ x: s, y: fit(v.key, s) * v.scale })), rms: rms(points.map((q) => q.residual)) };
  });
  if (["Tx", "Ty", "Tz"].every((k) => Array.isArray(coefficients[k]))) {
    const norm = (t: number[]) => 1000 * Math.hypot(...t);
    const fitted = (s: number) => norm(["Tx", "Ty", "Tz"].map((k) => fit(k, s)));
    const points = calibrated.map((row, i) => {
      const s = steps[i] as number;
      const measured = norm(["Tx", "Ty", "Tz"].map((k) => raw(k, row)));
      return { steps: s, measured, fitted: fitted(s), residual: measured - fitted(s) };
    });
    series.splice(1, 0, { key: "baseline", label: "baseline |T|", unit: "mm", points, curve: grid.map((s) => ({ x: s, y: fitted(s) })), rms: rms(points.map((q) => q.residual)) });
  }
  return series;
}

// --- MARIS heat map ---

export interface HeatCell {
  i: number;
  j: number;
  dk1: number;
  dk2: number;
  /** J in mm, null where the search did not evaluate the cell. */
  j_mm: number | null;
}

export interface HeatMap {
  dk1: number[];
  dk2: number[];
  cells: HeatCell[];
  /** The colour scale's ends: the smallest and largest evaluated J, mm. */
  min_mm: number;
  max_mm: number;
  evaluated: number;
  /** The grid's own smallest cell (what the search found). */
  cell: HeatCell;
  /** The job's answer: the refined dK1, dK2 and J there (mm). */
  best: { dk1: number; dk2: number; j_mm: number | null; refinement: string };
  /** J at dK1 = dK2 = 0 (the input model's bend), mm. */
  zero_mm: number | null;
  step: number;
  search: string;
  onBoundary: string[];
}

/** What the refinement did, in words. */
export function refinementText(refinement: string): string {
  if (refinement === "paraboloid") return "refined below the grid step by a paraboloid fit (the cross)";
  if (refinement === "worse_than_cell") return "the paraboloid fit was no better: the best cell kept (the cross)";
  if (refinement === "not_convex") return "no convex paraboloid around it: the best cell kept (the cross)";
  return refinement;
}

/** The MARIS grid of a water version made by a maris job (`parameters.underwater`), or null. */
export function marisHeatMap(parameters: unknown): HeatMap | null {
  const details = obj(obj(parameters).underwater);
  const grid = obj(details.grid);
  const dk1 = nums(grid.dk1);
  const dk2 = nums(grid.dk2);
  const rows = Array.isArray(grid.j_m) ? grid.j_m : [];
  if (details.method !== "maris" || !dk1.length || !dk2.length || rows.length !== dk1.length) return null;
  const cells: HeatCell[] = [];
  rows.forEach((row, i) => {
    const values = Array.isArray(row) ? row : [];
    dk2.forEach((d2, j) => {
      const v = num(values[j]);
      cells.push({ i, j, dk1: dk1[i] as number, dk2: d2, j_mm: v === null ? null : v * 1000 });
    });
  });
  const evaluated = cells.filter((c) => c.j_mm !== null);
  if (!evaluated.length) return null;
  const cell = evaluated.reduce((a, b) => ((b.j_mm as number) < (a.j_mm as number) ? b : a));
  const values = evaluated.map((c) => c.j_mm as number);
  const jBest = num(details.j_best_m);
  const jZero = num(details.j_zero_m);
  return {
    dk1,
    dk2,
    cells,
    min_mm: Math.min(...values),
    max_mm: Math.max(...values),
    evaluated: evaluated.length,
    cell,
    best: { dk1: num(details.dk1) ?? cell.dk1, dk2: num(details.dk2) ?? cell.dk2, j_mm: jBest === null ? null : jBest * 1000, refinement: String(details.refinement ?? "") },
    zero_mm: jZero === null ? null : jZero * 1000,
    step: dk1.length > 1 ? (dk1[1] as number) - (dk1[0] as number) : 0,
    search: String(details.search ?? ""),
    onBoundary: Array.isArray(details.boundary) ? details.boundary.map(String) : [],
  };
}

/** The colour of `t` in [0, 1] along `stops` (hex colours), linearly between them. */
export function colourAt(t: number, stops: readonly string[]): string {
  const x = Math.min(1, Math.max(0, Number.isFinite(t) ? t : 0)) * (stops.length - 1);
  const k = Math.min(stops.length - 2, Math.floor(x));
  const f = x - k;
  const rgb = (hex: string) => [1, 3, 5].map((o) => parseInt(hex.slice(o, o + 2), 16));
  const a = rgb(stops[k] as string);
  const b = rgb(stops[k + 1] as string);
  return `#${a.map((v, n) => Math.round(v + ((b[n] as number) - v) * f).toString(16).padStart(2, "0")).join("")}`;
}

// --- distance curve ---

export interface CurvePoint {
  label: string;
  /** The pair's name when the label names its left image ("row 1 (left/0002.png)" -> "0002"). */
  pair: string;
  disparity_px: number;
  distance_m: number;
  predicted_m: number | null;
  /** predicted - measured, mm. */
  residual_mm: number | null;
  error_percent: number | null;
  used: boolean;
  outside: string[];
}

export interface CurveFit {
  a: number;
  b: number;
  points: CurvePoint[];
  curve: XY[];
  rmse_mm: number | null;
  rmse_percent: number | null;
  max_error_percent: number | null;
  used: number;
}

/** A distance curve's points (disparity px, distance m), `z = a d^b` sampled over their
 * disparities, residuals in mm and %; null when not a curve. */
export function curveFit(parameters: unknown, samples = 60): CurveFit | null {
  const p = obj(parameters);
  const a = num(p.a);
  const b = num(p.b);
  if (a === null || b === null || !Array.isArray(p.points)) return null;
  const points: CurvePoint[] = p.points.map(obj).flatMap((q) => {
    const d = num(q.disparity_px);
    const z = num(q.distance_m);
    if (d === null || z === null) return [];
    const residual = num(q.residual_m);
    const label = String(q.label ?? "");
    return [{
      label,
      pair: /(?:^|[(/\s])left\/?([^/\s()]+?)\.\w+\)?$/.exec(label)?.[1] ?? label,
      disparity_px: d,
      distance_m: z,
      predicted_m: num(q.predicted_m),
      residual_mm: residual === null ? null : residual * 1000,
      error_percent: num(q.error_percent),
      used: q.used === true,
      outside: Array.isArray(q.outside_reasons) ? q.outside_reasons.map(String) : [],
    }];
  });
  const ds = points.map((q) => q.disparity_px).filter((d) => d > 0);
  const [lo, hi] = ds.length ? [Math.min(...ds) * 0.9, Math.max(...ds) * 1.1] : [1, 2];
  const rmse = num(p.rmse_m);
  return {
    a,
    b,
    points,
    curve: linspace(lo, hi, samples).map((d) => ({ x: d, y: a * d ** b })),
    rmse_mm: rmse === null ? null : rmse * 1000,
    rmse_percent: num(p.rmse_percent),
    max_error_percent: num(p.max_error_percent),
    used: points.filter((q) => q.used).length,
  };
}

// --- the inputs ---

/** `NAME = METRES` (or `NAME METRES`, `NAME: METRES`) one pair a line -> the curve's
 * `distances`; lines without a number are skipped, anything else is an error naming its line. */
export function parseDistances(text: string): { distances: Record<string, number>; errors: string[] } {
  const distances: Record<string, number> = {};
  const errors: string[] = [];
  text.split(/\r?\n/).forEach((raw, n) => {
    const line = raw.trim();
    if (!line || line.startsWith("#")) return;
    const m = /^(\S+?)\s*[=:\s]\s*(\S*)\s*(m)?$/.exec(line);
    const name = m?.[1] ?? line.replace(/[=:]$/, "");
    const value = m?.[2] ?? "";
    if (value === "") return; // a pair with no distance typed yet
    const metres = Number(value.replace(",", "."));
    if (!(metres > 0) || !Number.isFinite(metres)) errors.push(`line ${n + 1}: "${line}": the distance must be metres above 0`);
    else if (name in distances) errors.push(`line ${n + 1}: pair ${name} is given twice`);
    else distances[name] = metres;
  });
  return { distances, errors };
}

/** The curve form once a dataset's pairs are known: the background kept if it is one of them
 * (else the first pair), and one `NAME = ` line per other pair, keeping the metres typed for a
 * pair of the same name. */
export function curvePrefill(pairs: string[], background: string, text: string): { background: string; text: string } {
  const keep = pairs.includes(background.trim()) ? background.trim() : (pairs[0] ?? "");
  const typed = parseDistances(text).distances;
  const lines = pairs.filter((p) => p !== keep).map((p) => `${p} = ${typed[p] ?? ""}`);
  return { background: keep, text: lines.join("\n") };
}

/** The verged job's positions from picked stereo versions (each its verge position and its
 * dataset); an error line when one lacks either, a position repeats, or fewer than 3. */
export function vergedPositions(
  picked: { id: number; verge_steps: number | null; dataset: number | null }[],
): { positions: { verge_steps: number; dataset: number }[]; error: string } {
  const positions: { verge_steps: number; dataset: number }[] = [];
  const seen = new Map<number, number>();
  for (const v of picked) {
    if (v.verge_steps === null) return { positions, error: `v${v.id} records no verge position` };
    if (v.dataset === null) return { positions, error: `v${v.id} keeps no dataset of pairs` };
    const other = seen.get(v.verge_steps);
    if (other !== undefined) return { positions, error: `S = ${v.verge_steps} steps is picked twice (v${other} and v${v.id}): one version per position` };
    seen.set(v.verge_steps, v.id);
    positions.push({ verge_steps: v.verge_steps, dataset: v.dataset });
  }
  positions.sort((a, b) => a.verge_steps - b.verge_steps);
  const error = positions.length < 3 ? `pick versions at 3 or more verge positions (${positions.length} picked)` : "";
  return { positions, error };
}

/** A number with `digits` decimals and a real minus sign ("−30.481"); "–" when missing. */
export function decimal(value: number | null | undefined, digits = 0): string {
  if (value === null || value === undefined || !Number.isFinite(value)) return "–";
  const text = Math.abs(value).toFixed(digits);
  return value < 0 && Number(text) !== 0 ? `−${text}` : text;
}

/** A signed number for the page: "−2", "+0.013", with a real minus sign. */
export function signed(value: number, digits = 0): string {
  const text = Math.abs(value).toFixed(digits);
  return value < 0 && Number(text) !== 0 ? `−${text}` : `+${text}`;
}
