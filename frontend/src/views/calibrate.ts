import { placeholder } from "./placeholder";

export const calibrateView = placeholder(
  "calibrate",
  "Calibrate",
  "Will hold the wizard: board and medium, capture with the corner overlay and coverage bars, " +
    "the job's progress, the results (per-view errors, rectified preview, uncertainty) and " +
    "saving a draft version.",
);
