// The top bar's words for one part of `GET /api/health` (docs/service.md): "cameras ok",
// "controller fault", and "controller SHUTDOWN latched" when the controller has latched its
// shutdown (only a controller reset clears it: the part's detail says how). Pure.

/** The label and whether the part works. */
export function partLabel(name: string, part: { ok: boolean; detail: string }): { text: string; ok: boolean } {
  if (part.ok) return { text: `${name} ok`, ok: true };
  if (part.detail.includes("SHUTDOWN latched")) return { text: `${name} SHUTDOWN latched`, ok: false };
  return { text: `${name} fault`, ok: false };
}

/** The sentence of a latched shutdown in a part's detail ("SHUTDOWN latched by ..."), or null. */
export function shutdownLine(detail: string): string | null {
  const at = detail.indexOf("SHUTDOWN latched");
  return at < 0 ? null : detail.slice(at);
}
