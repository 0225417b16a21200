// The Calibrate view's job kinds: stereo (the chessboard wizard of views/calibrate.ts), a verged
// model, an underwater refinement and a distance curve. `withJobKinds` puts the choice above the
// wizard; the other kinds get a form of their inputs (operator and admin, `may("jobs")`), the
// job's progress line with Cancel, and the result's plots; every role sees the earlier results
// and a running job's progress, read-only.
import type { components } from "../../api/schema";
import type { Version } from "../../calibrations/model";
import { fmt, h, replace } from "../../dom";
import type { ViewContext } from "../../views/view";
import { timeLeft } from "../logic";
import { message, say } from "../ui";
import { datasetPicker, versionLabel, versions, type DatasetChoice } from "./inputs";
import { resultPlots } from "./plots";
import { curvePrefill, parseDistances, vergedPositions } from "./shape";
import "./jobs.css";

type Job = components["schemas"]["JobPublic"];
type JobBody = components["schemas"]["VergedJobCreate"] | components["schemas"]["UnderwaterJobCreate"] | components["schemas"]["CurveJobCreate"];
type Mount = (root: HTMLElement, context: ViewContext) => () => void;
type Kind = "verged" | "underwater" | "curve";

const KINDS: { id: "stereo" | Kind; title: string; what: string }[] = [
  { id: "stereo", title: "Stereo (chessboard)", what: "" },
  { id: "verged", title: "Verged model", what: "the extrinsics as quadratics of the verge position, from chessboard stereo versions at 3 or more positions" },
  { id: "underwater", title: "Underwater", what: "an in-air calibration made fit for water: scale, MARIS (dK1, dK2 from straight pipes) or refractive ports" },
  { id: "curve", title: "Distance curve", what: "z = a·d^b from a target at measured distances (background pair + target pairs)" },
];
const FINAL = ["finished", "failed", "cancelled"];

/** "job 12 (curve): running · locate 3/7 · 40 % · 5 s left" */
function jobText(job: Job): string {
  const parts = [`job ${job.id} (${job.kind}): ${job.state}`];
  if (job.stage && job.stage !== job.state) parts.push(job.stage);
  parts.push(fmt(job.percent, 0, "%"));
  if (job.state === "running") parts.push(timeLeft(job.eta_s));
  return parts.join(" · ");
}

/** The job's line, its bar, Cancel (for those who may), and the result's plots at its end. */
class JobRun {
  readonly element: HTMLElement;
  private readonly text = h("p", { class: "jobs-big", "data-testid": "jobs-job-line", role: "status" });
  private readonly fill = h("div", { style: "width: 0%" });
  private readonly bar = h("div", { class: "cal-progress", role: "progressbar", "data-testid": "jobs-progress" }, this.fill);
  private readonly status = h("p", { class: "cal-line", role: "status", "data-testid": "jobs-run-line" });
  private readonly result = h("div", { "data-testid": "jobs-result" });
  private readonly cancel: HTMLButtonElement | null;
  private timer: ReturnType<typeof setInterval> | null = null;
  private job: Job | null = null;

  private readonly heading = h("h2", {}, "Job");

  /** `onEnd` is called when a followed job ends (the results list reads again). */
  constructor(
    private readonly context: ViewContext,
    private readonly onEnd: () => void = () => undefined,
  ) {
    this.cancel = context.may("jobs") ? h("button", { class: "big", "data-control": "jobs-cancel", disabled: true }, "Cancel the job") : null;
    this.cancel?.addEventListener("click", () => this.stopJob());
    this.element = h("section", { class: "panel jobs-run", hidden: true }, this.heading, this.text, this.bar, this.status, this.cancel ? h("div", { class: "cal-actions" }, this.cancel) : null, this.result);
  }

  /** Follow a job (polled every 0.5 s, the object the telemetry stream publishes) to its end. */
  follow(job: Job): void {
    this.close();
    this.element.hidden = false;
    replace(this.result);
    say(this.status, "");
    this.show(job);
    let busy = false;
    this.timer = setInterval(() => {
      if (busy || !this.job) return;
      busy = true;
      this.context.api
        .get("/api/jobs/{job_id}", { params: { job_id: this.job.id } })
        .then((j) => this.show(j))
        .catch((error) => say(this.status, message(error), "bad"))
        .finally(() => (busy = false));
    }, 500);
  }

  /** Show a saved version's plots (no job to follow). */
  showVersion(id: number): void {
    this.close();
    this.job = null;
    this.element.hidden = false;
    this.heading.textContent = "Result";
    this.text.textContent = `version ${id}`;
    this.bar.hidden = true;
    if (this.cancel) this.cancel.hidden = true;
    say(this.status, "");
    this.load(id, null);
  }

  private show(job: Job): void {
    const wasRunning = this.job !== null && this.job.id === job.id && !FINAL.includes(this.job.state);
    this.job = job;
    this.heading.textContent = "Job";
    this.bar.hidden = false;
    if (this.cancel) this.cancel.hidden = false;
    this.text.textContent = jobText(job);
    const p = Math.max(0, Math.min(100, job.percent));
    this.fill.style.width = `${p}%`;
    this.bar.setAttribute("aria-valuenow", String(Math.round(p)));
    if (this.cancel) this.cancel.disabled = FINAL.includes(job.state);
    if (!FINAL.includes(job.state)) return;
    this.close();
    if (wasRunning) this.onEnd();
    if (job.state === "failed") say(this.status, `the job failed: ${job.error}`, "bad");
    else if (job.state === "cancelled") say(this.status, "the job was cancelled", "bad");
    else if (job.result_version_id !== null) this.load(job.result_version_id, job.id);
  }

  private load(id: number, jobId: number | null): void {
    replace(this.result, h("p", { class: "muted" }, `reading version ${id}…`));
    this.context.api
      .get("/api/versions/{version_id}", { params: { version_id: id } })
      .then((version) => {
        const v = version as Record<string, unknown>;
        replace(
          this.result,
          h("p", { class: "big", "data-testid": "jobs-version" }, `${String(v.state)} version ${id} (${String(v.kind)}, ${String(v.medium)})${jobId === null ? `, ${String(v.created_by)}` : ` saved by job ${jobId}`} · `, h("a", { href: "#/calibrations" }, "see it in Calibrations")),
          resultPlots(v),
        );
      })
      .catch((error) => replace(this.result, h("p", { class: "cal-line bad" }, message(error))));
  }

  private stopJob(): void {
    if (!this.job || !this.cancel) return;
    this.cancel.disabled = true;
    say(this.status, "cancelling…");
    this.context.api
      .post("/api/jobs/{job_id}/cancel", undefined, { params: { job_id: this.job.id } })
      .then((j) => this.show(j))
      .catch((error) => say(this.status, message(error), "bad"));
  }

  close(): void {
    if (this.timer !== null) clearInterval(this.timer);
    this.timer = null;
  }
}

function select(control: string, options: [string, string][]): HTMLSelectElement {
  return h("select", { "data-control": control }, ...options.map(([value, text]) => h("option", { value }, text)));
}

/** A form of a kind's inputs; `start` posts the job. */
interface Form {
  element: HTMLElement;
  body: () => JobBody | string;
}

function vergedForm(context: ViewContext): Form {
  const intrinsics = select("jobs-intrinsics", []);
  const list = h("div", { class: "jobs-checks", "data-testid": "jobs-positions" }, "reading the chessboard stereo versions…");
  let found: Version[] = [];
  const boxes = new Map<number, HTMLInputElement>();
  versions(context.api, { kind: "stereo", method: "chessboard", limit: 200 })
    .then((vs) => {
      found = vs;
      replace(intrinsics, ...vs.map((v) => h("option", { value: String(v.id) }, versionLabel(v))));
      const usable = vs.filter((v) => v.verge_steps !== null && v.dataset !== null);
      replace(
        list,
        ...(usable.length
          ? usable.map((v) => {
              const box = h("input", { type: "checkbox", value: String(v.id), "data-control": `jobs-position-${v.id}` });
              boxes.set(v.id, box);
              return h("label", { class: "check" }, box, `${versionLabel(v)} · dataset ${v.dataset}`);
            })
          : [h("p", { class: "cal-line warn" }, "no chessboard stereo version with a verge position and a dataset yet: calibrate at 3 or more positions first")]),
      );
    })
    .catch((error) => replace(list, h("p", { class: "cal-line bad" }, message(error))));
  return {
    element: h(
      "div",
      {},
      h("label", { class: "jobs-wide" }, "intrinsics (kept fixed): a chessboard stereo version", intrinsics),
      h("h3", {}, "positions: one chessboard stereo version per verge position (its pairs are solved again with those intrinsics)"),
      list,
    ),
    body: () => {
      const id = Number(intrinsics.value);
      if (!id) return "pick the intrinsics version";
      const picked = found.filter((v) => boxes.get(v.id)?.checked);
      const { positions, error } = vergedPositions(picked);
      return error || { kind: "verged", intrinsics: id, positions };
    },
  };
}

function underwaterForm(context: ViewContext): Form {
  const air = select("jobs-air", []);
  const method = select("jobs-method", [["maris", "MARIS: dK1, dK2 from pipes (dataset of pipe pairs in water)"], ["scale", "scale: focal lengths × n (no dataset)"], ["refractive", "refractive: flat ports from in-water chessboard pairs"]]);
  const search = select("jobs-search", [["fast", "fast (follows J's valley)"], ["exhaustive", "exhaustive (every cell)"]]);
  const step = h("input", { type: "number", min: "0.001", max: "0.1", step: "0.001", value: "0.006", "data-control": "jobs-dk-step" });
  const dkMax = h("input", { type: "number", min: "0.01", max: "1", step: "0.01", value: "0.3", "data-control": "jobs-dk-max" });
  const nWater = h("input", { type: "number", min: "1.01", max: "1.99", step: "0.001", value: "1.333", "data-control": "jobs-n-water" });
  const picker = datasetPicker(context.api, "jobs-uw-dataset", () => undefined);
  const maris = h("div", { class: "cal-form" }, h("label", {}, "search", search), h("label", {}, "grid step", step), h("label", {}, "dK1, dK2 from 0 to", dkMax));
  const show = () => {
    maris.hidden = method.value !== "maris";
    picker.element.hidden = method.value === "scale";
  };
  method.addEventListener("change", show);
  show();
  versions(context.api, { kind: "stereo", medium: "air", limit: 200 })
    .then((vs) => replace(air, ...vs.filter((v) => v.method !== "refractive").map((v) => h("option", { value: String(v.id) }, versionLabel(v)))))
    .catch(() => undefined);
  return {
    element: h("div", {}, h("div", { class: "cal-form" }, h("label", { class: "jobs-wide" }, "in-air calibration", air), h("label", { class: "jobs-wide" }, "method", method), h("label", {}, "refractive index of the water", nWater)), maris, picker.element),
    body: () => {
      const id = Number(air.value);
      if (!id) return "pick the in-air calibration";
      const m = method.value as "maris" | "scale" | "refractive";
      const n = Number(nWater.value);
      if (!(n > 1 && n < 2)) return "the refractive index of the water lies between 1 and 2 (1.333)";
      if (m === "scale") return { kind: "underwater", air: id, method: m, n_water: n };
      const dataset = picker.value();
      if (!dataset) return "pick, upload or give the dataset of pairs";
      if (m === "refractive") return { kind: "underwater", air: id, method: m, dataset: dataset.id, n_water: n };
      return { kind: "underwater", air: id, method: m, dataset: dataset.id, n_water: n, search: search.value as "fast" | "exhaustive", dk_step: Number(step.value), dk_max: Number(dkMax.value) };
    },
  };
}

function curveForm(context: ViewContext): Form {
  const background = h("input", { "data-control": "jobs-background", list: "jobs-pairs", placeholder: "e.g. 0001" });
  const pairList = h("datalist", { id: "jobs-pairs" });
  const distances = h("textarea", { rows: 7, "data-control": "jobs-distances", placeholder: "one target pair a line: NAME = metres (depth along the optical axis)\n0002 = 0.95\n0003 = 1.40" });
  const medium = select("jobs-medium", [["water", "water"], ["air", "air"]]);
  const steps = h("input", { type: "number", step: "1", "data-control": "jobs-curve-steps" });
  const outside = h("input", { type: "checkbox", "data-control": "jobs-include-outside" });
  const hint = h("p", { class: "muted" }, "pick the dataset first: its pairs are then listed below, one line each");
  const onPick = (choice: DatasetChoice | null) => {
    const pairs = choice?.pairs ?? null;
    replace(pairList, ...(pairs ?? []).map((p) => h("option", { value: p })));
    if (!pairs) return;
    const filled = curvePrefill(pairs, background.value, distances.value);
    background.value = filled.background;
    distances.value = filled.text;
    hint.textContent = filled.background ? `${filled.background} is taken as the background (the scene without the target): change it if not` : "this dataset holds no pairs";
  };
  const picker = datasetPicker(context.api, "jobs-curve-dataset", onPick);
  context.api
    .get("/api/rig/state")
    .then((s) => {
      if (s.verge_steps !== null && steps.value === "") steps.value = String(s.verge_steps);
    })
    .catch(() => undefined);
  return {
    element: h(
      "div",
      {},
      picker.element,
      hint,
      h("div", { class: "cal-form" }, h("label", {}, "background pair", background, pairList), h("label", {}, "medium", medium), h("label", {}, "verge position S (steps)", steps), h("label", { class: "check" }, outside, "fit points outside the common field of view too")),
      h("label", { class: "jobs-wide" }, "distances of the target pairs (m)", distances),
    ),
    body: () => {
      const dataset = picker.value();
      if (!dataset) return "pick, upload or give the dataset of pairs";
      if (!background.value.trim()) return "name the background pair";
      const parsed = parseDistances(distances.value);
      if (parsed.errors.length) return parsed.errors.join("; ");
      const s = steps.value.trim() === "" ? null : Number(steps.value);
      return { kind: "curve", dataset: dataset.id, background: background.value.trim(), distances: parsed.distances, medium: medium.value as "water" | "air", verge_steps: s, include_outside: outside.checked };
    },
  };
}

const FORMS: Record<Kind, (context: ViewContext) => Form> = { verged: vergedForm, underwater: underwaterForm, curve: curveForm };
/** The versions each kind saves: what "Results of this kind" lists. */
const VERSIONS: Record<Kind, { query: Parameters<typeof versions>[1]; keep: (v: Version) => boolean }> = {
  verged: { query: { kind: "verged_model", limit: 50 }, keep: () => true },
  underwater: { query: { kind: "stereo", medium: "water", limit: 50 }, keep: (v) => ["scale", "maris", "refractive"].includes(v.method) },
  curve: { query: { kind: "distance_curve", limit: 50 }, keep: () => true },
};

/** One kind: its form (if the role may run jobs), the job run, the earlier results. */
function mountKind(root: HTMLElement, context: ViewContext, kind: Kind): () => void {
  const run = new JobRun(context, () => void list());
  const recent = h("div", { "data-testid": "jobs-recent" }, "reading the jobs…");
  const parts: HTMLElement[] = [];
  if (context.may("jobs")) {
    const form = FORMS[kind](context);
    const status = h("p", { class: "cal-line", role: "status", "data-testid": "jobs-form-line" });
    const start = h("button", { class: "big", "data-control": "jobs-run", type: "submit" }, "Run the job");
    const element = h("form", { class: "panel", "data-testid": `jobs-form-${kind}` }, h("h2", {}, `${KINDS.find((k) => k.id === kind)?.title}: inputs`), form.element, h("div", { class: "cal-actions" }, start), status);
    // a refusal of the page's speaks of the inputs as they were: gone once they change
    const clear = () => {
      if (status.classList.contains("bad")) say(status, "");
    };
    element.addEventListener("input", clear);
    element.addEventListener("change", clear);
    element.addEventListener("submit", (event) => {
      event.preventDefault();
      const body = form.body();
      if (typeof body === "string") return say(status, body, "bad");
      start.disabled = true;
      say(status, "starting the job…");
      context.api
        .post("/api/jobs", body)
        .then((job) => {
          say(status, `job ${job.id} queued`, "ok");
          run.follow(job);
          void list();
        })
        .catch((error) => say(status, message(error), "bad"))
        .finally(() => (start.disabled = false));
    });
    parts.push(element);
  } else parts.push(h("p", { class: "muted panel" }, "Read only: an operator runs the jobs. Pick a result below to see its plots."));
  parts.push(run.element, h("section", { class: "panel" }, h("h2", {}, "Results of this kind (newest first)"), recent));
  root.append(...parts);

  const list = async () => {
    try {
      const [jobs, found] = await Promise.all([context.api.get("/api/jobs", { query: { limit: 100 } }), versions(context.api, VERSIONS[kind].query)]);
      const running = jobs.filter((j) => j.kind === kind && !FINAL.includes(j.state));
      const results = found.filter(VERSIONS[kind].keep).slice(0, 12);
      const byVersion = new Map(jobs.filter((j) => j.result_version_id !== null).map((j) => [j.result_version_id as number, j]));
      replace(
        recent,
        ...running.map((j) => h("div", { class: "jobs-row" }, h("span", {}, jobText(j)), h("button", { "data-testid": `jobs-follow-${j.id}`, onclick: () => run.follow(j) }, "Follow it"))),
        ...results.map((v) => {
          const job = byVersion.get(v.id);
          return h(
            "div",
            { class: "jobs-row" },
            h("span", {}, `${versionLabel(v)}${job ? ` · job ${job.id}` : ""}`),
            h("button", { "data-testid": `jobs-show-${v.id}`, onclick: () => run.showVersion(v.id) }, "Show the plots"),
          );
        }),
        running.length || results.length ? null : h("p", { class: "muted" }, "no result of this kind yet"),
      );
    } catch (error) {
      replace(recent, h("p", { class: "cal-line bad" }, message(error)));
    }
  };
  void list();
  const timer = setInterval(() => void list(), 5000);
  return () => {
    clearInterval(timer);
    run.close();
  };
}

/** The view's mount with the job kinds' choice above it: stereo is `stereo` (the wizard). */
export function withJobKinds(stereo: Mount): Mount {
  return (root, context) => {
    const bar = h("div", { class: "jobs-kinds", role: "tablist", "data-testid": "jobs-kinds" });
    const what = h("p", { class: "muted jobs-what" });
    const stereoBox = h("div");
    const other = h("div", { class: "jobs", "data-testid": "jobs-kind" });
    root.append(h("div", { class: "jobs-head" }, bar, what), stereoBox, other);
    const stopStereo = stereo(stereoBox, context);
    let stopOther: (() => void) | null = null;
    const pick = (id: "stereo" | Kind) => {
      stopOther?.();
      stopOther = null;
      replace(other);
      for (const b of bar.querySelectorAll("button")) b.setAttribute("aria-pressed", String(b.dataset.kind === id));
      what.textContent = KINDS.find((k) => k.id === id)?.what ?? "";
      stereoBox.hidden = id !== "stereo";
      other.dataset.kind = id;
      if (id !== "stereo") stopOther = mountKind(other, context, id);
    };
    replace(bar, ...KINDS.map((k) => h("button", { type: "button", role: "tab", "data-kind": k.id, "data-testid": `jobs-kind-${k.id}`, onclick: () => pick(k.id) }, k.title)));
    pick("stereo");
    return () => {
      stopOther?.();
      stopStereo();
    };
  };
}
