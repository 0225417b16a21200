// One readable line for a failed request, from the service's `detail` (docs/service.md): a string
// for most errors, a list of {loc, msg} for a 422 (FastAPI's validation shape).

/** A request that got an error answer (or none at all: `status` 0). */
export class ApiError extends Error {
  readonly status: number;

  constructor(status: number, message: string) {
    super(message);
    this.name = "ApiError";
    this.status = status;
  }
}

interface DetailItem {
  loc?: unknown;
  msg?: unknown;
}

/** `["body", "matcher", "block_size"]` -> `matcher.block_size` (the request part left out). */
function fieldName(loc: unknown): string {
  if (!Array.isArray(loc)) return "";
  const parts = loc.map(String);
  if (parts.length > 1 && ["body", "query", "path", "header"].includes(parts[0] ?? "")) {
    parts.shift();
  }
  return parts.join(".");
}

/** The `detail` of an error body as one line, or null when the body has none. */
export function detailLine(detail: unknown): string | null {
  if (typeof detail === "string") return detail.trim() || null;
  if (Array.isArray(detail)) {
    const lines = detail.map((item: DetailItem | unknown) => {
      if (item && typeof item === "object") {
        const { loc, msg } = item as DetailItem;
        const field = fieldName(loc);
        const text = typeof msg === "string" ? msg : JSON.stringify(msg ?? item);
        return field ? `${field}: ${text}` : text;
      }
      return String(item);
    });
    return lines.length ? lines.join("; ") : null;
  }
  if (detail && typeof detail === "object") return JSON.stringify(detail);
  return null;
}

/**
 * The line shown for an error answer.
 *
 * @param status HTTP status (0: no answer: the service is not reachable).
 * @param statusText the status line's text.
 * @param body the parsed JSON body, or the text when it was not JSON, or null.
 */
export function errorLine(status: number, statusText: string, body: unknown): string {
  if (status === 0) return "the service does not answer (network down or service stopped)";
  const detail =
    body && typeof body === "object" && "detail" in body
      ? detailLine((body as { detail: unknown }).detail)
      : null;
  if (detail) return detail;
  if (typeof body === "string" && body.trim() && body.length < 200 && !body.includes("<")) {
    return `${status} ${body.trim()}`;
  }
  return `${status} ${statusText || "error"}`.trim();
}
