// The views in the order of the navigation bar.
import { calibrateView } from "./calibrate";
import { calibrationsView } from "./calibrations";
import { divesView } from "./dives";
import { liveView } from "./live";
import { rigView } from "./rig";
import { telemetryView } from "./telemetry";
import { usersView } from "./users";
import type { View } from "./view";

export const VIEWS: readonly View[] = [liveView, rigView, calibrateView, calibrationsView, telemetryView, divesView, usersView];

/** The view of a location hash (`#/rig`), the first one when it names none. */
export function viewOf(hash: string): View {
  const id = hash.replace(/^#\/?/, "").split(/[/?]/)[0];
  return VIEWS.find((v) => v.id === id) ?? (VIEWS[0] as View);
}
