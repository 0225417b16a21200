// Pure logic of the Calibrate wizard: the board field, the coverage in words, the job's time left,
// and the results read from a stereo version's metrics (docs/capture.md, docs/jobs.md).
import type { components } from "../api/schema";

export type Coverage = components["schemas"]["CoveragePublic"];

/** `"9x6"` -> `{cols: 9, rows: 6}`, or null when it is not COLSxROWS inner corners (3..40 each). */
export function parseBoard(text: string): { cols: number; rows: number } | null {
  const match = /^\s*(\d+)\s*[x×]\s*(\d+)\s*$/i.exec(text);
  if (!match) return null;
  const cols = Number(match[1]);
  const rows = Number(match[2]);
  if (cols < 3 || rows < 3 || cols > 40 || rows > 40) return null;
  return { cols, rows };
}

/** What to do for each coverage parameter below 1 (ROS's calibrator's X, Y, size, skew). */
const ADVICE: Record<string, string> = {
  x: "move the board across the image: to the left and the right edges",
  y: "move the board up and down: to the top and the bottom edges",
  size: "bring the board nearer and take it farther away",
  skew: "tilt the board (left, right, up, down)",
};

/** The coverage parameters in the order of the bars, with their labels. */
export const PARAMS: [keyof Coverage & string, string][] = [
  ["x", "X"],
  ["y", "Y"],
  ["size", "size"],
  ["skew", "skew"],
];

/** Below this many percent (in either camera) a parameter is low: a hint asks for such poses. */
export const LOW_PERCENT = 80;

export interface CoverageRow {
  key: string;
  label: string;
  /** Whole percent, as its bar shows it. */
  left: number;
  right: number;
  /** Below LOW_PERCENT in either camera. */
  low: boolean;
}

/** One row per parameter: the bars' percentages and whether it is low. The bars and the hints
 * (coverageHints) both read these rows, so they cannot disagree. */
export function coverageRows(left: Coverage | null | undefined, right: Coverage | null | undefined): CoverageRow[] {
  return PARAMS.map(([key, label]) => {
    const l = percent(left ? (left[key] as number) : 0);
    const r = percent(right ? (right[key] as number) : 0);
    return { key, label, left: l, right: r, low: Math.min(l, r) < LOW_PERCENT };
  });
}

export interface Hint {
  text: string;
  tone: "" | "ok";
}

/** The poses still missing, in words, from the rows: one hint per low parameter with its
 * percentages; when none is low, that the coverage is good and when to finish. */
export function coverageHints(rows: CoverageRow[], pairs: number, minPairs: number, known = true): Hint[] {
  if (!known || pairs === 0) return [{ text: "grab a first pair: show the whole board to both cameras", tone: "" }];
  const low = rows.filter((r) => r.low);
  if (low.length) return low.map((r) => ({ text: `${ADVICE[r.key] ?? `more views for ${r.key}`} (${r.label}: left ${r.left} %, right ${r.right} %)`, tone: "" }));
  const full = rows.every((r) => r.left >= 100 && r.right >= 100);
  const what = full ? "coverage is complete" : "coverage is good";
  return [{ text: pairs >= minPairs ? `${what}: finish now (${pairs} pairs kept)` : `${what}: finish when you have ${minPairs} pairs (${pairs} now)`, tone: "ok" }];
}

/** `n pair` / `n pairs`. */
export function pairsText(n: number): string {
  return `${n} pair${n === 1 ? "" : "s"}`;
}

/** The version's warnings (`metrics.warnings`: one-line strings); [] when absent (older versions). */
export function metricWarnings(metrics: unknown): string[] {
  const m = metrics && typeof metrics === "object" ? (metrics as Record<string, unknown>) : {};
  return Array.isArray(m.warnings) ? m.warnings.map(String).filter((w) => w.trim() !== "") : [];
}

/** "v1 has 2 warnings: a; b" ("" when none), for the confirm steps and the results. */
export function warningsText(id: number, warnings: string[]): string {
  if (!warnings.length) return "";
  return `v${id} has ${warnings.length} warning${warnings.length === 1 ? "" : "s"}: ${warnings.join("; ")}`;
}

/** When the camera source (health's `cameras` detail starts with its URL) is simulated and does not
 * show the chessboard, the one line that says how to start the simulated chessboard; else "". */
export function simulatedBoardHint(cameraDetail: string | null | undefined): string {
  const url = ((cameraDetail ?? "").trim().split(/\s/)[0] ?? "").replace(/:$/, "");
  if (!url.startsWith("sim://") || /[?&]target=chessboard(&|$)/.test(url)) return "";
  return "the cameras are simulated and show no chessboard, so no grab is kept: stop the service and start it with VERGECAL_CAMERAS='sim://?target=chessboard&medium=water&scale=0.5&fps=5&view_every=3' make run";
}

/** Coverage 0..1 as a whole percentage, clamped. */
export function percent(value: number | null | undefined): number {
  if (value === null || value === undefined || !Number.isFinite(value)) return 0;
  return Math.round(Math.min(1, Math.max(0, value)) * 100);
}

/** `eta_s` as "12 s left", "2 min 5 s left", or "time left not known yet". */
export function timeLeft(seconds: number | null | undefined): string {
  if (seconds === null || seconds === undefined || !Number.isFinite(seconds)) return "time left not known yet";
  const s = Math.max(0, Math.round(seconds));
  if (s < 60) return `${s} s left`;
  return `${Math.floor(s / 60)} min ${s % 60} s left`;
}

export interface ViewError {
  name: string;
  rms_px: number;
  rejected: boolean;
}

export interface RangeError {
  distance_m: number;
  sigma_m: number;
  percent: number;
}

export interface Results {
  rms_px: number | null;
  views: ViewError[];
  /** Views left out as outliers that have no error of their own in `views`. */
  rejectedOnly: string[];
  /** Views left out by hand (`views_excluded`: "Calibrate again without N views"). */
  excluded: string[];
  range: RangeError[];
  /** `epipolar_rms_px`: the rectified rows' disagreement, px. */
  epipolar_rms_px: number | null;
  /** `warnings`: one line each, [] when none (or an older version). */
  warnings: string[];
}

function num(value: unknown): number | null {
  return typeof value === "number" && Number.isFinite(value) ? value : null;
}

/** Read a stereo version's metrics (`rms_px`, `per_view_rms_px`, `views_rejected`,
 * `uncertainty.range_error`) and, from its parameters (the calibration document), the rejected
 * views' own errors (`rejections`: name, rms_px); anything missing is left empty. */
export function readResults(metrics: unknown, parameters?: unknown): Results {
  const m = (metrics && typeof metrics === "object" ? metrics : {}) as Record<string, unknown>;
  const rejected = Array.isArray(m.views_rejected) ? m.views_rejected.map(String) : [];
  const perView = (m.per_view_rms_px && typeof m.per_view_rms_px === "object" ? m.per_view_rms_px : {}) as Record<string, unknown>;
  const views: ViewError[] = Object.entries(perView)
    .filter(([, v]) => num(v) !== null)
    .map(([name, v]) => ({ name, rms_px: v as number, rejected: rejected.includes(name) }));
  const p = (parameters && typeof parameters === "object" ? parameters : {}) as Record<string, unknown>;
  const rejections = Array.isArray(p.rejections) ? (p.rejections as Record<string, unknown>[]) : [];
  for (const r of rejections) {
    const name = String(r.name);
    const rms = num(r.rms_px);
    if (rms !== null && !(name in perView) && !views.some((v) => v.name === name)) {
      views.push({ name, rms_px: rms, rejected: true });
      if (!rejected.includes(name)) rejected.push(name);
    }
  }
  views.sort((a, b) => (a.name < b.name ? -1 : a.name > b.name ? 1 : 0));
  const rejectedOnly = rejected.filter((name) => !views.some((v) => v.name === name));
  const uncertainty = (m.uncertainty && typeof m.uncertainty === "object" ? m.uncertainty : {}) as Record<string, unknown>;
  const rows = Array.isArray(uncertainty.range_error) ? (uncertainty.range_error as Record<string, unknown>[]) : [];
  const range = rows
    .map((r) => ({ distance_m: num(r.distance_m), sigma_m: num(r.sigma_m), percent: num(r.percent) }))
    .filter((r): r is RangeError => r.distance_m !== null && r.sigma_m !== null && r.percent !== null);
  const excluded = Array.isArray(m.views_excluded) ? m.views_excluded.map(String) : [];
  return { rms_px: num(m.rms_px), views, rejectedOnly, excluded, range, epipolar_rms_px: num(m.epipolar_rms_px), warnings: metricWarnings(m) };
}

/** The range errors at the given distances (1, 2, 3 m), those the metrics carry. */
export function rangeAt(range: RangeError[], distances: number[] = [1, 2, 3]): RangeError[] {
  return distances
    .map((d) => range.find((r) => Math.abs(r.distance_m - d) < 1e-6))
    .filter((r): r is RangeError => r !== undefined);
}

/** A bar's width in percent of the largest error (at least 1 px of scale). */
export function barWidth(value: number, views: ViewError[]): number {
  const top = Math.max(1e-9, ...views.map((v) => v.rms_px));
  return Math.round((value / top) * 100);
}

/** The views marked to be left out of the next solve at first: the rejected outliers and those
 * this version left out by hand already. */
export function initialMarks(r: Results): Set<string> {
  return new Set([...r.views.filter((v) => v.rejected).map((v) => v.name), ...r.rejectedOnly, ...r.excluded]);
}

/** Whether the marked views are exactly `excluded` (calibrating again would make the same version). */
export function sameViews(marked: Iterable<string>, excluded: string[]): boolean {
  const a = new Set(marked);
  const b = new Set(excluded);
  return a.size === b.size && [...a].every((n) => b.has(n));
}

/** What the next solve does with the lenses' third radial term k3: `held` at 0 (the box
 * checked), `freed` (fitted again after a version that held it), `free` (fitted, as before). */
export type K3Choice = "held" | "freed" | "free";

/** The label of the button that calibrates again without the marked views and with `k3`. */
export function againLabel(count: number, k3: K3Choice = "free"): string {
  const k3Text = k3 === "held" ? "k3 held at 0" : k3 === "freed" ? "k3 fitted" : "";
  if (count === 0 && k3Text) return `Calibrate again with ${k3Text}`;
  return `Calibrate again without ${count} view${count === 1 ? "" : "s"}${k3Text ? `, ${k3Text}` : ""}`;
}

/** Whether a version's k3 is wild in either camera: its metrics' `wild_distortion` (the stereo
 * job's, backend/calibration/quality.py `wild_distortion`) names "k3". The wizard then offers k3
 * held at 0. False for versions without it (made before it existed, or imported). */
export function wildK3(metrics: unknown): boolean {
  const wild = metrics && typeof metrics === "object" ? (metrics as Record<string, unknown>).wild_distortion : null;
  return Array.isArray(wild) && wild.includes("k3");
}

/** The MIN_VIEWS of the stereo solve (backend/calibration/stereo.py): the server refuses fewer. */
export const MIN_VIEWS = 3;

/** The "Calibrate again" button of a version: its label, whether it is disabled, and why. */
export interface AgainState {
  label: string;
  disabled: boolean;
  /** Why it is disabled ("" when it is not). */
  title: string;
}

/**
 * The "Calibrate again" button for the views `marked` of `total` (the version left `excluded` out
 * by hand), k3 `held` at 0 in the next solve or not, `heldBefore` in version `versionId`'s. It is
 * disabled when fewer than MIN_VIEWS views would be left, or when nothing would change: k3 as
 * before and no view marked, or exactly the views this version left out.
 */
export function againState(o: { marked: Iterable<string>; excluded: string[]; total: number; held: boolean; heldBefore: boolean; versionId: number }): AgainState {
  const marks = new Set(o.marked);
  const left = o.total - marks.size;
  const k3Changed = o.held !== o.heldBefore;
  const same = o.excluded.length > 0 && sameViews(marks, o.excluded);
  const label = againLabel(marks.size, o.held ? "held" : o.heldBefore ? "freed" : "free");
  if (left < MIN_VIEWS) return { label, disabled: true, title: `a calibration needs ${MIN_VIEWS} views; ${left} would be left` };
  if (k3Changed || (marks.size > 0 && !same)) return { label, disabled: false, title: "" };
  if (marks.size === 0) return { label, disabled: true, title: "click the views to leave out, or change k3" };
  return { label, disabled: true, title: `version ${o.versionId} already left out these views: mark another view or change k3 to change the solve` };
}

export type StereoJobCreate = components["schemas"]["StereoJobCreate"];

/** The stereo job that calibrates `version` again without the `marked` views: the same board,
 * medium, verge position and rig as the job that made it (`inputs`, a stereo job's stored
 * inputs), on the version's own dataset (its pairs and corner cache), the version its parent;
 * `fixK3` holds k3 at 0. Null when the inputs are not a stereo job's. */
export function againBody(
  inputs: Record<string, unknown>,
  version: { id: number; dataset?: number | null; rig?: string | null },
  marked: Iterable<string>,
  fixK3 = false,
): StereoJobCreate | null {
  const cols = num(inputs.cols);
  const rows = num(inputs.rows);
  const square = num(inputs.square_m);
  const dataset = version.dataset ?? num(inputs.dataset);
  if (cols === null || rows === null || square === null || dataset === null) return null;
  const steps = num(inputs.verge_steps);
  return {
    kind: "stereo",
    dataset,
    board: `${cols}x${rows}`,
    square_m: square,
    medium: inputs.medium === "water" ? "water" : "air",
    verge_steps: steps,
    rig: version.rig ?? (typeof inputs.rig === "string" ? inputs.rig : null),
    exclude_views: [...new Set(marked)].sort(),
    parent: version.id,
    fix_k3: fixK3,
  };
}

export interface RowsLine {
  text: string;
  tone: "ok" | "warn" | "bad";
}

/** The preview's accuracy line from its headers (`X-Rows-Rms-Px`, `X-Rows-Max-Px`,
 * `X-Rows-Corners`): under 0.5 px good, under 1 px fair, else bad. */
export function rowsLine(headers: { get(name: string): string | null }): RowsLine {
  const rms = Number(headers.get("X-Rows-Rms-Px") ?? NaN);
  const max = Number(headers.get("X-Rows-Max-Px") ?? NaN);
  const corners = Number(headers.get("X-Rows-Corners") ?? NaN);
  if (!Number.isFinite(rms)) return { text: "the board is not seen whole in both rectified images: no row check for this pair", tone: "warn" };
  const tone = rms < 0.5 ? "ok" : rms < 1 ? "warn" : "bad";
  const largest = Number.isFinite(max) ? `, largest ${max.toFixed(2)} px` : "";
  return { text: `rows agree to ${rms.toFixed(2)} px (RMS over ${Number.isFinite(corners) ? corners : "the"} corners${largest})`, tone };
}
