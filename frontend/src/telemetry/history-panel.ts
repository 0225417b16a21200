// The alarm history (`GET /api/alarms?state=all`, newest first: every alarm, open or cleared,
// acknowledged or not, with its reading, how long it lasted and who saw it) and the SHUTDOWNs the
// service sent or could not send (`GET /api/alarms/shutdowns`). Read-only for every role.
import { ApiError } from "../api/errors";
import type { AlarmPublic } from "../api/types";
import { h, replace } from "../dom";
import type { ViewContext } from "../views/view";
import { alarmEnd, localTime, shutdownText, type ShutdownPublic } from "./data";

export const HISTORY_LIMIT = 50;

export interface HistoryPanel {
  element: HTMLElement;
  /** Read both lists again (at the start and at every `alarm` or `shutdown` message). */
  refresh: () => void;
}

function errorText(e: unknown): string {
  return e instanceof ApiError ? e.message : String(e);
}

function alarmRow(a: AlarmPublic): HTMLElement {
  const cleared = a.cleared_at !== null;
  return h(
    "tr",
    { class: `tel-history-row ${a.level}`, "data-testid": "history-alarm", "data-rule": a.rule },
    h("td", { class: "when" }, localTime(a.raised_at)),
    h("td", {}, h("span", { class: `pill ${a.level === "critical" ? "offline" : "stale"}` }, a.level)),
    h("td", { class: "what" }, h("strong", {}, a.message), h("span", { class: "muted small" }, ` rule ${a.rule}`)),
    h("td", { class: cleared ? "when" : "when stale-text" }, cleared ? `${localTime(a.cleared_at)} · ${alarmEnd(a)}` : alarmEnd(a)),
    h("td", { class: a.acknowledged_by ? "ok" : "stale-text" }, a.acknowledged_by ? `✓ ${a.acknowledged_by} at ${localTime(a.acknowledged_at)}` : "not acknowledged"),
  );
}

function shutdownRow(s: ShutdownPublic): HTMLElement {
  return h(
    "li",
    { class: `tel-shutdown ${s.sent ? "sent" : "not-sent"}`, "data-testid": "shutdown" },
    h("span", { class: "when" }, localTime(s.at)),
    h("strong", {}, shutdownText(s)),
  );
}

export function historyPanel(context: ViewContext): HistoryPanel {
  const status = h("p", { class: "muted small", role: "status", "data-testid": "alarm-history-status" }, "reading the alarm history…");
  const tbody = h("tbody");
  const table = h(
    "table",
    { class: "tel-history", "data-testid": "alarm-history" },
    h("thead", {}, h("tr", {}, ...["raised", "level", "alarm and reading", "ended", "acknowledged"].map((t) => h("th", {}, t)))),
    tbody,
  );
  const shutdownStatus = h("p", { class: "muted small", "data-testid": "shutdowns-status" }, "reading the shutdowns…");
  const shutdowns = h("ul", { class: "tel-shutdowns", "data-testid": "shutdowns" });
  const element = h(
    "section",
    { class: "panel tel-history-panel" },
    h("h2", {}, "Alarm history (newest first, local time)"),
    status,
    h("div", { class: "table-scroll" }, table),
    h("h2", {}, "SHUTDOWN commands (since the service started)"),
    shutdownStatus,
    shutdowns,
  );
  let generation = 0;

  const refresh = () => {
    const mine = ++generation;
    context.api
      .get("/api/alarms", { query: { state: "all", limit: HISTORY_LIMIT } })
      .then((rows) => {
        if (mine !== generation) return;
        replace(tbody, ...rows.map(alarmRow));
        status.textContent = rows.length
          ? `${rows.length} alarm${rows.length > 1 ? "s" : ""}${rows.length >= HISTORY_LIMIT ? ` (the newest ${HISTORY_LIMIT})` : ""}`
          : "no alarm raised yet";
      })
      .catch((e: unknown) => replace(status, h("span", { class: "bad" }, `alarm history not read: ${errorText(e)}`)));
    context.api
      .get("/api/alarms/shutdowns")
      .then((rows) => {
        if (mine !== generation) return;
        const newest = [...rows].reverse();
        replace(shutdowns, ...newest.map(shutdownRow));
        shutdownStatus.textContent = newest.length
          ? `${newest.length} SHUTDOWN${newest.length > 1 ? "s" : ""}: the first critical alarm of a rise sends one`
          : "none: no critical alarm asked the controller to shut down since the service started";
      })
      .catch((e: unknown) => replace(shutdownStatus, h("span", { class: "bad" }, `shutdowns not read: ${errorText(e)}`)));
  };

  return { element, refresh };
}
