import { placeholder } from "./placeholder";

export const divesView = placeholder(
  "dives",
  "Dives",
  "Will hold starting and stopping a dive, notes and events, a timeline and the CSV export.",
);
