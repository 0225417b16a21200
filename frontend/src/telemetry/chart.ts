// One uPlot chart of some channels with the alarm thresholds drawn as dashed, labelled lines.
// The time axis is in local time (uPlot's default); a null reading leaves a gap.
import uPlot from "uplot";
import "uplot/dist/uPlot.min.css";
import { h } from "../dom";
import { yRange, type Channel, type Columns, type Threshold } from "./data";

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
  setData: (columns: Columns) => void;
  setThresholds: (lines: Threshold[]) => void;
  resize: () => void;
  destroy: () => void;
}

export function chart(testId: string, title: string, unit: string, channels: readonly Channel[]): Chart {
  const holder = h("div", { class: "tel-plot" });
  const element = h("figure", { class: "tel-chart panel", "data-testid": testId, "data-points": 0 }, h("h2", {}, title), holder);
  let lines: Threshold[] = [];
  let data: Columns = [[], ...channels.map(() => [])];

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
        y: { range: (u) => yRange(u.data.slice(1) as (number | null)[][], lines) },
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
      hooks: { draw: [drawThresholds] },
    },
    data as uPlot.AlignedData,
    holder,
  );

  return {
    element,
    setData: (columns) => {
      data = columns;
      element.dataset.points = String(columns[0].length);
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
