// The Rig view's pure logic: the verge slider's range and preview, which command a slider release
// sends, the state's label, the poll rate, and the auto-verge answer in plain lines
// (docs/rig_control.md). No DOM here: vitest tests sit beside it.
import type { AutoVergePublic, RigState } from "../api/types";
import { shutdownLine } from "../shell/health";

export type Axis = "L" | "R";
export const AXES: readonly Axis[] = ["L", "R"];
export const AXIS_NAME: Record<Axis, string> = { L: "left camera", R: "right camera" };

/** Soft limits the slider uses before the controller's STATUS was read. */
export const DEFAULT_LIMITS: Record<Axis, [number, number]> = { L: [-8, 8], R: [-8, 8] };
export const DEFAULT_DEG_PER_STEP = 5.625;

/** The symmetric positions both axes may take: the overlap of the two soft ranges. */
export function sliderRange(limits: RigState["limits"] | null | undefined): [number, number] {
  const l = limits ?? DEFAULT_LIMITS;
  const lo = Math.max(l.L[0], l.R[0]);
  const hi = Math.min(l.L[1], l.R[1]);
  return lo <= hi ? [lo, hi] : [0, 0];
}

/** The commanded angle between the optical axes at positions L, R: `-(L + R) x deg_per_step`. */
export function convergenceDeg(left: number, right: number, degPerStep: number): number {
  const value = -(left + right) * degPerStep;
  return value === 0 ? 0 : value; // no "-0.0"
}

/** A signed number with its sign always shown: "+2", "−3", "0". */
export function signed(value: number, digits = 0): string {
  const text = Math.abs(value).toFixed(digits);
  if (Number(text) === 0) return (0).toFixed(digits);
  return (value < 0 ? "−" : "+") + text;
}

/** What the slider says while dragged, before anything is sent. */
export function sliderPreview(target: number, degPerStep: number): string {
  const conv = convergenceDeg(target, target, degPerStep);
  const how = target < 0 ? "converged" : target > 0 ? "diverged" : "parallel";
  return `target ${signed(target)} steps · ${Math.abs(conv).toFixed(1)}° ${how}`;
}

/** The request a slider release at symmetric position `target` sends, or null when already there. */
export type VergeCommand =
  | { kind: "verge"; steps: number }
  | { kind: "goto"; positions: Record<Axis, number> };

export function vergeCommand(targets: Record<Axis, number>, target: number): VergeCommand | null {
  if (targets.L === target && targets.R === target) return null;
  if (targets.L === targets.R) return { kind: "verge", steps: target - targets.L };
  return { kind: "goto", positions: { L: target, R: target } }; // axes apart: each to the target
}

export interface StateLabel {
  text: string;
  /** A class of style.css's pills: connected (green), stale (amber), offline (red), or "". */
  tone: "connected" | "stale" | "offline" | "";
}

/** The controller's state as a pill: idle green, moving amber, watchdog/shut down/off red. */
export function stateLabel(state: Pick<RigState, "connected" | "state" | "positions" | "targets">): StateLabel {
  if (!state.connected) return { text: "controller not connected", tone: "offline" };
  switch (state.state) {
    case "IDLE":
      return { text: "idle", tone: "connected" };
    case "MOVING":
      return { text: "moving", tone: "stale" };
    case "WDOG":
      return { text: "watchdog: motors held", tone: "offline" };
    case "SHUTDOWN":
      return { text: "SHUT DOWN (latched)", tone: "offline" };
    default:
      return { text: "waiting for the controller", tone: "" };
  }
}

/** True while the motors have somewhere to go. */
export function isMoving(state: Pick<RigState, "state" | "positions" | "targets">): boolean {
  return state.state === "MOVING" || state.positions.L !== state.targets.L || state.positions.R !== state.targets.R;
}

export const POLL_IDLE_MS = 1000;
export const POLL_MOVING_MS = 250;

/** How long until the next `GET /api/rig/state`: fast while moving or just after a command. */
export function pollDelay(state: RigState | null, sinceCommandMs: number): number {
  if (sinceCommandMs < 3000) return POLL_MOVING_MS;
  if (state && isMoving(state)) return POLL_MOVING_MS;
  return POLL_IDLE_MS;
}

/** "exact (v1, water)", "predicted by v7 at S=−2 (water)", "none: raw images". */
export function calibrationLine(c: RigState["calibration"]): string {
  if (!c.version_ids.length || c.how === "none") return "none: the pipeline shows raw images";
  const medium = c.medium ? `, ${c.medium}` : "";
  return `${c.key} (${c.how.replace("_", " ")}${medium})`;
}

interface EstimateRow {
  verge_steps?: number;
  distance_m?: number;
  range_error_percent?: number;
  line?: number | null;
}
interface Estimate {
  verge_steps?: number;
  expected_error_percent?: number;
  rows?: EstimateRow[];
}

/** The auto-verge answer in plain lines: where, why, which calibration, what to know. */
export interface AutoVergeSummary {
  headline: string;
  why: string[];
  calibration: string;
  notes: string[];
}

export function autoVergeSummary(a: AutoVergePublic): AutoVergeSummary {
  const best = a.best as Estimate;
  const runner = a.runner_up as Estimate | null;
  const from = a.figures === "request" ? "your table" : "the calibrations' own range errors (the store)";
  const why = [
    `expected range error ${signed(a.expected_error_percent, 1)} % at ${a.distance_m} m: the smallest of ${a.candidates.length} position${a.candidates.length === 1 ? "" : "s"} with a calibration; figures from ${from}`,
  ];
  if (runner && runner.verge_steps !== undefined && runner.expected_error_percent !== undefined)
    why.push(`runner-up: ${signed(runner.verge_steps)} steps, ${signed(runner.expected_error_percent, 1)} %`);
  const rows = (best.rows ?? []).filter((r) => r.distance_m !== undefined && r.range_error_percent !== undefined);
  if (rows.length)
    why.push(
      "from " +
        rows
          .map((r) => `${signed(r.range_error_percent ?? 0, 1)} % at ${r.distance_m} m${r.line ? ` (line ${r.line})` : ""}`)
          .join(" and "),
    );
  for (const r of a.refused) why.push(`left out ${signed(r.verge_steps)} steps: ${r.reason}`);
  const notes = [...a.notes, ...a.calibration.warnings];
  if (a.not_active.length)
    notes.push(`approved but not active: v${a.not_active.join(", v")} (lab staff decide whether to activate it)`);
  return {
    headline: `verged to ${signed(a.verge_steps)} steps for ${a.distance_m} m`,
    why,
    calibration: `the pipeline will use: ${calibrationLine(a.calibration)}`,
    notes,
  };
}

/** A distance typed in metres: a finite number in (0, 1000], or an error line. */
export function parseDistance(text: string): number | string {
  const value = Number(text.trim().replace(",", "."));
  if (!text.trim() || !Number.isFinite(value)) return "type a distance in metres, e.g. 1.5";
  if (value <= 0 || value > 1000) return "the distance must be more than 0 m and at most 1000 m";
  return value;
}

export interface TableRow {
  verge_steps: number;
  distance_m: number;
  range_error_percent: number;
}

/**
 * A measured range-error table typed as one row a line: `steps distance_m error_percent`
 * (spaces, commas or semicolons between; `#` starts a comment). Empty text: null (the store's
 * figures are used). A bad line: an error line naming it.
 */
export function parseTable(text: string): TableRow[] | null | string {
  const rows: TableRow[] = [];
  const lines = text.split(/\r?\n/);
  for (const [i, raw] of lines.entries()) {
    const line = raw.replace(/#.*/, "").trim();
    if (!line) continue;
    const parts = line.split(/[\s,;]+/);
    const [s, d, e] = parts.map(Number);
    if (parts.length !== 3 || s === undefined || d === undefined || e === undefined || ![s, d, e].every(Number.isFinite))
      return `table line ${i + 1}: give three numbers, steps, metres and percent ("-2 1.5 0.8")`;
    if (!Number.isInteger(s)) return `table line ${i + 1}: the verge position ${s} is not a whole number of steps`;
    if (d <= 0) return `table line ${i + 1}: the distance must be more than 0 m`;
    rows.push({ verge_steps: s, distance_m: d, range_error_percent: e });
  }
  return rows.length ? rows : null;
}

/** The largest soft limit either way the controller takes (`LimitsRequest`: within ±64 steps). */
export const MAX_LIMIT_STEPS = 64;

/** "−8 … +8 steps": an axis's soft limits. */
export function limitsText(limits: readonly [number, number]): string {
  return `${signed(limits[0])} … ${signed(limits[1])} steps`;
}

/**
 * The soft limits typed for an axis, checked as `POST /api/rig/limits` takes them (whole steps,
 * lower ≤ 0 ≤ upper, within ±64), or the reason they are refused in the page. Whether they
 * leave the axis's target outside is the server's to say (it reads a fresh STATUS first).
 */
export function parseLimits(lowText: string, highText: string): { min: number; max: number } | string {
  const read = (text: string) => (/^\s*[-−+]?\d+\s*$/.test(text) ? Number(text.trim().replace("−", "-")) : NaN);
  const min = read(lowText);
  const max = read(highText);
  if (!Number.isSafeInteger(min) || !Number.isSafeInteger(max)) return "give whole steps, e.g. −4 and +4";
  if (min > 0) return "the lower limit must be 0 or below (− converges)";
  if (max < 0) return "the upper limit must be 0 or above";
  if (min < -MAX_LIMIT_STEPS || max > MAX_LIMIT_STEPS) return `soft limits lie within ±${MAX_LIMIT_STEPS} steps`;
  return { min, max };
}

/** The controller has latched SHUTDOWN: the line that says so and how to clear it (the health's
 * detail: who latched it and when), else null. The motion controls are disabled meanwhile. */
export function latchedShutdown(s: Pick<RigState, "state" | "controller">): { line: string; port: string } | null {
  if (s.state !== "SHUTDOWN") return null;
  const line = shutdownLine(s.controller);
  if (line === null) {
    return { line: "SHUTDOWN latched: only a controller reset clears it (restart the service or power-cycle the controller)", port: s.controller };
  }
  return { line, port: s.controller.slice(0, s.controller.indexOf(line)).replace(/:\s*$/, "") };
}
