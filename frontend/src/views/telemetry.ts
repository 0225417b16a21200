import { placeholder } from "./placeholder";

export const telemetryView = placeholder(
  "telemetry",
  "Telemetry",
  "Will hold live uPlot charts of the canister temperatures and humidity with their thresholds, " +
    "the alarms with acknowledge, and history by time range. The top bar counts active alarms now.",
);
