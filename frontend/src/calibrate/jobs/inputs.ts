// The inputs of the other jobs, picked from what exists: versions (`GET /api/versions`, read with
// the Calibrations view's parser) and datasets (uploaded here, finished capture sessions, the
// datasets earlier jobs ran on, or an id typed). docs/jobs.md lists each kind's inputs.
import type { ApiClient } from "../../api/client";
import { ApiError, errorLine } from "../../api/errors";
import type { components } from "../../api/schema";
import { parseVersions, type Version } from "../../calibrations/model";
import { h, replace } from "../../dom";

type Upload = components["schemas"]["UploadPublic"];
type Query = { kind?: "stereo" | "verged_model" | "distance_curve"; medium?: "air" | "water"; method?: "chessboard"; limit: number };

/** A dataset the page knows of: its id, where it comes from, its pair names when known. */
export interface DatasetChoice {
  id: number;
  label: string;
  pairs: string[] | null;
}

/** Datasets uploaded from this page (kept while the page is open, across views). */
const uploaded: DatasetChoice[] = [];

export async function versions(api: ApiClient, query: Query): Promise<Version[]> {
  return parseVersions(await api.get("/api/versions", { query }));
}

/** "v7 · tank · air · S = −2 · draft · 2026-12-15 03:10" */
export function versionLabel(v: Version): string {
  const steps = v.verge_steps === null ? "no S" : `S = ${v.verge_steps < 0 ? "−" : ""}${Math.abs(v.verge_steps)}`;
  return `v${v.id} · ${v.rig} · ${v.medium} · ${v.method || v.kind} · ${steps} · ${v.state} · ${v.created_at.replace("T", " ").slice(0, 16)}`;
}

/** Upload a pairs archive (one file) or a folder's files (named by their path); the answer. */
export async function uploadPairs(api: ApiClient, files: File[]): Promise<Upload> {
  const form = new FormData();
  for (const f of files) form.append("file", f, (f as File & { webkitRelativePath?: string }).webkitRelativePath || f.name);
  let response: Response;
  try {
    response = await fetch("/api/jobs/uploads", { method: "POST", body: form, headers: api.session.token ? { Authorization: `Bearer ${api.session.token}` } : {} });
  } catch {
    throw new ApiError(0, errorLine(0, "", null));
  }
  const text = await response.text();
  let body: unknown = text;
  try {
    body = JSON.parse(text);
  } catch {
    /* not JSON */
  }
  if (!response.ok) throw new ApiError(response.status, errorLine(response.status, response.statusText, body));
  return body as Upload;
}

/** The datasets the page can offer: this page's uploads, finished capture sessions, earlier jobs'. */
export async function knownDatasets(api: ApiClient): Promise<DatasetChoice[]> {
  const out: DatasetChoice[] = [...uploaded];
  const has = (id: number) => out.some((d) => d.id === id);
  const [sessions, jobs] = await Promise.all([api.get("/api/capture/sessions").catch(() => []), api.get("/api/jobs", { query: { limit: 100 } }).catch(() => [])]);
  for (const s of sessions) {
    if (s.dataset === null || s.dataset === undefined || has(s.dataset)) continue;
    out.push({ id: s.dataset, label: `dataset ${s.dataset}: capture session ${s.id}, ${s.board}, ${s.medium}, ${s.pairs} pairs`, pairs: null });
  }
  for (const j of jobs) {
    const inputs = (j.inputs ?? {}) as Record<string, unknown>;
    const id = inputs.dataset;
    if (typeof id !== "number" || has(id)) continue;
    const pairs = j.kind === "curve" && typeof inputs.background === "string" ? [inputs.background, ...Object.keys((inputs.distances ?? {}) as object)].sort() : null;
    const what = j.kind === "underwater" ? `${String(inputs.method)} ` : "";
    out.push({ id, label: `dataset ${id}: used by ${what}${j.kind} job ${j.id}`, pairs });
  }
  return out;
}

/** A dataset picker: a list of known datasets, an id typed, and uploads of a pairs archive or
 * folder; `onPick` gets the choice (its pairs when known). */
export function datasetPicker(api: ApiClient, testid: string, onPick: (choice: DatasetChoice | null) => void): { element: HTMLElement; value: () => DatasetChoice | null; refresh: () => void } {
  const select = h("select", { "data-control": `${testid}-select` });
  const typed = h("input", { type: "number", min: "1", step: "1", placeholder: "id", "data-control": `${testid}-id`, class: "jobs-id" });
  const archive = h("input", { type: "file", accept: ".zip,.tar,.tgz,.gz,.bz2,.xz", "data-control": `${testid}-archive` });
  const folder = h("input", { type: "file", multiple: true, webkitdirectory: true, "data-control": `${testid}-folder` });
  const status = h("p", { class: "cal-line", role: "status", "data-testid": `${testid}-line` });
  let choices: DatasetChoice[] = [];
  const value = (): DatasetChoice | null => {
    const id = Number(typed.value);
    if (typed.value.trim() !== "" && Number.isInteger(id) && id > 0) return choices.find((c) => c.id === id) ?? { id, label: `dataset ${id}`, pairs: null };
    return choices.find((c) => String(c.id) === select.value) ?? null;
  };
  const fill = (list: DatasetChoice[], pick?: number) => {
    choices = list;
    replace(select, h("option", { value: "" }, list.length ? "— pick a dataset —" : "— no dataset known yet: upload one —"), ...list.map((c) => h("option", { value: String(c.id) }, c.label)));
    if (pick !== undefined) select.value = String(pick);
    onPick(value());
  };
  const refresh = () => void knownDatasets(api).then((list) => fill(list, value()?.id));
  const send = (files: File[]) => {
    if (!files.length) return;
    status.textContent = `uploading ${files.length === 1 ? files[0]?.name : `${files.length} files`}…`;
    status.className = "cal-line";
    uploadPairs(api, files)
      .then((u) => {
        const choice = { id: u.dataset, label: `dataset ${u.dataset}: uploaded here, ${u.pairs.length} pairs (${u.pairs.slice(0, 3).join(", ")}${u.pairs.length > 3 ? ", …" : ""})`, pairs: u.pairs };
        uploaded.unshift(choice);
        typed.value = "";
        fill([choice, ...choices.filter((c) => c.id !== u.dataset)], u.dataset);
        status.textContent = `stored as dataset ${u.dataset}: ${u.pairs.length} pairs${u.skipped?.length ? `, ${u.skipped.length} files skipped` : ""}`;
        status.className = "cal-line ok";
      })
      .catch((error) => {
        status.textContent = error instanceof ApiError ? error.message : String(error);
        status.className = "cal-line bad";
      });
  };
  select.addEventListener("change", () => {
    typed.value = "";
    onPick(value());
  });
  typed.addEventListener("input", () => onPick(value()));
  archive.addEventListener("change", () => send([...(archive.files ?? [])]));
  folder.addEventListener("change", () => send([...(folder.files ?? [])]));
  const element = h(
    "div",
    { class: "jobs-dataset", "data-testid": testid },
    h("label", {}, "dataset", select),
    h("label", {}, "or its id", typed),
    h("label", {}, "or upload a pairs archive", archive),
    h("label", {}, "or a pairs folder", folder),
    status,
  );
  fill([...uploaded]);
  refresh();
  return { element, value, refresh };
}
