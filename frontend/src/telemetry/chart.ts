// One uPlot chart of some channels with the alarm thresholds drawn as dashed, labelled lines.
// The time axis is in local time (uPlot's default); a null reading leaves a gap.
import uPlot from "uplot";
import "uplot/dist/uPlot.min.css";
import { h } from "../dom";
import { yRange, type Channel, type Columns, type Threshold } from "./data";

const LEVEL_COLOUR = { warning: "#e3a21a", critical: "#f0483e" } as const;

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
    ctx.textAlign = "right";
    for (const t of lines) {
      const y = Math.round(u.valToPos(t.value, "y", true));
      if (y < top || y > top + height) continue;
      ctx.strokeStyle = LEVEL_COLOUR[t.level];
      ctx.fillStyle = LEVEL_COLOUR[t.level];
      ctx.lineWidth = 2 * devicePixelRatio;
      ctx.setLineDash([8 * devicePixelRatio, 6 * devicePixelRatio]);
      ctx.beginPath();
      ctx.moveTo(left, y);
      ctx.lineTo(left + width, y);
      ctx.stroke();
      ctx.fillText(t.label, left + width - 6 * devicePixelRatio, y - 4 * devicePixelRatio);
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
      axes: [axis, { ...axis, label: unit, labelFont: "bold 14px system-ui, sans-serif", size: 60 }],
      series: [
        { label: "time" },
        ...channels.map((c) => ({
          label: c.label,
          stroke: c.colour,
          width: 2,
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
