// Click-for-range: the words of a measurement (`GET /api/live/measure`, docs/live.md) and the
// last few taken, newest first. Pure: the panel (measure-panel.ts) draws them.
import type { MeasurementPublic } from "../api/types";
import type { Point } from "./pointer";

/** Which shown image a click was on: both are in the rectified frame when a calibration is in use. */
export type Target = "left" | "disparity";

/** Decimals of metres for a value with 1-sigma `sigma`: the sigma's first digit, 2 or 3. */
export function metreDigits(sigma: number): number {
  if (!Number.isFinite(sigma) || sigma <= 0) return 2;
  return Math.min(3, Math.max(2, Math.ceil(-Math.log10(sigma))));
}

type Figures = Pick<MeasurementPublic, "range_m" | "range_sigma_m" | "z_m" | "disparity_px">;

/** ["2.41 m ± 0.03 m", "(Z 2.38 m, d 41.2 px)"]: the range with its 1-sigma; depth and disparity. */
export function rangeParts(m: Figures): [string, string] {
  const digits = metreDigits(m.range_sigma_m);
  const floor = 10 ** -digits;
  const sigma = m.range_sigma_m < floor / 2 ? `< ${floor.toFixed(digits)}` : m.range_sigma_m.toFixed(digits);
  return [`${m.range_m.toFixed(digits)} m ± ${sigma} m`, `(Z ${m.z_m.toFixed(digits)} m, d ${m.disparity_px.toFixed(1)} px)`];
}

/** "2.41 m ± 0.03 m (Z 2.38 m, d 41.2 px)": the range, its 1-sigma, the depth and disparity. */
export function rangeLine(m: Figures): string {
  return rangeParts(m).join(" ");
}

/** "2.41 m": the range alone, as many decimals as its sigma allows (beside a marker). */
export function rangeShort(m: Figures): string {
  return `${m.range_m.toFixed(metreDigits(m.range_sigma_m))} m`;
}

/** The window's support in words; `doubt` when fewer than half its pixels matched. */
export function supportLine(m: Pick<MeasurementPublic, "valid_count" | "valid_fraction" | "window" | "low_support">): {
  text: string;
  doubt: boolean;
} {
  const total = m.valid_fraction > 0 ? Math.round(m.valid_count / m.valid_fraction) : m.window * m.window;
  if (m.low_support) {
    return {
      text: `Low support: only ${m.valid_count} of ${total} pixels around the point matched (an edge, an occlusion or no texture): doubt this range`,
      doubt: true,
    };
  }
  return { text: `${m.valid_count} of ${total} pixels around the point matched`, doubt: false };
}

/** A refused measurement in words: the server's line, put plainly for the usual 422s. */
export function refusalLine(status: number, line: string): string {
  if (status === 422 && line.includes("no valid disparity")) {
    return "No range here: nothing matched around this point (no texture, hidden from the right camera, or outside the working range)";
  }
  if (status === 422 && line.includes("black border")) return "No range here: no camera pixel maps to this point (the black border)";
  if (status === 422 && line.includes("outside")) return "No range here: the point is outside the image";
  return line;
}

/** One click and what came of it. */
export interface Reading {
  /** 1, 2, 3 ... in the order taken (the marker's number). */
  n: number;
  target: Target;
  /** The pixel measured, of the frame named by `frame`. */
  pixel: Point;
  frame: "raw" | "rectified";
  /** Local time it was taken (ms since the epoch). */
  at: number;
  state: "pending" | "done" | "refused";
  result?: MeasurementPublic;
  /** The refusal in words (state "refused"). */
  error?: string;
}

/** The last `keep` readings, newest first. */
export class ReadingLog {
  private items: Reading[] = [];
  private next = 1;

  constructor(readonly keep = 5) {}

  /** A new pending reading (the oldest beyond `keep` is dropped). */
  add(target: Target, pixel: Point, frame: Reading["frame"], at: number): Reading {
    const reading: Reading = { n: this.next++, target, pixel, frame, at, state: "pending" };
    this.items = [reading, ...this.items].slice(0, this.keep);
    return reading;
  }

  /** Record the answer of reading `n` (ignored when it has left the log). */
  settle(n: number, answer: { result: MeasurementPublic } | { error: string }): Reading | null {
    const reading = this.items.find((r) => r.n === n);
    if (!reading) return null;
    if ("result" in answer) Object.assign(reading, { state: "done", result: answer.result });
    else Object.assign(reading, { state: "refused", error: answer.error });
    return reading;
  }

  list(): readonly Reading[] {
    return this.items;
  }

  clear(): void {
    this.items = [];
  }
}
