// Small DOM helpers of the Calibrate wizard's steps (views/calibrate.ts, calibrate/results.ts).
import type { ApiClient } from "../api/client";
import { ApiError } from "../api/errors";

/** The server's one line of an ApiError, or the error as text. */
export function message(error: unknown): string {
  return error instanceof ApiError ? error.message : String(error);
}

/** Put `text` in a status line, coloured by `tone`. */
export function say(element: HTMLElement, text: string, tone: "" | "ok" | "bad" | "warn" = ""): void {
  element.textContent = text;
  element.className = `cal-line ${tone}`;
}

/** GET an image route with the session's token into `img` (a blob URL; the old one revoked once
 * the new one decodes). Returns the response (its headers), or it when not ok (nothing shown). */
export async function loadImage(api: ApiClient, url: string, img: HTMLImageElement): Promise<Response> {
  const response = await fetch(url, { headers: { Authorization: `Bearer ${api.session.token ?? ""}` } });
  if (!response.ok) return response;
  const blob = URL.createObjectURL(await response.blob());
  const old = img.src;
  img.src = blob;
  await img.decode().catch(() => undefined);
  if (old.startsWith("blob:")) URL.revokeObjectURL(old);
  return response;
}
