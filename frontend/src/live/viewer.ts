// Where the 3D viewer (viser, its own port: docs/viewer.md) is for this page: the host the page
// was loaded from and the viewer's port (never a fixed localhost: a laptop on the boat opens the
// dashboard by the rig's address), or why it is off, from `GET /api/health`'s `viewer`.
import type { ViewerPublic } from "../api/types";

export type ViewerPlace = { url: string } | { off: string };

/**
 * @param viewer `GET /api/health`'s `viewer` (null or missing: the service has none).
 * @param pageHref the page's own address (`location.href`).
 */
export function viewerPlace(viewer: ViewerPublic | null | undefined, pageHref: string): ViewerPlace {
  if (!viewer) return { off: "3D view off: the service runs no 3D viewer" };
  if (!viewer.enabled) {
    const why = viewer.detail.replace(/^off\b/, "switched off") || "switched off (VERGECAL_VIEWER=false)";
    return { off: `3D view off: ${why}` };
  }
  if (!viewer.running) {
    const why = viewer.detail.replace(/:? the 3D viewer is off\b/, "") || "the viewer is not running";
    return { off: `3D view off: ${why}` };
  }
  const url = new URL(pageHref);
  url.protocol = "http:"; // viser serves plain HTTP on its port
  url.port = String(viewer.port);
  url.pathname = "/";
  url.search = "";
  url.hash = "";
  url.username = "";
  url.password = "";
  return { url: url.href };
}
