// Dives: the running dive big at the top (name, how long, the calibration in use, Stop with a
// confirm) or a Start form; a note box with quick event buttons; the dive's timeline (notes,
// alarms, link gaps, service restarts) in time order; past dives with their CSV (docs/monitor.md).
// Operators and admins act; support and lab read (a one-line hint where the note box would be).
import { ApiError } from "../api/errors";
import { LiveSocket } from "../api/socket";
import type { DiveEventPublic, DivePublic } from "../api/types";
import { h, replace } from "../dom";
import { downloadWithToken } from "../dives/download";
import {
  clock,
  dateTime,
  diveSeconds,
  diveTitle,
  eventText,
  formatDuration,
  kindStyle,
  mergeEvents,
  QUICK_KINDS,
  sinceStart,
} from "../dives/timeline";
import "../dives/dives.css";
import type { View } from "./view";

function errorText(error: unknown): string {
  return error instanceof ApiError || error instanceof Error ? error.message : String(error);
}

/** A one-line status under a form: pending (muted), done (green), the server's error (red). */
function messageLine(testid: string): { element: HTMLElement; set: (text: string, kind?: "pending" | "done" | "error") => void } {
  const element = h("p", { class: "form-message", "data-testid": testid, role: "status" }, "");
  return {
    element,
    set(text, kind = "done") {
      element.className = `form-message dive-${kind}${kind === "error" ? " error" : ""}`;
      element.textContent = text;
    },
  };
}

export const divesView: View = {
  id: "dives",
  title: "Dives",
  mount(root, context) {
    const canAct = context.may("dives");
    let current: DivePublic | null = null;
    let dives: DivePublic[] = [];
    let selected: DivePublic | null = null;
    let events: DiveEventPublic[] = [];
    let confirming = false;
    /** The user picked a past dive while one runs: a refresh keeps it selected. */
    let pinned = false;
    /** What the note box was built for (a refresh keeps what is being typed). */
    let notesKey = "";
    let stopped = false;

    const now = h("section", { class: "panel dive-now", "data-testid": "dive-now" }, "reading the dives…");
    const nowMessage = messageLine("dive-now-message");
    const notes = h("section", { class: "panel dive-notes", "data-testid": "dive-notes" });
    const timelineTitle = h("h2", {}, "Timeline");
    const timeline = h("ol", { class: "dive-timeline", "data-testid": "dive-timeline" });
    const timelinePanel = h("section", { class: "panel" }, timelineTitle, timeline);
    const pastBody = h("tbody", {});
    const pastMessage = messageLine("dive-past-message");
    const past = h(
      "section",
      { class: "panel dive-past", "data-testid": "dive-past" },
      h("h2", {}, "Dives"),
      h(
        "table",
        { class: "dive-list" },
        h("thead", {}, h("tr", {}, h("th", {}, "dive"), h("th", {}, "started"), h("th", {}, "duration"), h("th", {}, ""))),
        pastBody,
      ),
      pastMessage.element,
    );
    const view = h(
      "div",
      { class: "dives", "data-testid": "view-dives" },
      h("div", { class: "dive-top" }, now, nowMessage.element),
      h("div", { class: "dive-columns" }, h("div", { class: "dive-main" }, notes, timelinePanel), past),
    );
    replace(root, view);

    // --- the running dive, or the start form -------------------------------------------------
    const calibrationLine = (dive: DivePublic): string => {
      const first = events.find((e) => e.kind === "calibration" && e.dive_id === dive.id);
      const version = dive.calibration_version_id === null ? "no active stereo calibration" : `calibration v${dive.calibration_version_id}`;
      return first ? `${version} · ${first.text}` : version;
    };

    const durationOf = (dive: DivePublic): string => formatDuration(diveSeconds(dive));

    // the start form, built once (a refresh must not clear what is typed)
    const name = h("input", { name: "dive-name", maxlength: 200, placeholder: "e.g. Pipe survey, north wall" });
    const more = h("textarea", { name: "dive-notes", rows: 2, maxlength: 3500, placeholder: "divers, site, water, plan…" });
    const medium = h(
      "select",
      { name: "dive-medium" },
      h("option", { value: "" }, "the service's medium"),
      h("option", { value: "water" }, "water"),
      h("option", { value: "air" }, "air"),
    );
    const start = h("button", { class: "primary big", type: "submit", "data-control": "dive-start" }, "Start dive");
    const form = h(
      "form",
      { class: "dive-start-form", "data-testid": "dive-start-form" },
      h("label", {}, "Name", name),
      h("label", {}, "Notes", more),
      h("label", {}, "Calibration of", medium),
      start,
    );
    form.addEventListener("submit", (event) => {
      event.preventDefault();
      const text = [name.value.trim(), more.value.trim()].filter(Boolean).join("\n");
      void startDive(text, medium.value === "" ? null : (medium.value as "air" | "water"), start);
    });

    function renderNow(): void {
      if (current) {
        const dive = current;
        const rest = dive.notes.split("\n").slice(1).join(" ").trim();
        const controls: HTMLElement[] = [];
        if (canAct && !confirming) {
          controls.push(
            h("button", { class: "stop dive-stop", "data-control": "dive-stop", onclick: () => { confirming = true; renderNow(); } }, "Stop dive"),
          );
        } else if (canAct) {
          controls.push(
            h("span", { class: "dive-confirm-question" }, `End dive ${dive.id} now?`),
            h("button", { class: "stop", "data-control": "dive-stop-confirm", onclick: () => void stopDive(dive) }, "Yes, stop the dive"),
            h("button", { class: "quiet", onclick: () => { confirming = false; renderNow(); } }, "Cancel"),
          );
        }
        replace(
          now,
          h(
            "div",
            { class: "dive-now-head" },
            h("span", { class: "pill big connected", "data-testid": "dive-state" }, "DIVE RUNNING"),
            h("span", { class: "dive-name", "data-testid": "dive-name" }, diveTitle(dive)),
            h("span", { class: "dive-duration", "data-testid": "dive-duration" }, durationOf(dive)),
            controls.length ? h("div", { class: "dive-stop-row" }, ...controls) : null,
          ),
          h(
            "p",
            { class: "dive-facts" },
            `dive ${dive.id} · started ${clock(new Date(dive.started_at))} by ${dive.created_by} · `,
            h("span", { "data-testid": "dive-calibration" }, calibrationLine(dive)),
            rest ? h("span", { class: "muted" }, ` · ${rest}`) : null,
          ),
        );
        return;
      }
      if (!canAct) {
        replace(now, h("div", { class: "dive-now-head" }, h("span", { class: "pill big dive-idle", "data-testid": "dive-state" }, "NO DIVE RUNNING")));
        return;
      }
      start.disabled = false;
      if (form.isConnected) return; // a refresh keeps what is being typed
      name.value = "";
      more.value = "";
      replace(
        now,
        h("div", { class: "dive-now-head" }, h("span", { class: "pill big dive-idle", "data-testid": "dive-state" }, "NO DIVE RUNNING")),
        form,
      );
    }

    async function startDive(text: string, medium: "air" | "water" | null, button: HTMLButtonElement): Promise<void> {
      button.disabled = true;
      nowMessage.set("starting the dive…", "pending");
      try {
        const dive = await context.api.post("/api/dives", { notes: text, medium });
        current = dive;
        selected = dive;
        pinned = false;
        events = [];
        nowMessage.set(`dive ${dive.id} started at ${clock(new Date(dive.started_at))}`);
        await refresh();
      } catch (error) {
        nowMessage.set(`Not started: ${errorText(error)}`, "error");
        button.disabled = false;
      }
    }

    async function stopDive(dive: DivePublic): Promise<void> {
      nowMessage.set("stopping the dive…", "pending");
      try {
        const ended = await context.api.post("/api/dives/{dive_id}/stop", undefined, { params: { dive_id: dive.id } });
        confirming = false;
        current = null;
        selected = ended;
        nowMessage.set(`dive ${ended.id} ended at ${clock(new Date(ended.ended_at ?? Date.now()))} after ${durationOf(ended)}`);
        await refresh();
      } catch (error) {
        confirming = false;
        nowMessage.set(`Not stopped: ${errorText(error)}`, "error");
        renderNow();
      }
    }

    // --- the note box --------------------------------------------------------------------------
    const noteMessage = messageLine("dive-note-message");
    function renderNotes(): void {
      const key = selected ? `${selected.id}:${selected.ended_at !== null}` : "none";
      if (key === notesKey) return;
      notesKey = key;
      if (!canAct) {
        replace(
          notes,
          h("p", { class: "dive-hint", "data-testid": "dive-readonly-hint" }, "Read only: dive supervisors add notes with an operator account."),
        );
        return;
      }
      const dive = selected;
      if (!dive) {
        replace(notes, h("p", { class: "muted" }, "Start a dive to write its log."));
        return;
      }
      const ended = dive.ended_at !== null;
      const box = h("textarea", {
        name: "dive-note",
        rows: 2,
        maxlength: 4000,
        "aria-label": "Note",
        placeholder: ended ? `a note after dive ${dive.id} (debrief)` : "what happened (the time is added)",
      });
      const buttons: HTMLButtonElement[] = [];
      const add = async (kind: string): Promise<void> => {
        const text = kind === "note" ? box.value.trim() : eventText(kind, box.value);
        if (!text) {
          noteMessage.set("Type the note first.", "error");
          box.focus();
          return;
        }
        for (const b of buttons) b.disabled = true;
        noteMessage.set("adding…", "pending");
        try {
          const event = await context.api.post("/api/dives/{dive_id}/events", { kind, text }, { params: { dive_id: dive.id } });
          if (selected?.id === event.dive_id) events = mergeEvents(events, [event]);
          renderTimeline();
          box.value = "";
          noteMessage.set(`${kindStyle(event.kind).label} added at ${clock(new Date(event.at))}`);
        } catch (error) {
          noteMessage.set(`Not added: ${errorText(error)}`, "error");
        } finally {
          for (const b of buttons) b.disabled = false;
        }
      };
      const noteButton = h("button", { class: "primary big", "data-control": "dive-note", onclick: () => void add("note") }, ended ? "Add note after the dive" : "Add note");
      buttons.push(noteButton);
      if (!ended) {
        for (const kind of QUICK_KINDS) {
          const style = kindStyle(kind);
          buttons.push(
            h(
              "button",
              { class: `quiet big dive-quick tone-${style.tone}`, "data-control": `dive-${kind}`, onclick: () => void add(kind) },
              `${style.icon} ${style.label}`,
            ),
          );
        }
      }
      replace(
        notes,
        h("h2", {}, ended ? `Note on dive ${dive.id} (ended)` : `Log of dive ${dive.id}`),
        box,
        h("div", { class: "dive-note-buttons" }, ...buttons),
        noteMessage.element,
      );
    }

    // --- the timeline --------------------------------------------------------------------------
    function renderTimeline(): void {
      const dive = selected;
      if (!dive) {
        replace(timelineTitle, "Timeline");
        replace(timeline, h("li", { class: "muted" }, "No dive yet."));
        return;
      }
      replace(timelineTitle, `Timeline · dive ${dive.id}: ${diveTitle(dive)}`);
      const start = new Date(dive.started_at);
      const rows: DiveEventPublic[] = [
        { id: -1, dive_id: dive.id, at: dive.started_at, kind: "dive_start", text: diveTitle(dive), by: dive.created_by },
        ...events,
      ];
      if (dive.ended_at) rows.push({ id: 2 ** 31, dive_id: dive.id, at: dive.ended_at, kind: "dive_end", text: `after ${durationOf(dive)}`, by: "" });
      const sorted = mergeEvents([], rows);
      replace(
        timeline,
        ...sorted.map((event) => {
          const style = kindStyle(event.kind, event.text);
          const at = new Date(event.at);
          return h(
            "li",
            { class: `dive-event tone-${style.tone}`, "data-kind": event.kind },
            h("span", { class: "dive-event-time" }, clock(at), h("span", { class: "dive-event-since" }, sinceStart(at, start))),
            h("span", { class: "dive-event-icon", "aria-hidden": "true" }, style.icon),
            h(
              "span",
              { class: "dive-event-body" },
              h("span", { class: "dive-event-kind" }, style.label),
              event.text !== style.label ? h("span", { class: "dive-event-text" }, event.text) : null,
              event.by && event.by !== "system" ? h("span", { class: "dive-event-by" }, event.by) : null,
            ),
          );
        }),
      );
    }

    // --- past dives ------------------------------------------------------------------------------
    function renderPast(): void {
      if (!dives.length) {
        replace(pastBody, h("tr", {}, h("td", { colspan: 4, class: "muted" }, "No dives yet.")));
        return;
      }
      replace(
        pastBody,
        ...dives.map((dive) => {
          const csv = h("button", { class: "quiet", "data-testid": `dive-csv-${dive.id}` }, "CSV ↓");
          csv.addEventListener("click", () => void download(dive, csv));
          const show = h("button", { class: "quiet", "data-testid": `dive-show-${dive.id}`, onclick: () => void select(dive) }, "Timeline");
          return h(
            "tr",
            { class: selected?.id === dive.id ? "selected" : "", "data-testid": `dive-row-${dive.id}` },
            h("td", {}, h("strong", {}, `#${dive.id} `), diveTitle(dive)),
            h("td", {}, dateTime(new Date(dive.started_at))),
            h("td", { class: "num" }, dive.ended_at ? durationOf(dive) : h("span", { class: "dive-running" }, "running")),
            h("td", {}, h("div", { class: "dive-actions" }, show, csv)),
          );
        }),
      );
    }

    async function download(dive: DivePublic, button: HTMLButtonElement): Promise<void> {
      button.disabled = true;
      pastMessage.set(`exporting dive ${dive.id}…`, "pending");
      try {
        const bytes = await downloadWithToken(context.api, `/api/dives/${dive.id}/export.csv`, `dive-${dive.id}.csv`);
        pastMessage.set(`dive-${dive.id}.csv saved (${(bytes / 1024).toFixed(1)} kB)`);
      } catch (error) {
        pastMessage.set(`Export failed: ${errorText(error)}`, "error");
      } finally {
        button.disabled = false;
      }
    }

    async function select(dive: DivePublic): Promise<void> {
      pinned = current !== null && dive.id !== current.id;
      selected = dive;
      events = [];
      renderAll();
      await loadEvents();
    }

    async function loadEvents(): Promise<void> {
      const dive = selected;
      if (!dive) return;
      try {
        const read = await context.api.get("/api/dives/{dive_id}/events", { params: { dive_id: dive.id } });
        if (selected?.id !== dive.id || stopped) return;
        events = mergeEvents(events, read);
        renderTimeline();
        renderNow();
      } catch (error) {
        replace(timeline, h("li", { class: "form-message error" }, `Timeline not read: ${errorText(error)}`));
      }
    }

    function renderAll(): void {
      renderNow();
      renderNotes();
      renderTimeline();
      renderPast();
    }

    async function refresh(): Promise<void> {
      try {
        const [running, list] = await Promise.all([context.api.get("/api/dives/current"), context.api.get("/api/dives", { query: { limit: 50 } })]);
        if (stopped) return;
        current = running ?? null;
        dives = list;
        if (current && !pinned) {
          if (selected?.id !== current.id) events = [];
          selected = current;
        } else if (selected) {
          selected = dives.find((d) => d.id === selected?.id) ?? selected;
        } else {
          selected = dives[0] ?? null;
        }
        renderAll();
        await loadEvents();
      } catch (error) {
        replace(now, h("p", { class: "form-message error" }, `Dives not read: ${errorText(error)}`));
      }
    }

    // --- live: dive changes and lines from the telemetry stream ------------------------------
    const socket = new LiveSocket({
      url: () => context.api.socketUrl("/api/ws/telemetry"),
      staleAfterMs: 3000,
      onText: (text) => {
        let message: { type?: string; event?: DiveEventPublic };
        try {
          message = JSON.parse(text) as typeof message;
        } catch {
          return;
        }
        if (message.type === "hello" || message.type === "dive") void refresh();
        else if (message.type === "dive_event" && message.event && message.event.dive_id === selected?.id) {
          events = mergeEvents(events, [message.event]);
          renderTimeline();
          if (message.event.kind === "calibration") renderNow();
        }
      },
      onRefused: () => void context.api.me().catch(() => undefined),
    });
    socket.start();
    const ticker = setInterval(() => {
      const duration = now.querySelector<HTMLElement>("[data-testid=dive-duration]");
      if (current && duration) duration.textContent = durationOf(current);
    }, 1000);
    renderAll();
    void refresh();

    return () => {
      stopped = true;
      clearInterval(ticker);
      socket.stop();
    };
  },
};
