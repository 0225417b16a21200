// Calibrations: the versions of the store per rig (table with filters, the active ones marked), a
// version's detail (parameters, metrics with units, notes, dataset, lineage tree), the diff of two
// versions (units, range change at 1/2/3 m, warnings first), approve / activate / retire / roll
// back with a confirm step naming what changes (lab and admin), export downloads in every format,
// and the import of a calibration file; the slot's activation history, a deep link to one version
// (`#/calibrations/7`) and the admin's backup download (docs/versions_api.md).
import "../calibrations/calibrations.css";
import { ApiError } from "../api/errors";
import {
  CHANGE_LABEL,
  changedFirst,
  changesFor,
  confirmText,
  confirmWithWarnings,
  importFieldError,
  deltaText,
  EXPORT_FORMATS,
  filterQuery,
  flatMetrics,
  historyLines,
  KINDS,
  lineageTree,
  MEDIA,
  METHODS,
  metricText,
  NO_FILTERS,
  parameterSummary,
  parseDetail,
  parseDiff,
  parseVersion,
  parseVersions,
  rangeText,
  rollbackTarget,
  rowMetricText,
  slotName,
  slotOf,
  STATES,
  stateClass,
  timeLabel,
  valueText,
  vergeLabel,
  versionHash,
  versionOfHash,
  type Change,
  type Diff,
  type Filters,
  type TreeNode,
  type Version,
  type VersionDetail,
  type VersionRow,
} from "../calibrations/model";
import { downloadBackup, downloadExport, importFile } from "../calibrations/transfer";
import { metricWarnings, warningsText } from "../calibrate/logic";
import { h, replace } from "../dom";
import type { View } from "./view";

function errorText(error: unknown): string {
  return error instanceof ApiError ? error.message : String(error);
}

function pill(state: string): HTMLElement {
  return h("span", { class: `pill version-state ${stateClass(state)}`, "data-testid": "version-state" }, state);
}

function select(name: string, label: string, options: readonly string[]): HTMLLabelElement {
  return h(
    "label",
    {},
    label,
    h("select", { name }, h("option", { value: "" }, "any"), ...options.map((o) => h("option", { value: o }, o.replace(/_/g, " ")))),
  );
}

function message(): HTMLElement {
  return h("p", { class: "form-message", role: "status" });
}

function say(element: HTMLElement, text: string, kind: "pending" | "done" | "error"): void {
  element.textContent = text;
  element.className = `form-message ${kind}`;
}

export const calibrationsView: View = {
  id: "calibrations",
  title: "Calibrations",
  mount(root, context) {
    const manage = context.may("versions.manage");
    let alive = true;
    let filters: Filters = { ...NO_FILTERS };
    let versions: Version[] = [];
    let selected: number | null = null;
    const compare: number[] = [];
    const details = new Map<number, VersionDetail>();
    /** The versions whose detail showed warnings (the list's `warning_count` marks the others): ⚠. */
    const marked = new Set<number>();
    let summaries = new Map<number, Record<string, number>>();

    // ---- filters
    const filterForm = h(
      "form",
      { class: "panel version-filters", "data-testid": "version-filters" },
      h("label", {}, "rig", h("input", { name: "rig", list: "version-rigs", placeholder: "any", autocomplete: "off" })),
      h("datalist", { id: "version-rigs" }),
      select("kind", "kind", KINDS),
      select("medium", "medium", MEDIA),
      select("state", "state", STATES),
      select("method", "method", METHODS),
      h("label", {}, "from", h("input", { name: "since", type: "date" })),
      h("label", {}, "to", h("input", { name: "until", type: "date" })),
      h("button", { type: "reset", class: "quiet" }, "Clear"),
    );
    const rigList = filterForm.querySelector("datalist") as HTMLDataListElement;
    const readFilters = (): Filters => {
      const data = new FormData(filterForm);
      const value = (n: string) => String(data.get(n) ?? "");
      return { rig: value("rig"), kind: value("kind"), medium: value("medium"), state: value("state"), method: value("method"), since: value("since"), until: value("until") };
    };
    let filterTimer: ReturnType<typeof setTimeout> | undefined;
    const onFilter = () => {
      clearTimeout(filterTimer);
      filterTimer = setTimeout(() => {
        filters = readFilters();
        void load();
      }, 250);
    };
    filterForm.addEventListener("input", onFilter);
    filterForm.addEventListener("change", onFilter);
    filterForm.addEventListener("reset", () => setTimeout(onFilter, 0));
    filterForm.addEventListener("submit", (e) => e.preventDefault());

    // ---- table
    const listState = h("p", { class: "muted", "data-testid": "versions-state" }, "loading versions…");
    const tbody = h("tbody");
    const table = h(
      "table",
      { class: "versions", "data-testid": "versions-table" },
      h(
        "thead",
        {},
        h("tr", {}, ...["diff", "version", "rig", "kind", "method", "medium", "verge", "state", "created", "RMS"].map((t) => h("th", {}, t))),
      ),
      tbody,
    );
    const compareNote = h("p", { class: "muted small", "data-testid": "compare-note" }, "Tick two versions to compare them.");
    const listPanel = h("section", { class: "panel versions-list" }, h("h2", {}, "Versions (newest first)"), listState, h("div", { class: "table-scroll" }, table), compareNote);

    // ---- detail and diff
    const detailPanel = h("section", { class: "panel version-detail", "data-testid": "version-detail" }, h("p", { class: "muted" }, "Pick a version to see its details."));
    const diffPanel = h("section", { class: "panel version-diff", "data-testid": "version-diff", hidden: true });

    // ---- import (lab, admin)
    const importPanel = manage ? buildImport() : null;
    // ---- backup (admin)
    const backupPanel = context.may("versions.backup") ? buildBackup() : null;

    root.append(
      h(
        "section",
        { class: "calibrations", "data-testid": "view-calibrations" },
        filterForm,
        listPanel,
        h("div", { class: "calibrations-main" }, detailPanel, diffPanel),
        importPanel,
        backupPanel,
      ),
    );

    function metricCell(v: Version): HTMLElement {
      return h("td", { class: "num", "data-testid": "version-metric" }, rowMetricText(summaries.get(v.id)));
    }

    function renderTable(): void {
      const rows = [...versions].reverse();
      listState.textContent = rows.length
        ? `${rows.length} version${rows.length === 1 ? "" : "s"}${rows.length >= 200 ? " (the newest 200: narrow the filters)" : ""}`
        : "No versions pass these filters.";
      replace(
        tbody,
        ...rows.map((v) => {
          const box = h("input", { type: "checkbox", "aria-label": `compare v${v.id}`, "data-testid": `compare-${v.id}` });
          box.checked = compare.includes(v.id);
          box.addEventListener("click", (e) => e.stopPropagation());
          box.addEventListener("change", () => toggleCompare(v.id, box.checked));
          const row = h(
            "tr",
            {
              class: `${v.state === "active" ? "is-active" : ""} ${v.id === selected ? "is-selected" : ""}`,
              "data-testid": `version-row-${v.id}`,
              tabindex: 0,
            },
            h("td", {}, box),
            h("td", { class: "vid" }, `v${v.id}`, v.state === "active" ? h("span", { class: "in-use small" }, " in use") : null, (marked.has(v.id) || (summaries.get(v.id)?.warning_count ?? 0) > 0) ? h("span", { class: "warn-mark", title: "this version has warnings", "data-testid": `warn-mark-${v.id}` }, " ⚠") : null),
            h("td", {}, v.rig),
            h("td", {}, v.kind.replace(/_/g, " ")),
            h("td", {}, v.method.replace(/_/g, " ")),
            h("td", {}, v.medium),
            h("td", { class: "num" }, vergeLabel(v.verge_steps)),
            h("td", {}, pill(v.state)),
            h("td", { class: "small created" }, `${v.created_by} · `, h("span", { class: "muted" }, timeLabel(v.created_at))),
            metricCell(v),
          );
          row.addEventListener("click", () => void pick(v.id));
          row.addEventListener("keydown", (e) => {
            if ((e as KeyboardEvent).key === "Enter") void pick(v.id);
          });
          return row;
        }),
      );
      const rigs = [...new Set(versions.map((v) => v.rig))].sort();
      if (!filters.rig) replace(rigList, ...rigs.map((r) => h("option", { value: r })));
    }

    async function load(): Promise<void> {
      try {
        const answer: VersionRow[] = await context.api.get("/api/versions", { query: filterQuery(filters) });
        if (!alive) return;
        versions = parseVersions(answer);
        summaries = new Map(answer.map((r) => [r.id, r.metrics]));
        renderTable();
      } catch (error) {
        if (alive) listState.textContent = `Could not read the versions: ${errorText(error)}`;
      }
    }

    const pending = new Map<number, Promise<VersionDetail>>();
    function detail(id: number, fresh = false): Promise<VersionDetail> {
      const known = details.get(id);
      if (known && !fresh) return Promise.resolve(known);
      const asked = pending.get(id);
      if (asked && !fresh) return asked;
      const request = context.api.get("/api/versions/{version_id}", { params: { version_id: id } }).then((answer) => {
        const parsed = parseDetail(answer);
        if (parsed === null) throw new Error(`version ${id}: not a version object`);
        details.set(id, parsed);
        return parsed;
      });
      pending.set(id, request);
      void request.finally(() => pending.delete(id)).catch(() => undefined);
      return request;
    }

    function toggleCompare(id: number, on: boolean): void {
      const at = compare.indexOf(id);
      if (on && at < 0) compare.push(id);
      if (!on && at >= 0) compare.splice(at, 1);
      while (compare.length > 2) compare.shift();
      renderTable();
      void showDiff();
    }

    // ---- detail panel
    async function pick(id: number, note?: string): Promise<void> {
      selected = id;
      if (window.location.hash !== versionHash(id)) window.history.replaceState(null, "", versionHash(id));
      renderTable();
      replace(detailPanel, h("p", { class: "muted" }, `loading v${id}…`));
      try {
        const [d, lineage] = await Promise.all([
          detail(id, true),
          context.api.get("/api/versions/{version_id}/lineage", { params: { version_id: id } }),
        ]);
        if (!alive || selected !== id) return;
        renderDetail(d, lineage as Record<string, unknown>, note);
      } catch (error) {
        if (alive) replace(detailPanel, h("p", { class: "form-message error" }, `v${id}: ${errorText(error)}`));
      }
    }

    function renderDetail(d: VersionDetail, lineage: Record<string, unknown>, note?: string): void {
      const facts: [string, string][] = [
        ["rig", d.rig],
        ["kind", d.kind.replace(/_/g, " ")],
        ["method", d.method.replace(/_/g, " ")],
        ["medium", d.medium],
        ["verge position", vergeLabel(d.verge_steps)],
        ["created", `${timeLabel(d.created_at)} by ${d.created_by}`],
        ["parent", d.parent === null ? "none" : `v${d.parent}`],
        ["dataset", d.dataset === null ? "none" : `#${d.dataset}`],
        ...parameterSummary(d.parameters),
      ];
      const metrics = flatMetrics(d.metrics);
      const tree = lineageTree(parseVersions(lineage.ancestors), parseVersions(lineage.descendants));
      const actionLine = message();
      const confirmBox = h("div", { class: "confirm", "data-testid": "confirm", hidden: true });
      const historyBox = h("div", { class: "slot-history", "data-testid": "slot-history" }, h("p", { class: "muted" }, "reading the history…"));
      if (note) say(actionLine, note, "done");
      replace(
        detailPanel,
        h(
          "div",
          { class: "detail-head" },
          h("span", { class: "detail-title", "data-testid": "detail-title" }, `v${d.id}`),
          pill(d.state),
          d.state === "active" ? h("strong", { class: "in-use" }, "in use for " + d.medium) : null,
          h("a", { class: "small deep-link", href: versionHash(d.id), "data-testid": "detail-link", title: "the address of this version" }, `link: ${versionHash(d.id)}`),
        ),
        warningsBox(d),
        manage ? actions(d, actionLine, confirmBox) : null,
        confirmBox,
        actionLine,
        h("dl", { class: "facts" }, ...facts.flatMap(([k, v]) => [h("dt", {}, k), h("dd", {}, v)])),
        h("h2", {}, "Metrics"),
        metrics.length
          ? h("dl", { class: "facts metrics", "data-testid": "detail-metrics" }, ...metrics.flatMap(([k, v]) => [h("dt", {}, k), h("dd", {}, metricText(k, v))]))
          : h("p", { class: "muted" }, "no metrics recorded"),
        h("h2", {}, "Notes"),
        h("p", { class: "notes", "data-testid": "detail-notes" }, d.notes || "none"),
        h("h2", {}, "Activation history"),
        historyBox,
        h("h2", {}, "Lineage"),
        tree ? h("ul", { class: "lineage", "data-testid": "lineage" }, treeItem(tree, d.id)) : h("p", { class: "muted" }, "none"),
        h("h2", {}, "Export"),
        exports(d),
      );
      void showHistory(d, historyBox);
    }

    async function showHistory(d: Version, box: HTMLElement): Promise<void> {
      try {
        const rows = await context.api.get("/api/versions/history", { query: slotOf(d) });
        if (!alive) return;
        const lines = historyLines(rows);
        replace(
          box,
          h("p", { class: "small muted" }, `${slotName(d)}, newest first`),
          lines.length
            ? h(
                "ol",
                { class: "history", "data-testid": "history-lines" },
                ...lines.map((line) =>
                  h(
                    "li",
                    { class: `history-${line.action} ${line.version === d.id ? "is-this" : ""}` },
                    h("span", { class: "when small" }, timeLabel(line.at)),
                    h("span", { class: "what" }, line.text),
                  ),
                ),
              )
            : h("p", { class: "muted", "data-testid": "history-none" }, "never activated: no version of this slot has been active"),
        );
      } catch (error) {
        if (alive) replace(box, h("p", { class: "form-message error" }, `history: ${errorText(error)}`));
      }
    }

    function treeItem(node: TreeNode, current: number): HTMLElement {
      const v = node.version;
      const label = h(
        "button",
        { type: "button", class: `node ${v.id === current ? "current" : ""}`, "data-testid": `lineage-${v.id}` },
        `v${v.id}`,
        h("span", { class: `dot ${stateClass(v.state)}` }),
        h("span", { class: "small muted" }, `${v.state} · ${v.medium}`),
      );
      label.addEventListener("click", () => void pick(v.id));
      return h("li", {}, label, node.children.length ? h("ul", {}, ...node.children.map((c) => treeItem(c, current))) : null);
    }

    /** The version's warnings (`metrics.warnings`), amber, above its actions; null when none. */
    function warningsBox(d: VersionDetail): HTMLElement | null {
      const warnings = metricWarnings(d.metrics);
      if (!warnings.length) return null;
      marked.add(d.id);
      markRow(d.id);
      return h(
        "div",
        { class: "version-warnings", "data-testid": "detail-warnings", role: "alert" },
        h("p", { class: "big" }, `⚠ ${warningsText(d.id, warnings).replace(/:.*$/, "")}`),
        h("ul", {}, ...warnings.map((w) => h("li", {}, w))),
      );
    }

    /** Mark a listed version whose detail has warnings (the list carries no warnings). */
    function markRow(id: number): void {
      const cell = tbody.querySelector(`[data-testid="version-row-${id}"] td.vid`);
      if (cell && !cell.querySelector(".warn-mark")) cell.append(h("span", { class: "warn-mark", title: "this version has warnings", "data-testid": `warn-mark-${id}` }, " ⚠"));
    }

    // ---- state changes (lab, admin)
    function actions(d: VersionDetail, line: HTMLElement, confirmBox: HTMLElement): HTMLElement {
      const bar = h("div", { class: "actions" });
      for (const change of changesFor(d.state)) {
        const button = h(
          "button",
          { type: "button", class: change === "activate" ? "primary" : change === "delete" ? "danger" : "quiet", "data-control": `version-${change}` },
          CHANGE_LABEL[change],
        );
        button.addEventListener("click", () => void askConfirm(change, d, line, confirmBox));
        bar.append(button);
      }
      return bar;
    }

    async function askConfirm(change: Change, d: Version, line: HTMLElement, box: HTMLElement): Promise<void> {
      say(line, "checking what this changes…", "pending");
      let active: number | null = null;
      let previous: number | null = null;
      try {
        const slotQuery = slotOf(d);
        const current = parseVersions(await context.api.get("/api/versions", { query: { ...slotQuery, state: "active" } }));
        active = current[0]?.id ?? null;
        if (change === "rollback")
          previous = rollbackTarget(await context.api.get("/api/versions/history", { query: slotQuery }));
      } catch (error) {
        say(line, errorText(error), "error");
        return;
      }
      say(line, "", "done");
      const yes = h("button", { type: "button", class: "primary", "data-control": "version-confirm" }, `Yes, ${CHANGE_LABEL[change].toLowerCase()}`);
      const no = h("button", { type: "button", class: "quiet" }, "Cancel");
      const warnings = metricWarnings((d as Partial<VersionDetail>).metrics);
      const text = confirmWithWarnings(change, confirmText(change, d, active, previous), d.id, warnings);
      replace(box, h("p", { class: `big${warnings.length ? " warn" : ""}`, "data-testid": "confirm-text" }, text), h("div", { class: "actions" }, yes, no));
      box.hidden = false;
      no.addEventListener("click", () => {
        box.hidden = true;
      });
      yes.addEventListener("click", () => void run(change, d, line, box, yes));
    }

    async function run(change: Change, d: Version, line: HTMLElement, box: HTMLElement, button: HTMLButtonElement): Promise<void> {
      button.disabled = true;
      say(line, `${CHANGE_LABEL[change]}: sending…`, "pending");
      try {
        let answer: unknown;
        const params = { params: { version_id: d.id } };
        if (change === "approve") answer = await context.api.post("/api/versions/{version_id}/approve", undefined, params);
        else if (change === "activate") answer = await context.api.post("/api/versions/{version_id}/activate", undefined, params);
        else if (change === "retire") answer = await context.api.post("/api/versions/{version_id}/retire", undefined, params);
        else if (change === "rollback") answer = await context.api.post("/api/versions/rollback", slotOf(d));
        else {
          await context.api.request("delete", "/api/versions/{version_id}", params);
          box.hidden = true;
          selected = null;
          window.history.replaceState(null, "", versionHash(null));
          details.delete(d.id);
          compare.splice(0, compare.length, ...compare.filter((id) => id !== d.id));
          await load();
          void showDiff();
          replace(detailPanel, h("p", { class: "form-message done" }, `done: draft v${d.id} deleted`));
          return;
        }
        const o = (answer ?? {}) as Record<string, unknown>;
        const changed = parseVersion(o.version);
        const activation = (o.activation ?? {}) as Record<string, unknown>;
        const prev = typeof activation.previous === "number" ? ` (v${activation.previous} retired)` : "";
        const target = changed ?? d;
        const note = `done: v${target.id} is now ${target.state}${change === "activate" || change === "rollback" ? prev : ""}`;
        box.hidden = true;
        await load();
        await pick(target.id, note);
      } catch (error) {
        button.disabled = false;
        say(line, errorText(error), "error");
      }
    }

    // ---- exports (every user)
    function exports(d: Version): HTMLElement {
      const line = message();
      line.setAttribute("data-testid", "export-message");
      const buttons = EXPORT_FORMATS.map((format) => {
        const button = h("button", { type: "button", class: "quiet", "data-testid": `export-${format}` }, format);
        button.addEventListener("click", async () => {
          button.disabled = true;
          say(line, `${format}: downloading…`, "pending");
          try {
            say(line, `downloaded ${await downloadExport(context.api, d.id, format)}`, "done");
          } catch (error) {
            say(line, `${format}: ${errorText(error)}`, "error");
          } finally {
            button.disabled = false;
          }
        });
        return button;
      });
      return h("div", { class: "exports" }, h("div", { class: "actions" }, ...buttons), line);
    }

    // ---- diff
    async function showDiff(): Promise<void> {
      if (compare.length < 2) {
        diffPanel.hidden = compare.length === 0;
        replace(diffPanel, h("h2", {}, "Compare"), h("p", { class: "muted" }, `v${compare[0]} ticked: tick one more to compare.`));
        compareNote.textContent = compare.length ? `v${compare[0]} ticked: tick one more.` : "Tick two versions to compare them.";
        return;
      }
      const [a, b] = [...compare].sort((x, y) => x - y) as [number, number];
      compareNote.textContent = `comparing v${a} → v${b}`;
      diffPanel.hidden = false;
      replace(diffPanel, h("p", { class: "muted" }, `comparing v${a} → v${b}…`));
      try {
        const diff = parseDiff(await context.api.get("/api/versions/{a}/diff/{b}", { params: { a, b } }));
        if (alive) renderDiff(diff);
      } catch (error) {
        if (alive) replace(diffPanel, h("h2", {}, `v${a} → v${b}`), h("p", { class: "form-message error" }, errorText(error)));
      }
    }

    function renderDiff(diff: Diff): void {
      const table = (caption: string, list: Diff["parameters"], testid: string) =>
        h(
          "table",
          { class: "diff", "data-testid": testid },
          h("caption", {}, caption),
          h("thead", {}, h("tr", {}, h("th", {}, ""), h("th", {}, `v${diff.a}`), h("th", {}, `v${diff.b}`), h("th", {}, "change"))),
          h(
            "tbody",
            {},
            ...changedFirst(list).map((r) =>
              h(
                "tr",
                { class: r.delta !== null && Math.abs(r.delta) > 1e-9 ? "changed" : "" },
                h("td", {}, r.name),
                h("td", { class: "num" }, valueText(r.a, r.unit)),
                h("td", { class: "num" }, valueText(r.b, r.unit)),
                h("td", { class: "num delta" }, deltaText(r.delta, r.unit)),
              ),
            ),
          ),
        );
      replace(
        diffPanel,
        h("h2", {}, `Compare v${diff.a} (reference) → v${diff.b}`),
        diff.warnings.length
          ? h("div", { class: "warnings", "data-testid": "diff-warnings" }, ...diff.warnings.map((w) => h("p", { class: "warning big" }, `⚠ ${w}`)))
          : null,
        diff.range_changes.length
          ? h(
              "table",
              { class: "diff range", "data-testid": "diff-range" },
              h("caption", {}, `What v${diff.b} reads for a point v${diff.a} puts at…`),
              h(
                "tbody",
                {},
                ...diff.range_changes.map((r) =>
                  h("tr", { class: Math.abs(r.percent) >= 1 ? "changed" : "" }, h("td", {}, `${r.distance_m.toFixed(1)} m`), h("td", { class: "num big" }, rangeText(r))),
                ),
              ),
            )
          : h("p", { class: "muted" }, "no range change computed for these kinds"),
        h("div", { class: "diff-tables" }, table("parameters", diff.parameters, "diff-parameters"), diff.metrics.length ? table("metrics", diff.metrics, "diff-metrics") : null),
      );
    }

    // ---- import
    function buildImport(): HTMLElement {
      const line = message();
      line.setAttribute("data-testid", "import-message");
      const form = h(
        "form",
        { class: "import-form", "data-testid": "import-form", novalidate: true },
        h("label", {}, "calibration file", h("input", { name: "file", type: "file", required: true, accept: ".json,.yaml,.yml,.zip" })),
        h("label", {}, "rig", h("input", { name: "rig", list: "version-rigs", placeholder: "the parent's, else default" })),
        h("label", {}, "kind", h("input", { value: "read from the file", disabled: true })),
        h("label", {}, "medium", h("select", { name: "medium" }, h("option", { value: "" }, "from the file"), ...MEDIA.map((m) => h("option", { value: m }, m)))),
        h("label", {}, "verge position (steps, negative converges)", h("input", { name: "verge_steps", type: "number", step: 1, min: -10000, max: 10000, placeholder: "none" })),
        h("label", {}, "parent version", h("input", { name: "parent", type: "number", min: 1, placeholder: "none" })),
        h("label", { class: "wide" }, "notes", h("input", { name: "notes", placeholder: "what, where, how many views" })),
        h("button", { type: "submit", class: "primary", "data-control": "version-import" }, "Import as draft"),
      );
      form.addEventListener("submit", async (e) => {
        e.preventDefault();
        const data = new FormData(form);
        const file = data.get("file");
        if (!(file instanceof File) || !file.name) {
          say(line, "choose a file first", "error");
          return;
        }
        const invalid = importFieldError({ verge_steps: String(data.get("verge_steps") ?? ""), parent: String(data.get("parent") ?? "") });
        if (invalid) {
          say(line, invalid, "error");
          return;
        }
        const button = form.querySelector("button[type=submit]") as HTMLButtonElement;
        button.disabled = true;
        say(line, `importing ${file.name}…`, "pending");
        const field = (n: string) => String(data.get(n) ?? "");
        try {
          const answer = await importFile(context.api, file, {
            rig: field("rig"),
            medium: field("medium"),
            verge_steps: field("verge_steps"),
            parent: field("parent"),
            notes: field("notes"),
          });
          const version = parseVersion(answer);
          const same = ((answer as Record<string, unknown>).same_as as number[] | undefined) ?? [];
          const sameText = same.length ? `; the same calibration as ${same.map((i) => `v${i}`).join(", ")}` : "";
          say(line, version ? `imported as v${version.id} (draft, rig ${version.rig})${sameText}` : "imported", "done");
          form.reset();
          await load();
          if (version) await pick(version.id);
        } catch (error) {
          say(line, errorText(error), "error");
        } finally {
          button.disabled = false;
        }
      });
      return h("section", { class: "panel version-import" }, h("h2", {}, "Import a calibration (opencv / kalibr YAML, json, ros zip)"), form, line);
    }

    function buildBackup(): HTMLElement {
      const line = message();
      line.setAttribute("data-testid", "backup-message");
      const button = h("button", { type: "button", class: "quiet", "data-control": "versions-backup" }, "Download a backup of the store");
      button.addEventListener("click", async () => {
        button.disabled = true;
        say(line, "making the backup (database and blobs)…", "pending");
        try {
          const saved = await downloadBackup(context.api);
          const counts = `${saved.headers.get("X-Backup-Versions") ?? "?"} versions, ${saved.headers.get("X-Backup-Blobs") ?? "?"} blobs`;
          say(line, `saved ${saved.name} (${(saved.bytes / 1024).toFixed(1)} kB: ${counts})`, "done");
        } catch (error) {
          say(line, `backup: ${errorText(error)}`, "error");
        } finally {
          button.disabled = false;
        }
      });
      return h(
        "section",
        { class: "panel version-backup", "data-testid": "backup-panel" },
        h("h2", {}, "Backup (admin)"),
        h("p", { class: "small muted" }, "The whole store as .tar.gz: every version, dataset, user and the audit log. Restore with vergecal store restore."),
        button,
        line,
      );
    }

    void load();
    const linked = versionOfHash(window.location.hash);
    if (linked !== null) void pick(linked);
    return () => {
      alive = false;
      clearTimeout(filterTimer);
    };
  },
};

