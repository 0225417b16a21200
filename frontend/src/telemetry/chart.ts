// One uPlot chart of some channels with the alarm thresholds drawn as dashed, labelled lines, and
// for stored history each bucket's min-max as a light band under its mean line. The time axis is
// in local time (uPlot's default); a null reading leaves a gap.
import uPlot from "uplot";
import "uplot/dist/uPlot.min.css";
import { h } from "../dom";
import { bandRuns, yRange, type Bands, type Channel, type Columns, type Threshold } from "./data";

const LEVEL_COLOUR = { warning: "#e3a21a", critical: "#f0483e" } as const;

/** A tick of the time axis in local time, 24 h: "14:05", "14:05:30" when ticks are under a
 * minute apart, "15 Dec 14:00" when hours apart (a range over a day). */
export function clock(t: number, incrS: number): string {
  const d = new Date(t * 1000);
  const time = d.toLocaleTimeString([], { hour: "2-digit", minute: "2-digit", second: incrS < 60 ? "2-digit" : undefined, hour12: false });
  return incrS >= 3 * 3600 ? `${d.toLocaleDateString([], { day: "numeric", month: "short" })} ${time}` : time;
}

export interface Chart {
  element: HTMLElement;
  /** The lines (means, or live readings) and, for history, each bucket's min-max band. */
  setData: (columns: Columns, bands?: Bands | null) => void;
  setThresholds: (lines: Threshold[]) => void;
  resize: () => void;
  destroy: () => void;
}

export function chart(testId: string, title: string, unit: string, channels: readonly Channel[]): Chart {
  const holder = h("div", { class: "tel-plot" });
  const element = h("figure", { class: "tel-chart panel", "data-testid": testId, "data-points": 0 }, h("h2", {}, title), holder);
  let lines: Threshold[] = [];
  let data: Columns = [[], ...channels.map(() => [])];
  let bands: Bands | null = null;

  /** Each channel's band, filled in its colour, light, under the lines (the `drawAxes` hook
   * runs after the axes and before the series). */
  const drawBands = (u: uPlot) => {
    if (!bands) return;
    const { ctx } = u;
    const { left, top, width, height } = u.bbox;
    ctx.save();
    ctx.beginPath();
    ctx.rect(left, top, width, height);
    ctx.clip();
    const barPx = 2 * devicePixelRatio;
    channels.forEach((c, i) => {
      const runs = bandRuns(data[0], bands?.min[i] ?? [], bands?.max[i] ?? []);
      ctx.fillStyle = `${c.colour}40`;
      for (const run of runs) {
        const x = (t: number) => u.valToPos(t, "x", true);
        const y = (v: number) => u.valToPos(v, "y", true);
        ctx.beginPath();
        if (run.length === 1) {
          const [t, lo, hi] = run[0] as [number, number, number];
          ctx.rect(x(t) - barPx, y(hi), 2 * barPx, Math.max(1, y(lo) - y(hi)));
        } else {
          run.forEach(([t, , hi], k) => (k ? ctx.lineTo(x(t), y(hi)) : ctx.moveTo(x(t), y(hi))));
          for (let k = run.length - 1; k >= 0; k--) {
            const [t, lo] = run[k] as [number, number, number];
            ctx.lineTo(x(t), y(lo));
          }
          ctx.closePath();
        }
        ctx.fill();
      }
    });
    ctx.restore();
  };

  const drawThresholds = (u: uPlot) => {
    const { ctx } = u;
    const { left, width, top, height } = u.bbox;
    ctx.save();
    ctx.font = `${Math.round(13 * devicePixelRatio)}px system-ui, sans-serif`;
    const px = devicePixelRatio;
    const placed = { right: -Infinity, left: -Infinity }; // y of the last label on each side
    const sorted = lines
      .map((t) => ({ t, y: Math.round(u.valToPos(t.value, "y", true)) }))
      .filter(({ y }) => y >= top && y <= top + height)
      .sort((a, b) => a.y - b.y);
    for (const { t, y } of sorted) {
      ctx.strokeStyle = LEVEL_COLOUR[t.level];
      ctx.lineWidth = 2 * px;
      ctx.setLineDash([8 * px, 6 * px]);
      ctx.beginPath();
      ctx.moveTo(left, y);
      ctx.lineTo(left + width, y);
      ctx.stroke();
      // labels on the right; one too close to the previous goes to the left
      const side = y - placed.right >= 17 * px ? "right" : y - placed.left >= 17 * px ? "left" : "right";
      placed[side] = y;
      const w = ctx.measureText(t.label).width;
      const x = side === "right" ? left + width - w - 6 * px : left + 6 * px;
      ctx.fillStyle = "rgba(21, 31, 41, 0.85)";
      ctx.fillRect(x - 3 * px, y - 16 * px, w + 6 * px, 15 * px);
      ctx.fillStyle = LEVEL_COLOUR[t.level];
      ctx.textAlign = "left";
      ctx.fillText(t.label, x, y - 4 * px);
    }
    ctx.restore();
  };

  const size = () => ({ width: Math.max(280, holder.clientWidth || 600), height: innerWidth < 900 ? 220 : 260 });
  const axis = { stroke: "#a9b8c6", grid: { stroke: "#2b3a48", width: 1 }, ticks: { stroke: "#2b3a48", width: 1 }, font: "14px system-ui, sans-serif" };
  const plot = new uPlot(
    {
      ...size(),
      scales: {
        x: { time: true },
        y: { range: (u) => yRange([...(u.data.slice(1) as (number | null)[][]), ...(bands ? [...bands.min, ...bands.max] : [])], lines) },
      },
      axes: [{ ...axis, space: 90, values: (_u: uPlot, splits: number[], _i: number, _space: number, incr: number) => splits.map((s) => clock(s, incr)) }, { ...axis, label: unit, labelFont: "bold 14px system-ui, sans-serif", size: 60 }],
      series: [
        { label: "time" },
        ...channels.map((c) => ({
          label: c.label,
          stroke: c.colour,
          width: 2,
          points: { show: false },
          value: (_u: uPlot, v: number | null) => (v === null || v === undefined ? "–" : `${v.toFixed(1)} ${c.unit}`),
        })),
      ],
      legend: { live: true },
      hooks: { drawAxes: [drawBands], draw: [drawThresholds] },
    },
    data as uPlot.AlignedData,
    holder,
  );

  return {
    element,
    setData: (columns, next = null) => {
      data = columns;
      bands = next;
      element.dataset.points = String(columns[0].length);
      element.dataset.bands = String(next ? next.min.reduce((n, column) => n + column.filter((v) => v !== null).length, 0) : 0);
      plot.setData(columns as uPlot.AlignedData);
    },
    setThresholds: (next) => {
      lines = next;
      plot.setData(data as uPlot.AlignedData);
    },
    resize: () => plot.setSize(size()),
    destroy: () => plot.destroy(),
  };
}
