import { describe, expect, it } from "vitest";

import { parseTelemetry } from "./socket";

describe("parseTelemetry", () => {
  it("reads a message and refuses what is not JSON", () => {
    expect(parseTelemetry('{"type": "sample", "sample": {"cpu_c": 41.5}}')).toEqual({ type: "sample", sample: { cpu_c: 41.5 } });
    expect(parseTelemetry("not json {")).toBeNull();
  });
});
