// Step 4 of the Calibrate wizard: the draft stereo version a job saved. RMS (and, after a
// "Calibrate again", the previous version's beside it), the per-view errors as bars that the
// operator marks to leave out (the rejected outliers and the views left out before are marked
// already), "Calibrate again without N views" (a new stereo job on the version's dataset with
// `exclude_views`, the version its parent; "hold k3 at 0" adds `fix_k3`, checked by itself when
// the version's warnings call its k3 wild), the rectified preview of one pair with the corners'
// row agreement, and the expected range error. docs/frontend.md "The Calibrate wizard".
import type { ApiClient } from "../api/client";
import type { components } from "../api/schema";
import { fmt, h, replace } from "../dom";
import { loadImage, message, say } from "./ui";
import { againBody, againState, barWidth, initialMarks, rangeAt, readResults, rowsLine, timeLeft, warningsText, wildK3, type Results } from "./logic";

type Job = components["schemas"]["JobPublic"];
type Version = Record<string, unknown> & { id: number; dataset?: number | null; rig?: string | null };

export interface ResultsContext {
  api: ApiClient;
  /** Run `fn` every `ms` until the step is left (the view's timers). */
  every: (fn: () => void, ms: number) => void;
  stopped: () => boolean;
  /** Back to the setup step. */
  restart: () => void;
}

interface Earlier {
  id: number;
  rms_px: number | null;
  used: number;
}

function usedCount(r: Results): number {
  return r.views.filter((v) => !v.rejected).length;
}

/** Fill `body` with the results of `job` (finished, with its version); `earlier`: the version it
 * calibrated again, shown beside it. */
export function showResults(body: HTMLElement, context: ResultsContext, job: Job, earlier: Earlier | null = null): void {
  const { api } = context;
  const id = job.result_version_id as number;
  const content = h("div", { class: "cal-results" }, "reading the version…");
  replace(
    body,
    h("h2", {}, "4 · Results"),
    h("p", { class: "big", "data-testid": "cal-version" }, `draft version ${id} saved (job ${job.id}) · `, h("a", { href: "#/calibrations" }, "see it in Calibrations")),
    content,
    h("div", { class: "cal-actions" }, h("button", { "data-control": "cal-new", onclick: () => context.restart() }, "New calibration")),
  );
  api
    .get("/api/versions/{version_id}", { params: { version_id: id } })
    .then((data) => {
      const version = data as Version;
      const r = readResults(version.metrics, version.parameters);
      replace(content, ...resultParts(body, context, job, version, r, earlier));
    })
    .catch((error) => replace(content, h("p", { class: "cal-line bad" }, message(error))));
}

function resultParts(body: HTMLElement, context: ResultsContext, job: Job, version: Version, r: Results, earlier: Earlier | null): Node[] {
  const tone = r.warnings.length ? "warn" : "ok";
  const rms = h(
    "div",
    { class: `cal-rms-box ${tone}` },
    h("span", { class: "muted" }, `version ${version.id}${r.excluded.length ? `, ${r.excluded.length} left out by hand` : ""}`),
    h("span", { class: `cal-rms ${tone}`, "data-testid": "cal-rms" }, fmt(r.rms_px, 3, "px")),
    h("span", { class: "cal-epi", "data-testid": "cal-epipolar" }, `epipolar ${fmt(r.epipolar_rms_px, 3, "px")} RMS`),
    h("span", { class: "muted" }, `${usedCount(r)} views used`),
  );
  const head: Node[] = [];
  if (r.warnings.length)
    head.push(
      h(
        "div",
        { class: "cal-warnings", "data-testid": "cal-warnings", role: "alert" },
        h("p", { class: "big" }, `⚠ ${warningsText(version.id, r.warnings).replace(/:.*$/, "")}: check before anyone approves it`),
        h("ul", {}, ...r.warnings.map((w) => h("li", {}, w))),
      ),
    );
  head.push(h("p", { class: "cal-rms-label" }, "RMS reprojection error · epipolar (rows of the rectified pairs)"));
  if (earlier) {
    const better = r.rms_px !== null && earlier.rms_px !== null && r.rms_px < earlier.rms_px;
    head.push(
      h(
        "div",
        { class: "cal-compare", "data-testid": "cal-compare" },
        rms,
        h("span", { class: `cal-arrow ${better ? "ok" : "warn"}` }, better ? "▼ lower than" : "▲ not lower than"),
        h("div", { class: "cal-rms-box before" }, h("span", { class: "muted" }, `before: version ${earlier.id}`), h("span", { class: "cal-rms", "data-testid": "cal-rms-before" }, fmt(earlier.rms_px, 3, "px")), h("span", { class: "muted" }, `${earlier.used} views used`)),
      ),
    );
  } else head.push(h("div", { class: "cal-compare" }, rms));
  return [...head, ...outliers(body, context, job, version, r), preview(context.api, version, r), rangeTable(r)];
}

/** The per-view bars, each a toggle that marks the view to be left out, and the button. */
function outliers(body: HTMLElement, context: ResultsContext, job: Job, version: Version, r: Results): Node[] {
  const marks = initialMarks(r);
  const names = [...r.views.map((v) => v.name), ...r.rejectedOnly, ...r.excluded.filter((n) => !r.views.some((v) => v.name === n))];
  const again = h("button", { class: "big primary", "data-control": "cal-again-without" }, "");
  // k3 held at 0 for the next solve: checked as this version was solved, or when its k3 is wild
  const heldBefore = job.inputs.fix_k3 === true;
  const k3Box = h("input", { type: "checkbox", "data-control": "cal-fix-k3" });
  k3Box.checked = heldBefore || wildK3(version.metrics);
  const k3Label = h(
    "label",
    { class: "check cal-k3", title: "CALIB_FIX_K3: few views, or none with the board in the image corners, fit a wild k3 that bends the rectified edges" },
    k3Box,
    "hold k3 at 0",
    h("span", { class: "muted" }, heldBefore ? "(this version held it)" : "(few views: the lens's third radial term)"),
  );
  const reason = h("span", { class: "muted", "data-testid": "cal-again-reason" }, "");
  const status = h("p", { class: "cal-line", "data-testid": "cal-again-line", role: "status" }, "");
  const bar = h("div", { class: "cal-progress", role: "progressbar", "data-testid": "cal-again-progress" }, h("div", { style: "width: 0%" }));
  bar.hidden = true;
  let running = false; // a job of this step runs: nothing starts another until it ends
  const update = () => {
    const state = againState({ marked: marks, excluded: r.excluded, total: names.length, held: k3Box.checked, heldBefore, versionId: version.id });
    again.textContent = state.label;
    again.disabled = running || state.disabled;
    again.title = state.title;
    reason.textContent = state.disabled && marks.size > 0 ? state.title : "";
  };
  const ended = () => {
    running = false;
    k3Box.disabled = false;
    update();
  };
  k3Box.addEventListener("change", update);
  const row = (name: string) => {
    const view = r.views.find((v) => v.name === name);
    const byHand = r.excluded.includes(name);
    const note = view ? `${fmt(view.rms_px, 3)} px` : byHand ? "left out" : "rejected";
    const toggle = h(
      "button",
      { class: "cal-bar cal-view", type: "button", role: "checkbox", "data-view": name, title: "click to leave this view out of the next solve, or to keep it" },
      h("span", {}, name),
      h("div", { class: "cal-track" }, view ? h("div", { class: `cal-fill ${view.rejected ? "bad" : "full"}`, style: `width: ${barWidth(view.rms_px, r.views)}%` }) : h("div", { class: "cal-fill gone" })),
      h("span", { class: "num" }, note),
      h("span", { class: "cal-mark" }, ""),
    );
    const paint = () => {
      const on = marks.has(name);
      toggle.setAttribute("aria-checked", String(on));
      toggle.classList.toggle("marked", on);
      const why = view?.rejected ? "outlier, out" : byHand ? "by hand, out" : "out";
      (toggle.lastChild as HTMLElement).textContent = on ? `✗ ${why}` : "";
    };
    toggle.addEventListener("click", () => {
      if (marks.has(name)) marks.delete(name);
      else marks.add(name);
      paint();
      update();
    });
    paint();
    return toggle;
  };
  again.addEventListener("click", () => {
    const request = againBody(job.inputs, version, marks, k3Box.checked);
    if (!request) return say(status, `job ${job.id} is not a stereo job: start a new calibration`, "bad");
    running = true;
    again.disabled = true;
    k3Box.disabled = true;
    const without = request.exclude_views?.length ? ` without ${request.exclude_views.join(", ")}` : "";
    say(status, `starting a stereo job${without}${request.fix_k3 ? ", k3 held at 0" : ""}…`);
    context.api
      .post("/api/jobs", request)
      .then((started) => follow(body, context, started, bar, status, { id: version.id, rms_px: r.rms_px, used: usedCount(r) }, ended))
      .catch((error) => {
        say(status, message(error), "bad");
        ended();
      });
  });
  update();
  return [
    h("h3", {}, `Per-view error (${names.length} views) `, h("span", { class: "muted" }, "red: rejected as an outlier · click a view to leave it out, again to keep it")),
    h("div", { class: "cal-views", "data-testid": "cal-views" }, ...names.map(row)),
    h("div", { class: "cal-actions" }, again, k3Label, reason),
    bar,
    status,
  ];
}

function follow(body: HTMLElement, context: ResultsContext, started: Job, bar: HTMLElement, status: HTMLElement, earlier: Earlier, reset: () => void): void {
  bar.hidden = false;
  const fill = bar.firstChild as HTMLElement;
  let busy = false;
  let done = false;
  say(status, `job ${started.id}: ${started.state}`);
  context.every(() => {
    if (busy || done || context.stopped()) return;
    busy = true;
    context.api
      .get("/api/jobs/{job_id}", { params: { job_id: started.id } })
      .then((j) => {
        fill.style.width = `${Math.max(0, Math.min(100, j.percent))}%`;
        bar.setAttribute("aria-valuenow", String(Math.round(j.percent)));
        const left = j.state === "running" ? ` · ${timeLeft(j.eta_s)}` : "";
        say(status, `job ${j.id}: ${j.state}${j.stage && j.stage !== j.state ? ` · ${j.stage}` : ""} · ${fmt(j.percent, 0, "%")}${left}`);
        if (j.state === "finished" && j.result_version_id !== null) {
          done = true;
          showResults(body, context, j, earlier);
        } else if (j.state === "failed" || j.state === "cancelled") {
          done = true;
          bar.hidden = true;
          say(status, j.state === "failed" ? `job ${j.id} failed: ${j.error}` : `job ${j.id} was cancelled`, "bad");
          reset();
        }
      })
      .catch((error) => say(status, message(error), "bad"))
      .finally(() => (busy = false));
  }, 500);
}

/** The rectified preview of one pair of the version's dataset, with a pair selector. */
function preview(api: ApiClient, version: Version, r: Results): Node {
  const pairs = [...r.views.filter((v) => !v.rejected).map((v) => v.name), ...r.views.filter((v) => v.rejected).map((v) => v.name), ...r.rejectedOnly, ...r.excluded];
  const select = h("select", { "data-control": "cal-preview-pair", "aria-label": "pair" }, ...[...new Set(pairs)].map((name) => h("option", { value: name }, name)));
  const img = h("img", { alt: "rectified pair, left and right", "data-testid": "cal-preview-image" });
  const rows = h("p", { class: "cal-line", "data-testid": "cal-preview-rows", role: "status" }, "");
  const figure = h("figure", { class: "cal-figure cal-preview" }, h("div", { class: "cal-frame" }, img), h("figcaption", {}, "left | right, rectified: a point sits on the same row in both; yellow lines every 1/16 of the height, green the corners found"));
  let loading = 0;
  const load = async () => {
    const ticket = ++loading;
    say(rows, `rectifying pair ${select.value}…`);
    try {
      const query = select.value ? `?pair=${encodeURIComponent(select.value)}` : "";
      const response = await loadImage(api, `/api/versions/${version.id}/rectified${query}`, img);
      if (ticket !== loading) return;
      if (!response.ok) {
        const detail = await response.json().then((d: { detail?: unknown }) => String(d.detail ?? response.status)).catch(() => String(response.status));
        return say(rows, `preview: ${detail}`, "bad");
      }
      const line = rowsLine(response.headers);
      say(rows, `pair ${response.headers.get("X-Pair") ?? select.value}: ${line.text}`, line.tone);
    } catch (error) {
      say(rows, `preview: ${message(error)}`, "bad");
    }
  };
  select.addEventListener("change", () => void load());
  const step = (d: number) => {
    const n = select.options.length;
    if (!n) return;
    select.selectedIndex = (select.selectedIndex + d + n) % n;
    void load();
  };
  void load();
  return h(
    "div",
    { "data-testid": "cal-preview" },
    h("h3", {}, `Rectified preview of version ${version.id} `, h("span", { class: "muted" }, "(before anyone activates it)")),
    h("div", { class: "cal-actions" }, h("label", { class: "big" }, "pair ", select), h("button", { type: "button", "data-control": "cal-preview-prev", onclick: () => step(-1) }, "◀"), h("button", { type: "button", "data-control": "cal-preview-next", onclick: () => step(1) }, "▶")),
    rows,
    figure,
  );
}

function rangeTable(r: Results): Node {
  const range = rangeAt(r.range);
  if (!range.length) return h("p", { class: "muted" }, "the version's metrics carry no range uncertainty");
  return h(
    "div",
    {},
    h("h3", {}, "Expected range error (1 σ)"),
    h(
      "table",
      { class: "cal-range", "data-testid": "cal-range" },
      h("tr", {}, h("th", {}, "distance"), h("th", {}, "error"), h("th", {}, "of range")),
      ...range.map((e) => h("tr", {}, h("td", {}, fmt(e.distance_m, 0, "m")), h("td", {}, fmt(e.sigma_m * 1000, 1, "mm")), h("td", {}, fmt(e.percent, 2, "%")))),
    ),
  );
}
