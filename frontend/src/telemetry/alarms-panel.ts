// The alarm list: open alarms and those that cleared before anyone acknowledged them, newest
// first, with the level's colour, the reading and the rule, when raised and cleared, who
// acknowledged; an Acknowledge button for the roles that may (operator, admin).
import { ApiError } from "../api/errors";
import type { AlarmPublic } from "../api/types";
import { h, replace } from "../dom";
import type { ViewContext } from "../views/view";
import { alarmRows, localTime, type Rule } from "./data";

export interface AlarmsPanel {
  element: HTMLElement;
  /** Read the lists again (at the start and at every `alarm` message of the stream). */
  refresh: () => void;
  setRules: (rules: Rule[]) => void;
}

export function alarmsPanel(context: ViewContext): AlarmsPanel {
  const list = h("ul", { class: "tel-alarms", "data-testid": "alarm-list" });
  const status = h("p", { class: "muted small", role: "status" }, "reading the alarms…");
  const element = h("section", { class: "panel tel-alarm-panel" }, h("h2", {}, "Alarms: open, and cleared but not yet acknowledged"), status, list);
  const rules = new Map<string, Rule>();
  const pending = new Map<number, string>(); // alarm id -> its line (pending, or the server's error)
  let rows: AlarmPublic[] = [];
  let generation = 0;

  const row = (a: AlarmPublic) => {
    const rule = rules.get(a.rule);
    const cleared = a.cleared_at !== null;
    const level = h("span", { class: `pill big ${cleared ? "cleared" : a.level === "critical" ? "offline" : "stale"}` },
      cleared ? `${a.level} · cleared` : a.level);
    const what = h("div", { class: "tel-alarm-what" },
      h("strong", {}, a.message),
      h("span", { class: "muted small" }, `rule ${a.rule}` + (rule?.title ? ` (${rule.title})` : "") +
        (rule && (rule.kind === "above" || rule.kind === "below") ? `: ${rule.kind} ${rule.threshold}, clears ${rule.kind === "above" ? "below" : "above"} ${rule.kind === "above" ? rule.threshold - rule.hysteresis : rule.threshold + rule.hysteresis}` : "")),
    );
    const when = h("div", { class: "tel-alarm-when small" },
      h("span", {}, `raised ${localTime(a.raised_at)}`),
      h("span", {}, cleared ? `cleared ${localTime(a.cleared_at)}` : "still active"),
    );
    const ack = h("div", { class: "tel-alarm-ack" });
    if (a.acknowledged_by) {
      ack.append(h("span", { class: "ok", "data-testid": "acknowledged" }, `✓ acknowledged by ${a.acknowledged_by} at ${localTime(a.acknowledged_at)}`));
    } else if (a.id !== null && context.may("alarms.acknowledge")) {
      const button = h("button", { type: "button", class: "primary", "data-control": "alarm-acknowledge", "data-testid": "acknowledge" }, "Acknowledge");
      const id = a.id;
      const line = pending.get(id);
      if (line === "pending") { button.disabled = true; button.textContent = "Acknowledging…"; }
      button.addEventListener("click", () => acknowledge(id));
      ack.append(button);
      if (line && line !== "pending") ack.append(h("span", { class: "bad small" }, line));
    } else {
      ack.append(h("span", { class: "stale-text" }, a.id === null ? "not stored: cannot be acknowledged" : "not acknowledged yet"));
    }
    return h("li", { class: `tel-alarm ${cleared ? "is-cleared" : a.level}`, "data-testid": "alarm", "data-rule": a.rule, "data-id": a.id ?? "" }, level, what, when, ack);
  };

  let loaded = false;
  const show = () => {
    if (!loaded) return;
    replace(list, ...rows.map(row));
    replace(status, rows.length ? `${rows.length} alarm${rows.length > 1 ? "s" : ""}` : "no alarms: every reading is within its limits, every alarm acknowledged");
  };

  const refresh = () => {
    const mine = ++generation;
    Promise.all([
      context.api.get("/api/alarms", { query: { state: "active" } }),
      context.api.get("/api/alarms", { query: { state: "unacknowledged" } }),
    ])
      .then(([active, unacknowledged]) => {
        if (mine !== generation) return; // a newer read is on its way
        rows = alarmRows(active, unacknowledged);
        loaded = true;
        show();
      })
      .catch((e: unknown) => replace(status, h("span", { class: "bad" }, `alarms not read: ${e instanceof ApiError ? e.message : String(e)}`)));
  };

  const acknowledge = (id: number) => {
    pending.set(id, "pending");
    show();
    context.api
      .post("/api/alarms/{alarm_id}/acknowledge", undefined, { params: { alarm_id: id } })
      .then(() => { pending.delete(id); refresh(); })
      .catch((e: unknown) => {
        pending.set(id, e instanceof ApiError ? e.message : String(e));
        show();
        refresh();
      });
  };

  return {
    element,
    refresh,
    setRules: (next) => {
      rules.clear();
      for (const r of next) rules.set(r.name, r);
      show();
    },
  };
}
