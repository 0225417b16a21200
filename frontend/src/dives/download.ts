// A download of a route that needs the token: fetch with the bearer header, then a blob handed
// to the browser as a file (a plain link cannot carry the header).
import type { ApiClient } from "../api/client";
import { errorLine } from "../api/errors";

/** Fetch `path` with the session's token and save it as `filename`; throws the server's line. */
export async function downloadWithToken(api: ApiClient, path: string, filename: string): Promise<number> {
  const token = api.session.token;
  let response: Response;
  try {
    response = await fetch(path, { headers: token ? { Authorization: `Bearer ${token}` } : {} });
  } catch {
    throw new Error(errorLine(0, "", null));
  }
  if (!response.ok) {
    let body: unknown = null;
    try {
      body = await response.json();
    } catch {
      body = null;
    }
    if (response.status === 401) void api.me().catch(() => undefined); // a dead session: log-in
    throw new Error(errorLine(response.status, response.statusText, body));
  }
  const blob = await response.blob();
  const url = URL.createObjectURL(blob);
  const link = document.createElement("a");
  link.href = url;
  link.download = filename;
  link.hidden = true;
  document.body.append(link);
  link.click();
  link.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10_000);
  return blob.size;
}
