import { describe, expect, it } from "vitest";
import { may } from "./roles";

describe("may", () => {
  it("follows the service's policy table", () => {
    expect(may("support", "rig.stop")).toBe(false);
    expect(may("support", "live.settings")).toBe(false);
    expect(may("lab", "rig.stop")).toBe(true);
    expect(may("lab", "rig.move")).toBe(false);
    expect(may("lab", "versions.manage")).toBe(true);
    expect(may("operator", "versions.manage")).toBe(false);
    expect(may("lab", "versions.backup")).toBe(false);
    expect(may("admin", "versions.backup")).toBe(true);
    expect(may("operator", "live.settings")).toBe(true);
    expect(may("admin", "users")).toBe(true);
    expect(may("lab", "users")).toBe(false);
    for (const role of ["operator", "lab", "support", "admin"] as const) expect(may(role, "password")).toBe(true);
    expect(may(null, "rig.stop")).toBe(false);
  });
});
