import { describe, expect, it } from "vitest";
import { backoffMs, LinkMonitor, stateLabel } from "./link";

describe("LinkMonitor", () => {
  it("is offline until the socket opens", () => {
    const link = new LinkMonitor(3000);
    expect(link.state(0)).toBe("offline");
    expect(link.ageMs(0)).toBe(Infinity);
  });

  it("goes connected -> stale after a quiet period -> connected on a message", () => {
    const link = new LinkMonitor(3000);
    link.opened(1000);
    expect(link.state(1000)).toBe("connected");
    expect(link.state(4000)).toBe("connected"); // exactly the limit: still connected
    expect(link.state(4001)).toBe("stale");
    link.message(4500);
    expect(link.state(4600)).toBe("connected");
    expect(link.ageMs(4600)).toBe(100);
  });

  it("goes offline when closed, whatever came before, and back on a new opening", () => {
    const link = new LinkMonitor(3000);
    link.opened(0);
    link.message(10);
    link.closed();
    expect(link.state(20)).toBe("offline");
    link.opened(5000);
    expect(link.state(5001)).toBe("connected");
  });

  it("never goes back in time on a late message stamp", () => {
    const link = new LinkMonitor(1000);
    link.opened(0);
    link.message(900);
    link.message(100);
    expect(link.state(1800)).toBe("connected");
  });
});

describe("backoff and labels", () => {
  it("doubles from half a second up to the cap", () => {
    expect([0, 1, 2, 3, 4, 5, 10].map((n) => backoffMs(n))).toEqual([500, 1000, 2000, 4000, 8000, 8000, 8000]);
    expect(backoffMs(3, 3000)).toBe(3000);
    expect(backoffMs(-1)).toBe(500);
  });

  it("says how long a stale link has been quiet", () => {
    expect(stateLabel("connected", 10)).toBe("connected");
    expect(stateLabel("stale", 4400)).toBe("stale: nothing for 4 s");
    expect(stateLabel("offline", Infinity)).toBe("offline: reconnecting");
  });
});
