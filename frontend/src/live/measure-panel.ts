// Click-for-range in the Live view: a click on the left (rectified) image or on the disparity
// asks `GET /api/live/measure` for that pixel (`frame=rectified` when the images are
// rectified), shows the range with its uncertainty, numbered markers on both images, and the
// last few readings. Any role may measure (reading changes nothing).
import { ApiError } from "../api/errors";
import type { ViewContext } from "../views/view";
import { h, replace, shownSize } from "../dom";
import { rangeLine, rangeParts, rangeShort, ReadingLog, refusalLine, supportLine, type Reading, type Target } from "./measure";
import { containedRect, cssToPixel, keepInside, labelLeft, pixelToCss, type Point } from "./pointer";

const KEEP = 5;

export interface MeasureTargets {
  /** The shown image and the element its markers are drawn in (same box), per target. */
  left: { img: HTMLImageElement; layer: HTMLElement };
  disparity: { img: HTMLImageElement; layer: HTMLElement };
}

export interface MeasurePanel {
  element: HTMLElement;
  /** The frame now shown: rectified (a calibration is in use) or raw. */
  setFrame: (rectified: boolean) => void;
  /** Redraw the markers (after a resize or a new frame). */
  redraw: () => void;
  stop: () => void;
}

function clock(at: number): string {
  return new Date(at).toLocaleTimeString([], { hour: "2-digit", minute: "2-digit", second: "2-digit", hour12: false });
}

function where(r: Reading): string {
  const image = r.target === "left" ? "left image" : "disparity";
  return `${image} (${r.pixel.x.toFixed(0)}, ${r.pixel.y.toFixed(0)})${r.frame === "raw" ? ", raw" : ""}`;
}

export function measurePanel(context: ViewContext, targets: MeasureTargets): MeasurePanel {
  const hint = h("p", { class: "muted measure-hint" }, "Waiting for frames: then click the left image or the disparity for the range there.");
  const range = h("p", { class: "measure-range", "data-testid": "live-measure-range", "aria-live": "polite" }, "–");
  const detail = h("p", { class: "measure-detail", "data-testid": "live-measure-detail" });
  const log = h("ol", { class: "measure-log", "data-testid": "live-measure-log" });
  const clear = h("button", { type: "button", class: "quiet", hidden: true }, "Clear");
  const element = h(
    "section",
    { class: "panel live-measure", "data-testid": "live-measure" },
    h("div", { class: "measure-title" }, h("h2", {}, "Range at a point"), clear),
    hint,
    range,
    detail,
    log,
  );

  const readings = new ReadingLog(KEEP);
  let rectified: boolean | null = null; // not known before the first frame
  let stopped = false;

  const render = () => {
    const list = readings.list();
    const current = list[0];
    clear.hidden = list.length === 0;
    range.className = "measure-range";
    if (!current) {
      replace(range, "–");
      replace(detail);
    } else if (current.state === "pending") {
      range.classList.add("pending");
      replace(range, `measuring ${where(current)}…`);
      replace(detail);
    } else if (current.state === "refused") {
      range.classList.add("refused");
      replace(range, current.error ?? "refused");
      replace(detail, `#${current.n} · ${where(current)} · ${clock(current.at)}`);
    } else if (current.result) {
      const support = supportLine(current.result);
      if (support.doubt) range.classList.add("doubt");
      const [main, figures] = rangeParts(current.result);
      replace(range, h("span", { class: "range-main" }, main), " ", h("span", { class: "range-figures" }, figures));
      replace(
        detail,
        h("span", { class: support.doubt ? "doubt" : "" }, support.text),
        h("br"),
        `#${current.n} · ${where(current)} · pair ${current.result.seq} · ${clock(current.at)}`,
      );
    }
    replace(
      log,
      ...list.slice(1).map((r) =>
        h(
          "li",
          { class: r.state, "data-n": r.n },
          h("span", { class: "measure-n" }, `#${r.n}`),
          ` ${where(r)}: `,
          r.state === "done" && r.result ? rangeLine(r.result) : r.state === "pending" ? "measuring…" : (r.error ?? ""),
        ),
      ),
    );
    range.dataset.n = current ? String(current.n) : "";
    range.dataset.state = current?.state ?? "";
    range.dataset.pixel = current ? `${current.pixel.x},${current.pixel.y}` : "";
    range.dataset.frame = current?.frame ?? "";
    range.dataset.rangeM = current?.result ? String(current.result.range_m) : "";
    redraw();
  };

  const redraw = () => {
    for (const name of ["left", "disparity"] as const) {
      const { img, layer } = targets[name];
      const box = { width: img.clientWidth, height: img.clientHeight };
      const natural = shownSize(img);
      const placed: { at: Point; marker: HTMLElement; label: HTMLElement | null }[] = [];
      for (const [i, r] of readings.list().entries()) {
        const at = pixelToCss(r.pixel, box, natural);
        if (!at) continue;
        const marker = h("span", { class: `marker ${r.state}${i === 0 ? " newest" : ""}`, title: `#${r.n}` }, String(r.n));
        // the newest range beside its marker, read at a glance where the eye already is
        const label = i === 0 && r.result ? h("span", { class: "marker-label" }, rangeShort(r.result)) : null;
        placed.push({ at, marker, label });
      }
      replace(layer, ...placed.flatMap((p) => (p.label ? [p.marker, p.label] : [p.marker])));
      // placed once drawn (their sizes known): whole inside the image, even for a click at its edge
      const rect = containedRect(box, natural);
      for (const { at, marker, label } of placed) {
        const size = { width: marker.offsetWidth, height: marker.offsetHeight };
        const centre = keepInside(at, size, rect);
        marker.style.left = `${centre.x}px`;
        marker.style.top = `${centre.y}px`;
        if (!label) continue;
        const gap = size.width / 2 + 6;
        const y = keepInside(centre, { width: 0, height: label.offsetHeight }, rect).y;
        label.style.left = `${labelLeft(centre.x, label.offsetWidth, gap, rect)}px`;
        label.style.top = `${y}px`;
      }
    }
  };

  const measure = (target: Target, event: MouseEvent) => {
    const { img } = targets[target];
    const box = img.getBoundingClientRect();
    const pixel = cssToPixel(
      { x: event.clientX - box.left, y: event.clientY - box.top },
      { width: box.width, height: box.height },
      shownSize(img),
    );
    if (!pixel) return; // the letterbox, or no image yet
    const rounded = { x: Math.round(pixel.x * 10) / 10, y: Math.round(pixel.y * 10) / 10 };
    const frame = rectified === false ? "raw" : "rectified";
    const reading = readings.add(target, rounded, frame, Date.now());
    render();
    context.api
      .get("/api/live/measure", { query: { x: rounded.x, y: rounded.y, frame } })
      .then((result) => readings.settle(reading.n, { result }))
      .catch((e: unknown) => {
        const error = e instanceof ApiError ? refusalLine(e.status, e.message) : String(e);
        readings.settle(reading.n, { error });
      })
      .finally(() => {
        if (!stopped) render();
      });
  };

  const listeners = (["left", "disparity"] as const).map((target) => {
    const listener = (event: MouseEvent) => measure(target, event);
    targets[target].img.addEventListener("click", listener);
    targets[target].img.classList.add("measurable");
    return () => targets[target].img.removeEventListener("click", listener);
  });
  clear.addEventListener("click", () => {
    readings.clear();
    render();
  });
  window.addEventListener("resize", redraw);

  return {
    element,
    setFrame: (value) => {
      if (value === rectified) return;
      rectified = value;
      replace(
        hint,
        value
          ? "Click the left image or the disparity for the range there."
          : "No calibration in use: the images are raw, and a range needs a calibration.",
      );
    },
    redraw,
    stop: () => {
      stopped = true;
      for (const remove of listeners) remove();
      window.removeEventListener("resize", redraw);
    },
  };
}
