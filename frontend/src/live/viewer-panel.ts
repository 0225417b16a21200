// The 3D point cloud in the Live view: the service's viser viewer (docs/viewer.md) in an iframe
// on this page's host and the viewer's port, or why it is off (`GET /api/health`'s `viewer`).
// Shown on request and remembered in this browser: the viewer draws with WebGL all the time,
// which a phone or a busy laptop should not pay for unasked.
import { ApiError } from "../api/errors";
import { h, replace } from "../dom";
import type { ViewContext } from "../views/view";
import { viewerPlace, type ViewerPlace } from "./viewer";

const REMEMBER = "vergecal.live.viewer";
const RECHECK_MS = 15_000;

function remembered(): boolean {
  try {
    return localStorage.getItem(REMEMBER) === "shown";
  } catch {
    return false;
  }
}

function remember(shown: boolean): void {
  try {
    localStorage.setItem(REMEMBER, shown ? "shown" : "hidden");
  } catch {
    // private mode: not remembered
  }
}

export function viewerPanel(context: ViewContext): { element: HTMLElement; start: () => void; stop: () => void } {
  const state = h("p", { class: "viewer-state", "data-testid": "live-viewer-state" }, "checking the 3D viewer…");
  const toggle = h("button", { type: "button", class: "quiet", "data-testid": "live-viewer-toggle", hidden: true }, "Show here");
  const open = h(
    "a",
    { class: "viewer-open", target: "_blank", rel: "noopener", "data-testid": "live-viewer-open", hidden: true },
    "Open full screen ↗",
  );
  const holder = h("div", { class: "viewer-holder" });
  const element = h(
    "section",
    { class: "panel live-viewer", "data-testid": "live-viewer" },
    h("div", { class: "viewer-title" }, h("h2", {}, "3D point cloud"), toggle, open),
    state,
    holder,
  );

  let place: ViewerPlace | null = null;
  let shown = remembered();
  let timer: ReturnType<typeof setTimeout> | undefined;
  let stopped = false;

  const render = () => {
    if (!place || "off" in place) {
      element.dataset.state = "off";
      state.className = "viewer-state off";
      replace(state, place ? place.off : "checking the 3D viewer…");
      toggle.hidden = true;
      open.hidden = true;
      replace(holder);
      return;
    }
    element.dataset.state = shown ? "shown" : "hidden";
    state.className = "viewer-state";
    open.hidden = false;
    open.href = place.url;
    toggle.hidden = false;
    toggle.textContent = shown ? "Hide" : "Show here";
    toggle.setAttribute("aria-pressed", String(shown));
    replace(
      state,
      shown
        ? "Drag to turn, scroll to zoom; left camera frame, metres."
        : "The live cloud and the two cameras (viser). Show it here, or open it full screen.",
    );
    const frame = holder.querySelector("iframe");
    if (!shown) {
      replace(holder);
    } else if (!frame || frame.src !== place.url) {
      replace(
        holder,
        h("iframe", { src: place.url, title: "3D point cloud (viser)", "data-testid": "live-viewer-frame" }),
      );
    }
  };

  const check = () => {
    context.api
      .get("/api/health")
      .then((health) => {
        place = viewerPlace(health.viewer, location.href);
      })
      .catch((e: unknown) => {
        place = { off: `3D view off: cannot read the service's health (${e instanceof ApiError ? e.message : String(e)})` };
      })
      .finally(() => {
        if (stopped) return;
        render();
        if (place && "off" in place) timer = setTimeout(check, RECHECK_MS); // a restarted service
      });
  };

  toggle.addEventListener("click", () => {
    shown = !shown;
    remember(shown);
    render();
  });

  return {
    element,
    start: check,
    stop: () => {
      stopped = true;
      clearTimeout(timer);
      replace(holder); // closes the viewer's socket
    },
  };
}
