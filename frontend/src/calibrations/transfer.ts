// Export downloads and the import upload of /api/versions: the typed ApiClient speaks JSON only,
// so these two use fetch with the session's bearer token (a plain <a href> could not carry it) and
// read errors into one line with the client's own `errorLine`.
import type { ApiClient } from "../api/client";
import { ApiError, errorLine } from "../api/errors";
import type { ExportFormat, VersionImportForm } from "./model";

/** `attachment; filename="version-7-opencv.yaml"` -> `version-7-opencv.yaml`. */
export function attachmentName(disposition: string | null, fallback: string): string {
  const match = /filename\*?=(?:UTF-8'')?"?([^";]+)"?/i.exec(disposition ?? "");
  return match?.[1] ? decodeURIComponent(match[1]) : fallback;
}

async function fail(response: Response): Promise<never> {
  const text = await response.text();
  let body: unknown = text;
  try {
    body = JSON.parse(text);
  } catch {
    /* a plain-text body */
  }
  throw new ApiError(response.status, errorLine(response.status, response.statusText, body));
}

function authHeaders(api: ApiClient): Record<string, string> {
  const token = api.session.token;
  return token ? { Authorization: `Bearer ${token}` } : {};
}

/** What a download saved: the file's name, its size and the answer's headers. */
export interface Saved {
  name: string;
  bytes: number;
  headers: Headers;
}

/** GET `url` with the token and let the browser save the answer as a file (named by the server). */
async function saveDownload(api: ApiClient, url: string, fallback: string): Promise<Saved> {
  let response: Response;
  try {
    response = await fetch(url, { headers: authHeaders(api) });
  } catch {
    throw new ApiError(0, errorLine(0, "", null));
  }
  if (!response.ok) await fail(response);
  const name = attachmentName(response.headers.get("Content-Disposition"), fallback);
  const blob = await response.blob();
  const objectUrl = URL.createObjectURL(blob);
  const link = document.createElement("a");
  link.href = objectUrl;
  link.download = name;
  document.body.append(link);
  link.click();
  link.remove();
  setTimeout(() => URL.revokeObjectURL(objectUrl), 10_000);
  return { name, bytes: blob.size, headers: response.headers };
}

/** Download `version id` in `format`: the browser saves the file; returns its name. */
export async function downloadExport(api: ApiClient, id: number, format: ExportFormat): Promise<string> {
  return (await saveDownload(api, `/api/versions/${id}/export?format=${format}`, `version-${id}-${format}`)).name;
}

/** Download the admin's backup of the store (`GET /api/versions/backup`, a `.tar.gz`). */
export async function downloadBackup(api: ApiClient): Promise<Saved> {
  return saveDownload(api, "/api/versions/backup", "vergecal-backup.tar.gz");
}

/** The import form's fields other than the file (empty ones are left out). */
export type ImportFields = Partial<Record<Exclude<keyof VersionImportForm, "file">, string>>;

/** Upload a calibration file as a new draft; the answer's JSON (a version plus `same_as`). */
export async function importFile(api: ApiClient, file: File, fields: ImportFields): Promise<unknown> {
  const form = new FormData();
  form.append("file", file, file.name);
  for (const [name, value] of Object.entries(fields)) {
    if (value !== undefined && value.trim() !== "") form.append(name, value.trim());
  }
  let response: Response;
  try {
    response = await fetch("/api/versions/import", { method: "POST", headers: authHeaders(api), body: form });
  } catch {
    throw new ApiError(0, errorLine(0, "", null));
  }
  if (!response.ok) await fail(response);
  return response.json();
}
