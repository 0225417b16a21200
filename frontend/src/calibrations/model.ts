// The Calibrations view's pure logic: version objects read from the API's JSON (the routes of
// /api/versions answer plain objects, docs/versions_api.md), filters, the lineage tree, the one
// metric a row shows, and the sentences of the confirm step. No DOM here (vitest runs it in node).
import type { components, operations } from "../api/schema";
import { warningsText } from "../calibrate/logic";

/** A slot of the store (rig, kind, medium: one active version each), from the generated schema. */
export type VersionSlot = components["schemas"]["Slot"];
/** The import form's fields (multipart), from the generated schema. */
export type VersionImportForm = components["schemas"]["Body_import_version_api_versions_import_post"];

export type VersionQuery = NonNullable<operations["list_versions_api_versions_get"]["parameters"]["query"]>;
export type Kind = VersionSlot["kind"];
export type Medium = VersionSlot["medium"];
export type State = NonNullable<VersionQuery["state"]>;
export type Method = NonNullable<VersionQuery["method"]>;

export const KINDS: readonly Kind[] = ["stereo", "intrinsics", "verged_model", "underwater", "distance_curve"];
export const MEDIA: readonly Medium[] = ["air", "water"];
export const STATES: readonly State[] = ["draft", "approved", "active", "retired"];
export const METHODS: readonly Method[] = ["chessboard", "scale", "maris", "refractive", "verged_prediction", "imported"];
export const EXPORT_FORMATS = ["opencv", "ros", "kalibr", "json"] as const;
export type ExportFormat = (typeof EXPORT_FORMATS)[number];

/** A version object (`id rig kind medium method state parent created_at created_by verge_steps ...`). */
export interface Version {
  id: number;
  rig: string;
  kind: string;
  medium: string;
  method: string;
  state: string;
  parent: number | null;
  created_at: string;
  created_by: string;
  verge_steps: number | null;
  dataset: number | null;
  notes: string;
}

/** A version with its calibration document and metrics (`GET /api/versions/{id}`). */
export interface VersionDetail extends Version {
  parameters: Record<string, unknown>;
  metrics: Record<string, unknown>;
}

function str(value: unknown, fallback = ""): string {
  return typeof value === "string" ? value : fallback;
}

function intOrNull(value: unknown): number | null {
  return typeof value === "number" && Number.isFinite(value) ? value : null;
}

function record(value: unknown): Record<string, unknown> {
  return value !== null && typeof value === "object" && !Array.isArray(value) ? (value as Record<string, unknown>) : {};
}

/** A version object of the API's JSON, or null when it is not one (no numeric id). */
export function parseVersion(value: unknown): Version | null {
  const o = record(value);
  const id = intOrNull(o.id);
  if (id === null) return null;
  return {
    id,
    rig: str(o.rig),
    kind: str(o.kind),
    medium: str(o.medium),
    method: str(o.method),
    state: str(o.state),
    parent: intOrNull(o.parent),
    created_at: str(o.created_at),
    created_by: str(o.created_by),
    verge_steps: intOrNull(o.verge_steps),
    dataset: intOrNull(o.dataset),
    notes: str(o.notes),
  };
}

export function parseVersions(value: unknown): Version[] {
  return (Array.isArray(value) ? value : []).map(parseVersion).filter((v): v is Version => v !== null);
}

export function parseDetail(value: unknown): VersionDetail | null {
  const version = parseVersion(value);
  if (version === null) return null;
  const o = record(value);
  return { ...version, parameters: record(o.parameters), metrics: record(o.metrics) };
}

/** The filter form's values (empty string: any). */
export interface Filters {
  rig: string;
  kind: string;
  medium: string;
  state: string;
  method: string;
  since: string;
  until: string;
}

export const NO_FILTERS: Filters = { rig: "", kind: "", medium: "", state: "", method: "", since: "", until: "" };

/** The query of `GET /api/versions` for the filters (empty ones left out), the newest `limit`. */
export function filterQuery(filters: Filters, limit = 200): Record<string, string | number> {
  const query: Record<string, string | number> = { limit };
  for (const [name, value] of Object.entries(filters)) {
    const text = value.trim();
    if (text) query[name] = text;
  }
  return query;
}

/** "draft" -> the pill's class (coloured by state). */
export function stateClass(state: string): string {
  return STATES.includes(state as State) ? `state-${state}` : "state-unknown";
}

/** `-2 steps` / `0 steps` / `none recorded` (negative converges). */
export function vergeLabel(steps: number | null): string {
  if (steps === null) return "none recorded";
  return `${steps} step${Math.abs(steps) === 1 ? "" : "s"}`;
}

/** `2026-12-15 01:58 UTC` from an ISO date-time (the text itself when it does not parse). */
export function timeLabel(iso: string): string {
  const when = new Date(iso);
  if (Number.isNaN(when.getTime())) return iso;
  return `${when.toISOString().slice(0, 16).replace("T", " ")} UTC`;
}

const METRIC_UNITS: [RegExp, string][] = [
  [/_px$/, "px"],
  [/_mm$/, "mm"],
  [/_m$/, "m"],
  [/_deg$/, "°"],
  [/_s$/, "s"],
  [/(_pct|_percent)$/, "%"],
];

/** The unit of a metric from its name (`rms_px` -> px), "" when the name gives none. */
export function unitOf(name: string): string {
  for (const [pattern, unit] of METRIC_UNITS) if (pattern.test(name)) return unit;
  return "";
}

/** `0.200 px`: a number with the unit its name gives. */
export function metricText(name: string, value: unknown): string {
  if (typeof value !== "number" || !Number.isFinite(value)) return value === null || value === undefined ? "–" : String(value);
  const unit = unitOf(name);
  const digits = Math.abs(value) >= 100 ? 1 : Math.abs(value) >= 1 ? 2 : 3;
  return value.toFixed(digits) + (unit === "%" || unit === "°" ? unit : unit ? ` ${unit}` : "");
}

/** The numeric metrics, flattened (`left.rms_px`), in the document's order. */
export function flatMetrics(metrics: Record<string, unknown>, prefix = ""): [string, number][] {
  const out: [string, number][] = [];
  for (const [name, value] of Object.entries(metrics)) {
    if (typeof value === "number" && Number.isFinite(value)) out.push([prefix + name, value]);
    else if (value !== null && typeof value === "object" && !Array.isArray(value))
      out.push(...flatMetrics(value as Record<string, unknown>, `${prefix}${name}.`));
  }
  return out;
}

/** The metric a row shows: `rms_px` when there is one, else the first numeric metric. */
export function keyMetric(metrics: Record<string, unknown>): [string, number] | null {
  const flat = flatMetrics(metrics);
  return flat.find(([name]) => name === "rms_px") ?? flat.find(([name]) => name.endsWith("rms_px")) ?? flat[0] ?? null;
}

/** The slot (rig, kind, medium) of a version, as the rollback and history routes take it. */
export function slotOf(v: Pick<Version, "rig" | "kind" | "medium">): VersionSlot {
  return { rig: v.rig, kind: v.kind as Kind, medium: v.medium as Medium };
}

/** "the water stereo calibration of rig tank": the slot a version belongs to. */
export function slotName(v: Pick<Version, "rig" | "kind" | "medium">): string {
  return `the ${v.medium} ${v.kind.replace(/_/g, " ")} calibration of rig ${v.rig}`;
}

export type Change = "approve" | "activate" | "retire" | "rollback" | "delete";

/** Which changes a version's state allows (what the store accepts, docs/store.md). */
export function changesFor(state: string): Change[] {
  switch (state) {
    case "draft":
      return ["approve", "activate", "retire", "delete"];
    case "approved":
      return ["activate", "retire"];
    case "active":
      return ["retire", "rollback"];
    case "retired":
      return ["activate"];
    default:
      return [];
  }
}

/**
 * The sentence of the confirm step, naming what changes: `activate v7 as the water stereo
 * calibration of rig tank: replaces v5`. `active` is the slot's active version (null: none),
 * `previous` the one a roll back would bring back (null: not known).
 */
export function confirmText(change: Change, v: Version, active: number | null, previous: number | null = null): string {
  const slot = slotName(v);
  switch (change) {
    case "approve":
      return `approve v${v.id} (draft → approved) for ${slot}; it does not become active`;
    case "activate": {
      const approve = v.state === "draft" ? " (approving the draft)" : "";
      if (active === v.id) return `v${v.id} is active already`;
      const replaces = active === null ? "none is active now" : `replaces v${active}, which retires`;
      return `activate v${v.id}${approve} as ${slot}: ${replaces}`;
    }
    case "retire":
      return v.state === "active"
        ? `retire v${v.id}, the active one: ${slot} is left with none active`
        : `retire v${v.id} (${v.state}) of ${slot}`;
    case "delete":
      return `delete draft v${v.id} of ${slot} and its dataset (refused when a version derives from it)`;
    case "rollback": {
      const back = previous === null ? "the version active before it returns" : `v${previous} returns`;
      return `roll back ${slot}: v${v.id} retires, ${back}`;
    }
  }
}

/** The button labels. */
export const CHANGE_LABEL: Record<Change, string> = {
  approve: "Approve",
  activate: "Activate",
  retire: "Retire",
  rollback: "Roll back",
  delete: "Delete draft",
};

/** The version a roll back of the slot returns to: the `previous` of the newest activation. */
export function rollbackTarget(history: unknown): number | null {
  const rows = (Array.isArray(history) ? history : []).map(record);
  for (let i = rows.length - 1; i >= 0; i--) {
    const row = rows[i] as Record<string, unknown>;
    if (row.action === "activate" || row.action === "rollback") return intOrNull(row.previous);
  }
  return null;
}

/** A node of the lineage tree. */
export interface TreeNode {
  version: Version;
  children: TreeNode[];
}

/**
 * The lineage as a tree (`GET /api/versions/{id}/lineage`: ancestors = itself, its parent, ...;
 * descendants by id): the root is the oldest ancestor, children by `parent`, in id order.
 */
export function lineageTree(ancestors: Version[], descendants: Version[]): TreeNode | null {
  const all = new Map<number, Version>();
  for (const v of [...ancestors, ...descendants]) all.set(v.id, v);
  const root = ancestors[ancestors.length - 1];
  if (root === undefined) return null;
  const nodes = new Map<number, TreeNode>();
  for (const v of all.values()) nodes.set(v.id, { version: v, children: [] });
  for (const node of [...nodes.values()].sort((a, b) => a.version.id - b.version.id)) {
    const parent = node.version.parent === null ? undefined : nodes.get(node.version.parent);
    if (parent && node.version.id !== root.id) parent.children.push(node);
  }
  return nodes.get(root.id) ?? null;
}

/** A diff row (`parameters` and `metrics` of `GET /api/versions/{a}/diff/{b}`). */
export interface DiffRow {
  name: string;
  a: number | null;
  b: number | null;
  delta: number | null;
  unit: string;
}

export interface RangeRow {
  distance_m: number;
  z_b_m: number;
  change_m: number;
  percent: number;
}

export interface Diff {
  a: number;
  b: number;
  warnings: string[];
  parameters: DiffRow[];
  metrics: DiffRow[];
  range_changes: RangeRow[];
}

function num(value: unknown): number | null {
  return typeof value === "number" && Number.isFinite(value) ? value : null;
}

function rows(value: unknown): DiffRow[] {
  return (Array.isArray(value) ? value : []).map(record).map((r) => ({
    name: str(r.name),
    a: num(r.a),
    b: num(r.b),
    delta: num(r.delta),
    unit: str(r.unit),
  }));
}

export function parseDiff(value: unknown): Diff {
  const o = record(value);
  return {
    a: intOrNull(o.a) ?? 0,
    b: intOrNull(o.b) ?? 0,
    warnings: (Array.isArray(o.warnings) ? o.warnings : []).map(String),
    parameters: rows(o.parameters),
    metrics: rows(o.metrics),
    range_changes: (Array.isArray(o.range_changes) ? o.range_changes : []).map(record).map((r) => ({
      distance_m: num(r.distance_m) ?? 0,
      z_b_m: num(r.z_b_m) ?? 0,
      change_m: num(r.change_m) ?? 0,
      percent: num(r.percent) ?? 0,
    })),
  };
}

/** A row's value with its unit (`1625.00 px`, `-0.120`, `0.50°`): "–" when missing. */
export function valueText(value: number | null, unit: string): string {
  if (value === null) return "–";
  const digits = Math.abs(value) >= 100 ? 2 : Math.abs(value) >= 1 ? 3 : 4;
  const u = unit === "deg" ? "°" : unit;
  return value.toFixed(digits) + (u === "°" ? u : u ? ` ${u}` : "");
}

/** The change with its sign (`+2.900 mm`); "0" for none. */
export function deltaText(delta: number | null, unit: string): string {
  if (delta === null) return "–";
  if (Math.abs(delta) < 1e-12) return "0";
  return (delta > 0 ? "+" : "") + valueText(delta, unit);
}

/** `1.010 m (+10 mm, +1.00 %)`: what B reads for a point A puts at `distance_m`. */
export function rangeText(r: RangeRow): string {
  const mm = r.change_m * 1000;
  const sign = (x: number) => (x > 0 ? "+" : x < 0 ? "" : "±");
  return `${r.z_b_m.toFixed(3)} m (${sign(mm)}${mm.toFixed(0)} mm, ${sign(r.percent)}${r.percent.toFixed(2)} %)`;
}

/** The rows that changed (|delta| above a tiny tolerance) first, then the others. */
export function changedFirst(list: DiffRow[]): DiffRow[] {
  const changed = (r: DiffRow) => r.delta === null || Math.abs(r.delta) > 1e-9;
  return [...list.filter(changed), ...list.filter((r) => !changed(r))];
}

/** A short summary of a stereo document: image size, baseline, fx of each camera, model. */
export function parameterSummary(parameters: Record<string, unknown>): [string, string][] {
  const out: [string, string][] = [];
  const size = parameters.image_size;
  if (Array.isArray(size) && size.length === 2) out.push(["image size", `${size[0]} × ${size[1]} px`]);
  if (typeof parameters.model === "string") out.push(["model", parameters.model]);
  const baseline = num(parameters.baseline_m);
  if (baseline !== null) out.push(["baseline", `${(baseline * 1000).toFixed(1)} mm`]);
  for (const side of ["left", "right"]) {
    const camera = record(parameters[side]);
    const K = camera.K;
    if (Array.isArray(K) && Array.isArray(K[0]) && Array.isArray(K[1])) {
      const fx = num(K[0][0]);
      const fy = num(K[1][1]);
      if (fx !== null && fy !== null) out.push([`${side} focal`, `${fx.toFixed(1)} / ${fy.toFixed(1)} px`]);
    }
    const dist = camera.dist;
    if (Array.isArray(dist) && dist.length) out.push([`${side} distortion`, dist.slice(0, 5).map((d) => (typeof d === "number" ? d.toFixed(3) : "?")).join(", ")]);
  }
  const positions = parameters.verged_positions;
  if (Array.isArray(positions)) out.push(["verge positions", `${positions.length}`]);
  const underwater = record(parameters.underwater);
  if (typeof underwater.method === "string") out.push(["underwater method", underwater.method]);
  return out;
}

/** A row of `GET /api/versions`: a version and the summary of its metrics (generated schema). */
export type VersionRow = components["schemas"]["VersionRow"];
/** An activation record of a slot (`GET /api/versions/history`, generated schema). */
export type Activation = components["schemas"]["ActivationPublic"];

/** The version a `#/calibrations/7` address names, or null (`#/calibrations`, anything else). */
export function versionOfHash(hash: string): number | null {
  const match = /^#\/?calibrations\/(\d{1,10})\/?$/.exec(hash.trim());
  const id = match ? Number(match[1]) : NaN;
  return Number.isSafeInteger(id) && id >= 1 ? id : null;
}

/** The address of a version (`#/calibrations/7`), or of the view without one. */
export function versionHash(id: number | null): string {
  return id === null ? "#/calibrations" : `#/calibrations/${id}`;
}

/** A line of a slot's activation history. */
export interface HistoryLine {
  at: string;
  action: Activation["action"];
  version: number;
  text: string;
}

/**
 * The slot's activation records as sentences, newest first: "v7 activated by lab (v5 retired)",
 * "rolled back to v3 by lab (v4 retired)", "v7 retired by lab: none active after it".
 */
export function historyLines(rows: readonly Activation[]): HistoryLine[] {
  return [...rows].reverse().map((r) => {
    let text: string;
    if (r.action === "retire") text = `v${r.version} retired by ${r.by}: none active after it`;
    else {
      const before = r.previous === null ? "none was active" : `v${r.previous} retired`;
      text = r.action === "rollback" ? `rolled back to v${r.version} by ${r.by} (${before})` : `v${r.version} activated by ${r.by} (${before})`;
    }
    return { at: r.at, action: r.action, version: r.version, text };
  });
}

/** The RMS cell of a row from the list's metric summary: `0.200 px`, `1.50 % (rmse_percent)`, `–`. */
export function rowMetricText(summary: Record<string, number> | undefined): string {
  const key = keyMetric(summary ?? {});
  return key ? `${metricText(key[0], key[1])}${key[0] === "rms_px" ? "" : ` (${key[0]})`}` : "–";
}

/** The confirm sentence with the version's warnings named (approve and activate only):
 * `... · v1 has 2 warnings: a; b. Activate anyway?`; the sentence alone when there are none. */
export function confirmWithWarnings(change: Change, text: string, id: number, warnings: string[]): string {
  const named = warningsText(id, warnings);
  if (!named || (change !== "approve" && change !== "activate")) return text;
  return `${text} · ${named}. ${CHANGE_LABEL[change]} anyway?`;
}

/** The import form's own check of its number fields (the browser's check would block the submit
 * with a tooltip and leave the old line): "" when they are fine, else one line for the field. */
export function importFieldError(fields: { verge_steps: string; parent: string }): string {
  const steps = fields.verge_steps.trim();
  if (steps !== "" && !(/^-?\d+$/.test(steps) && Math.abs(Number(steps)) <= 10000))
    return `verge position: a whole number of steps from -10000 to 10000 (negative converges), not ${steps}`;
  const parent = fields.parent.trim();
  if (parent !== "" && !(/^\d+$/.test(parent) && Number(parent) >= 1)) return `parent version: a version number (1 or more), not ${parent}`;
  return "";
}
