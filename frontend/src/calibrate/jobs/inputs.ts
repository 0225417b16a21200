// The inputs of the other jobs, picked from what exists: versions (`GET /api/versions`, read with
// the Calibrations view's parser) and datasets (`GET /api/datasets`: every stored one, or an id
// typed, or uploaded here). docs/jobs.md lists each kind's inputs.
import type { ApiClient } from "../../api/client";
import { ApiError, errorLine } from "../../api/errors";
import type { components } from "../../api/schema";
import { parseVersions, type Version } from "../../calibrations/model";
import { h, replace } from "../../dom";
import { message, say } from "../ui";
import { datasetLabel, pairsLine } from "./datasets";

type Upload = components["schemas"]["UploadPublic"];
type Query = { kind?: "stereo" | "verged_model" | "distance_curve"; medium?: "air" | "water"; method?: "chessboard"; limit: number };

/** A dataset the page knows of: its id, its option's text, where it comes from (its notes),
 * its pair names when read. */
export interface DatasetChoice {
  id: number;
  label: string;
  notes: string;
  pairs: string[] | null;
}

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

/** The most datasets a picker lists (the newest); an older one is given by its id. */
export const LISTED = 200;

/** Every dataset the store holds (the newest `LISTED`), newest first, as picker choices; the
 * pair names are read when one is picked (`GET /api/datasets/{id}`). */
export async function knownDatasets(api: ApiClient): Promise<DatasetChoice[]> {
  const rows = await api.get("/api/datasets", { query: { limit: LISTED } });
  return rows.map((d) => ({ id: d.id, label: datasetLabel(d), notes: d.notes, pairs: null }));
}

/** The pair names of each dataset read so far (kept while the page is open, across views). */
const pairNames = new Map<number, string[]>();

/** A dataset picker: every dataset (origin, pair count), an id typed, and uploads of a pairs
 * archive or folder; `onPick` gets the choice, again with its pair names once they are read. */
export function datasetPicker(api: ApiClient, testid: string, onPick: (choice: DatasetChoice | null) => void): { element: HTMLElement; value: () => DatasetChoice | null; refresh: () => void } {
  const select = h("select", { "data-control": `${testid}-select` });
  const typed = h("input", { type: "number", min: "1", step: "1", placeholder: "id", "data-control": `${testid}-id`, class: "jobs-id" });
  const archive = h("input", { type: "file", accept: ".zip,.tar,.tgz,.gz,.bz2,.xz", "data-control": `${testid}-archive` });
  const folder = h("input", { type: "file", multiple: true, webkitdirectory: true, "data-control": `${testid}-folder` });
  const status = h("p", { class: "cal-line", role: "status", "data-testid": `${testid}-line` });
  let choices: DatasetChoice[] = [];
  const value = (): DatasetChoice | null => {
    const id = Number(typed.value);
    const picked = typed.value.trim() !== "" && Number.isInteger(id) && id > 0 ? (choices.find((c) => c.id === id) ?? { id, label: `dataset ${id}`, notes: "", pairs: null }) : (choices.find((c) => String(c.id) === select.value) ?? null);
    return picked && { ...picked, pairs: pairNames.get(picked.id) ?? null };
  };
  /** Tell the form, then read the pair names if not known yet and tell it again. */
  const picked = () => {
    const choice = value();
    onPick(choice);
    if (!choice) return say(status, "");
    if (choice.pairs) return say(status, `dataset ${choice.id}: ${pairsLine(choice.pairs)}${choice.notes ? ` · ${choice.notes}` : ""}`, "ok");
    say(status, `reading the pairs of dataset ${choice.id}…`);
    api
      .get("/api/datasets/{dataset_id}", { params: { dataset_id: choice.id } })
      .then((d) => {
        pairNames.set(d.id, d.pairs);
        const known = choices.find((c) => c.id === d.id);
        if (known) known.notes = d.notes;
        else choices = [...choices, { id: d.id, label: datasetLabel(d), notes: d.notes, pairs: null }];
        if (value()?.id === d.id) picked();
      })
      .catch((error) => {
        if (value()?.id === choice.id) say(status, message(error), "bad");
      });
  };
  const fill = (list: DatasetChoice[], pick?: number) => {
    choices = list;
    const head = list.length ? `— pick one of ${list.length}${list.length >= LISTED ? " (the newest; an older one by its id)" : ""} —` : "— no dataset stored yet: upload one —";
    replace(select, h("option", { value: "" }, head), ...list.map((c) => h("option", { value: String(c.id) }, c.label)));
    if (pick !== undefined) select.value = String(pick);
  };
  const refresh = () => {
    const was = select.value ? Number(select.value) : undefined;
    void knownDatasets(api)
      .then((list) => fill(list, was))
      .catch((error) => say(status, `the datasets cannot be listed: ${message(error)}`, "bad"));
  };
  const send = (files: File[]) => {
    if (!files.length) return;
    say(status, `uploading ${files.length === 1 ? files[0]?.name : `${files.length} files`}…`);
    uploadPairs(api, files)
      .then(async (u) => {
        pairNames.set(u.dataset, u.pairs);
        const list = await knownDatasets(api).catch(() => choices);
        fill(list.some((c) => c.id === u.dataset) ? list : [{ id: u.dataset, label: `dataset ${u.dataset} · ${u.pairs.length} pairs · uploaded here`, notes: "uploaded here", pairs: null }, ...list], u.dataset);
        typed.value = "";
        picked();
        say(status, `stored as dataset ${u.dataset}: ${pairsLine(u.pairs)}${u.skipped?.length ? `, ${u.skipped.length} files skipped` : ""}`, "ok");
      })
      .catch((error) => say(status, message(error), "bad"));
  };
  select.addEventListener("change", () => {
    typed.value = "";
    picked();
  });
  typed.addEventListener("change", picked);
  archive.addEventListener("change", () => send([...(archive.files ?? [])]));
  folder.addEventListener("change", () => send([...(folder.files ?? [])]));
  const element = h(
    "div",
    { class: "jobs-dataset", "data-testid": testid },
    h("label", { class: "jobs-dataset-list" }, "dataset (newest first: origin, pairs, versions made from it)", select),
    h("label", {}, "or its id", typed),
    h("label", {}, "or upload a pairs archive", archive),
    h("label", {}, "or a pairs folder", folder),
    status,
  );
  fill([]);
  refresh();
  return { element, value, refresh };
}
