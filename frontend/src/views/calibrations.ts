import { placeholder } from "./placeholder";

export const calibrationsView = placeholder(
  "calibrations",
  "Calibrations",
  "Will hold the versions per rig (list and lineage), filters, the diff of two versions, " +
    "approve / activate / roll back / retire for lab staff, exports and import.",
);
