import { describe, expect, it } from "vitest";
import type { ViewerPublic } from "../api/types";
import { viewerPlace } from "./viewer";

const running: ViewerPublic = {
  enabled: true, running: true, port: 8080, url: "http://127.0.0.1:8080/", detail: "viser 1.1.1 on 127.0.0.1:8080",
};

describe("viewerPlace", () => {
  it("uses the page's host with the viewer's port, not the service's own address", () => {
    expect(viewerPlace(running, "http://rig-7.local:8000/#/live")).toEqual({ url: "http://rig-7.local:8080/" });
    expect(viewerPlace(running, "http://192.168.1.20:8000/?x=1#/live")).toEqual({ url: "http://192.168.1.20:8080/" });
    expect(viewerPlace({ ...running, port: 43121 }, "http://[::1]:8000/")).toEqual({ url: "http://[::1]:43121/" });
  });

  it("says why it is off, with the health's reason", () => {
    const busy = "port 8080 on 127.0.0.1 is in use: the 3D viewer is off (set VERGECAL_VIEWER_PORT to a free port)";
    expect(viewerPlace({ ...running, running: false, url: null, detail: busy }, "http://h:8000/")).toEqual({
      off: "3D view off: port 8080 on 127.0.0.1 is in use (set VERGECAL_VIEWER_PORT to a free port)",
    });
    const disabled = { ...running, enabled: false, running: false, url: null, detail: "off (VERGECAL_VIEWER=false)" };
    expect(viewerPlace(disabled, "http://h/")).toEqual({ off: "3D view off: switched off (VERGECAL_VIEWER=false)" });
    expect(viewerPlace(null, "http://h/")).toEqual({ off: "3D view off: the service runs no 3D viewer" });
  });
});
