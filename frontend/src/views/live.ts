// Live: the left and right images (rectified when a calibration is in use, with optional
// epipolar lines), the colourised disparity with its depth scale, the figures of the pipeline
// (fps, stage times, dropped pairs, skew) from `WS /api/ws/live` (docs/live.md); a click on the
// left image or the disparity for the range there; the 3D point cloud (viser, docs/viewer.md).
import { stateLabel, type LinkState } from "../api/link";
import { LiveSocket } from "../api/socket";
import type { LiveFrameHeader, LiveImageName } from "../api/types";
import { fmt, h, replace } from "../dom";
import { FrameAssembler, parseImage, parseLiveText, RateMeter, type LiveFrame } from "../live/frames";
import { measurePanel } from "../live/measure-panel";
import { renderScale } from "../live/scale";
import { settingsPanel } from "../live/settings-panel";
import { viewerPanel } from "../live/viewer-panel";
import "../live/live.css";
import type { View } from "./view";

const STAGES = ["calibration", "rectify", "enhance", "disparity", "colour", "range", "cloud"];
const EPIPOLAR_LINES = 12;

interface Figure {
  element: HTMLElement;
  img: HTMLImageElement;
  /** Over the image, the same box: the measurement markers. */
  layer: HTMLElement;
  caption: HTMLElement;
}

function figure(name: LiveImageName, caption: string): Figure {
  const img = h("img", { alt: `${name} image`, "data-testid": `live-${name}` });
  const layer = h("div", { class: "live-markers", "data-testid": `live-${name}-markers` });
  const captionElement = h("figcaption", {}, caption);
  const frame = h("div", { class: "live-frame" }, img, layer);
  return { element: h("figure", { class: `live-image live-${name}` }, frame, captionElement), img, layer, caption: captionElement };
}

function stat(label: string, testid: string): { element: HTMLElement; value: HTMLElement } {
  const value = h("span", { class: "stat-value", "data-testid": testid }, "–");
  return { element: h("div", { class: "stat" }, h("span", { class: "stat-label" }, label), value), value };
}

export const liveView: View = {
  id: "live",
  title: "Live",
  mount(root, context) {
    const left = figure("left", "left camera");
    const right = figure("right", "right camera");
    const disparity = figure("disparity", "disparity (far blue → near red)");
    const scale = h("div", { class: "scale", "data-testid": "live-scale" });
    disparity.element.append(scale);

    const streamState = h("span", { class: "pill offline", "data-testid": "live-stream-state" }, "offline");
    const calibration = h("span", { class: "live-calibration", "data-testid": "live-calibration" }, "waiting for the first frame…");
    const warnings = h("div", { class: "warnings", "data-testid": "live-warnings" });

    const shownFps = stat("shown fps", "live-fps");
    const pipelineFps = stat("pipeline fps", "live-pipeline-fps");
    const dropped = stat("dropped pairs", "live-dropped");
    const skew = stat("L−R skew", "live-skew");
    const total = stat("processing", "live-total");
    const missed = stat("missed here", "live-missed");
    const stageRows = h("tbody", {});
    const stageTable = h("table", { class: "stages" }, h("caption", {}, "time per stage of the last pair, ms"), stageRows);
    const frameLine = h("p", { class: "muted", "data-testid": "live-frame-line" }, "");

    const lines = h("input", { type: "checkbox", name: "epipolar" });
    const viewOptions = h("label", { class: "check" }, lines, `epipolar lines (${EPIPOLAR_LINES} rows)`);

    const settings = settingsPanel(context);
    const measure = measurePanel(context, { left, disparity });
    const viewer = viewerPanel(context);
    const side = h(
      "div",
      { class: "live-panels" },
      h(
        "section",
        { class: "panel" },
        h("h2", {}, "Pipeline"),
        h("div", { class: "stats" }, shownFps.element, pipelineFps.element, total.element, dropped.element, skew.element, missed.element),
        frameLine,
        viewOptions,
      ),
      h("section", { class: "panel" }, h("h2", {}, "Stages"), stageTable),
      settings.element,
    );
    const view = h(
      "div",
      { class: "live", "data-testid": "view-live" },
      h(
        "div",
        { class: "live-main" },
        h("div", { class: "live-head" }, h("span", { class: "muted" }, "stream"), streamState, calibration),
        warnings,
        h("div", { class: "live-images" }, left.element, right.element, disparity.element),
      ),
      h("div", { class: "live-tools" }, measure.element, viewer.element),
      side,
    );
    root.append(view);

    const images = { left: left.img, right: right.img, disparity: disparity.img };
    const urls: Partial<Record<LiveImageName, string>> = {};
    const meter = new RateMeter(5000);
    const assembler = new FrameAssembler();
    let last: LiveFrameHeader | null = null;

    const show = (frame: LiveFrame) => {
      const decoded: Promise<void>[] = [];
      for (const name of frame.header.images) {
        const bytes = frame.images[name];
        if (!bytes) continue;
        const url = URL.createObjectURL(new Blob([bytes as BlobPart], { type: "image/jpeg" }));
        const img = images[name];
        const old = urls[name];
        img.src = url;
        urls[name] = url;
        decoded.push(img.decode().catch(() => undefined).finally(() => old && URL.revokeObjectURL(old)));
      }
      last = frame.header;
      renderHeader(frame.header);
      void Promise.all(decoded).then(() => {
        measure.redraw(); // the first image sets the size the markers are placed by
        meter.tick(performance.now());
        // for the e2e benchmark: frames shown here against the pipeline's result index
        view.dataset.shown = String(meter.count);
        view.dataset.index = String(frame.header.index);
        socket.send("ack"); // ready for the next frame (ack=true: never more than one behind)
      });
    };

    const renderHeader = (header: LiveFrameHeader) => {
      const cal = header.calibration;
      const rect = header.rectified ? "rectified" : "raw";
      left.caption.textContent = `left camera (${rect})`;
      right.caption.textContent = `right camera (${rect})`;
      measure.setFrame(header.rectified);
      replace(
        calibration,
        cal.version_ids.length
          ? `calibration ${cal.key ?? ""} (${cal.how}, ${cal.medium}) · verge ${(header.verge_steps ?? []).join(" / ")}`
          : `no calibration: raw images · verge ${(header.verge_steps ?? []).join(" / ")}`,
      );
      const all = [...(header.error ? [`error: ${header.error}`] : []), ...header.warnings];
      replace(warnings, ...all.map((w) => h("p", { class: w.startsWith("error") ? "warning bad" : "warning" }, w)));
      pipelineFps.value.textContent = fmt(header.fps, 1);
      total.value.textContent = fmt(header.total_ms, 0, "ms");
      dropped.value.textContent = String(header.dropped);
      skew.value.textContent = fmt(header.skew_ms, 1, "ms");
      missed.value.textContent = String(header.client.missed);
      replace(
        stageRows,
        ...STAGES.filter((s) => header.stage_ms[s] !== undefined).map((s) =>
          h("tr", {}, h("td", {}, s), h("td", { class: "num" }, fmt(header.stage_ms[s], 1))),
        ),
      );
      renderScale(scale, header.scale);
      frameLine.textContent = `pair ${header.seq} · ${meter.count + 1} frames shown here` +
        (header.cloud_points !== null ? ` · cloud ${header.cloud_points} points` : "");
    };

    const setState = (state: LinkState) => {
      streamState.className = `pill ${state}`;
      streamState.textContent = stateLabel(state, socket.link.ageMs(Date.now()));
      if (state === "offline" && socket.lastClose) replace(calibration, socket.lastClose); // e.g. pipeline off
    };

    const socket = new LiveSocket({
      url: () =>
        context.api.socketUrl("/api/ws/live", { ack: true, lines: lines.checked ? EPIPOLAR_LINES : 0 }),
      staleAfterMs: 5000,
      finalCodes: [1008],
      onState: setState,
      onText: (text) => {
        const message = parseLiveText(text);
        if (message?.type === "frame") {
          const frame = assembler.addHeader(message);
          if (frame) show(frame);
        } else if (message?.type === "hello" && !last) {
          replace(calibration, message.status.detail);
        }
      },
      onBinary: (data) => {
        const part = parseImage(data);
        const frame = part ? assembler.addImage(part) : null;
        if (frame) show(frame);
      },
      onRefused: () => {
        void context.api.me().catch(() => undefined); // a dead token: back to the log-in
        replace(calibration, socket.lastClose || "the live stream refused the connection");
      },
    });
    lines.addEventListener("change", () => socket.reopen());

    const ticker = setInterval(() => {
      shownFps.value.textContent = fmt(meter.rate(performance.now()), 1);
      setState(socket.state());
    }, 500);
    socket.start();
    settings.load();
    viewer.start();

    return () => {
      clearInterval(ticker);
      socket.stop();
      measure.stop();
      viewer.stop();
      for (const url of Object.values(urls)) if (url) URL.revokeObjectURL(url);
    };
  },
};
