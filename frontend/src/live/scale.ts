// The colour scale of the disparity image: OpenCV's turbo map (what backend/live/colour.py
// uses) from the search's smallest disparity (far, position 0) to its largest (near, 1), with
// the depth of each tick in metres.
import type { ScalePublic } from "../api/types";
import { h, replace } from "../dom";

/** cv2.COLORMAP_TURBO sampled at 0, 0.1, ..., 1 (cv2.applyColorMap of 0..255). */
export const TURBO_STOPS = [
  "#30123b", "#4559cb", "#3e9bfe", "#19d5cd", "#46f884", "#a1fd3d",
  "#e1dd37", "#fea732", "#f05b12", "#c52603", "#7a0403",
];

export const TURBO_GRADIENT = `linear-gradient(to right, ${TURBO_STOPS.map(
  (c, i) => `${c} ${i * 10}%`,
).join(", ")})`;

/** A tick's label: its depth (metres), or its disparity when the depth is unknown. */
export function tickLabel(tick: { disparity_px: number; z_m?: number | null }): string {
  const z = tick.z_m;
  if (z === null || z === undefined || !Number.isFinite(z)) return `${tick.disparity_px.toFixed(0)} px`;
  return z >= 10 ? `${z.toFixed(0)} m` : `${z.toFixed(1)} m`;
}

/** Fill `root` with the bar and its ticks (or a note when there is no scale). */
export function renderScale(root: HTMLElement, scale: ScalePublic | null | undefined): void {
  if (!scale) {
    replace(root, h("p", { class: "muted" }, "no disparity scale (no calibration in use)"));
    return;
  }
  const ticks = h("div", { class: "scale-ticks" });
  for (const tick of scale.ticks) {
    const position = Math.min(1, Math.max(0, tick.position));
    ticks.append(h("span", { style: `left: ${(position * 100).toFixed(1)}%` }, tickLabel(tick)));
  }
  replace(
    root,
    h("div", { class: "scale-bar", style: `background: ${TURBO_GRADIENT}` }),
    ticks,
    h(
      "p",
      { class: "muted scale-note" },
      `far ← depth → near · disparity ${scale.min_px.toFixed(0)}–${scale.max_px.toFixed(0)} px · black: no match`,
    ),
  );
}
