import { placeholder } from "./placeholder";

export const rigView = placeholder(
  "rig",
  "Rig",
  "Will hold the verge slider (steps, negative converges), per-camera step buttons, home, " +
    "current angles and auto-verge to a distance. The STOP button in the top bar works now.",
);
