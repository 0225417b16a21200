import { describe, expect, it } from "vitest";
import { partLabel, shutdownLine } from "./health";

const latched =
  "firmware simulator on /dev/pts/3: SHUTDOWN latched by cpu_critical at 04:31 UTC: motors off until the controller resets; restart the service (reopening the port resets it) or power-cycle the controller";

describe("a part of the health in the top bar", () => {
  it("says ok, fault, or a latched shutdown", () => {
    expect(partLabel("cameras", { ok: true, detail: "sim://" })).toEqual({ text: "cameras ok", ok: true });
    expect(partLabel("controller", { ok: false, detail: "/dev/ttyUSB0: not connected" })).toEqual({ text: "controller fault", ok: false });
    expect(partLabel("controller", { ok: false, detail: latched })).toEqual({ text: "controller SHUTDOWN latched", ok: false });
  });
  it("takes the shutdown's sentence out of the detail", () => {
    expect(shutdownLine(latched)).toMatch(/^SHUTDOWN latched by cpu_critical at 04:31 UTC: .* power-cycle the controller$/);
    expect(shutdownLine("/dev/ttyUSB0")).toBeNull();
  });
});
