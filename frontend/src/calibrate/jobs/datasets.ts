// The datasets of `GET /api/datasets` as the job forms show them (pure: no DOM, no fetch).
import type { DatasetPublic } from "../../api/types";

/** "dataset 12 · 13 pairs · upload of spots.zip by operator · 2026-12-15 03:10 · made v3, v4":
 * what a dataset picker's option says of one dataset (its origin is the dataset's notes). */
export function datasetLabel(d: DatasetPublic): string {
  const parts = [`dataset ${d.id}`, `${d.pair_count} pair${d.pair_count === 1 ? "" : "s"}`];
  if (d.notes.trim()) parts.push(d.notes.trim());
  parts.push(d.created_at.replace("T", " ").slice(0, 16));
  if (d.versions.length) parts.push(`made ${d.versions.map((v) => `v${v}`).join(", ")}`);
  return parts.join(" · ");
}

/** "13 pairs (01, 02, 03, …)": a dataset's pair names in a status line. */
export function pairsLine(pairs: string[], shown = 3): string {
  const head = pairs.slice(0, shown).join(", ");
  const more = pairs.length > shown ? ", …" : "";
  return `${pairs.length} pair${pairs.length === 1 ? "" : "s"}${pairs.length ? ` (${head}${more})` : ""}`;
}
