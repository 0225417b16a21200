// The Telemetry view: the canister's temperatures (one chart, °C) and humidity (another, %RH),
// live from `WS /api/ws/telemetry` over the last 10 minutes or stored history by time range
// (`GET /api/telemetry` buckets), the alarm thresholds drawn on them, the current readings in
// large type, the alarms with Acknowledge for operator and admin, the alarm history and the
// SHUTDOWNs sent (docs/frontend.md).
import { ApiError } from "../api/errors";
import { stateLabel } from "../api/link";
import { LiveSocket, parseTelemetry } from "../api/socket";
import { fmt, h, replace } from "../dom";
import { alarmsPanel } from "../telemetry/alarms-panel";
import { chart } from "../telemetry/chart";
import { historyPanel } from "../telemetry/history-panel";
import {
  customRange, historyBands, historyColumns, HUMIDITY, LiveWindow, localTime, rangeOf, TEMPERATURES, thresholds,
  type Channel, type RangePreset, type Rule, type SeriesPublic,
} from "../telemetry/data";
import "../telemetry/telemetry.css";
import type { View } from "./view";

const LIVE_WINDOW_S = 600;
const ALL: readonly Channel[] = [...TEMPERATURES, ...HUMIDITY];

export const telemetryView: View = {
  id: "telemetry",
  title: "Telemetry",
  mount(root, context) {
    const temperatures = chart("chart-temperatures", "Temperatures (°C)", "°C", TEMPERATURES);
    const humidity = chart("chart-humidity", "Humidity (%RH)", "%RH", HUMIDITY);
    const alarms = alarmsPanel(context);
    const past = historyPanel(context);
    const link = h("span", { class: "pill big offline", "data-testid": "telemetry-link" }, "offline");
    const readings = h("div", { class: "tel-readings", "data-testid": "readings" },
      ...ALL.map((c) => h("div", { class: "stat" }, h("span", { class: "stat-label" }, c.label), h("span", { class: "big tel-value", "data-channel": c.id }, "–"))));
    const rangeStatus = h("p", { class: "muted small tel-range-status", role: "status", "data-testid": "range-status" }, "live: the last 10 minutes");

    // the time-range picker: live, 1 h, 8 h, 24 h, custom
    let mode: RangePreset = "live";
    const presetButtons = new Map<RangePreset, HTMLButtonElement>();
    const picker = h("div", { class: "tel-picker", role: "group", "aria-label": "time range" });
    const from = h("input", { type: "datetime-local", "aria-label": "from", "data-testid": "range-from" });
    const to = h("input", { type: "datetime-local", "aria-label": "to", "data-testid": "range-to" });
    const loadCustom = h("button", { type: "button", class: "quiet", "data-testid": "range-load" }, "Show");
    const custom = h("div", { class: "tel-custom", hidden: true }, h("label", {}, "from ", from), h("label", {}, "to ", to), loadCustom);
    for (const [preset, label] of [["live", "Live 10 min"], ["1h", "Last 1 h"], ["8h", "Last 8 h"], ["24h", "Last 24 h"], ["custom", "Custom…"]] as const) {
      const b = h("button", { type: "button", class: "quiet", "data-range": preset, "aria-pressed": "false" }, label);
      b.addEventListener("click", () => choose(preset));
      presetButtons.set(preset, b);
      picker.append(b);
    }

    root.append(h("div", { class: "telemetry", "data-testid": "view-telemetry" },
      h("div", { class: "tel-head" }, h("h1", { class: "big" }, "Canister telemetry"), link, readings),
      h("div", { class: "panel tel-range" }, picker, custom, rangeStatus),
      h("div", { class: "tel-charts" }, temperatures.element, humidity.element),
      alarms.element,
      past.element,
    ));

    // thresholds from the rules in force
    context.api.get("/api/alarms/rules")
      .then((rules: Rule[]) => {
        temperatures.setThresholds(thresholds(rules, TEMPERATURES));
        humidity.setThresholds(thresholds(rules, HUMIDITY));
        alarms.setRules(rules);
      })
      .catch((e: unknown) => replace(rangeStatus, h("span", { class: "bad" }, `alarm rules not read: ${e instanceof ApiError ? e.message : String(e)}`)));
    alarms.refresh();
    past.refresh();

    // live: seeded with the stored last 10 minutes, then every sample of the stream
    let live = { t: new LiveWindow(TEMPERATURES, LIVE_WINDOW_S), rh: new LiveWindow(HUMIDITY, LIVE_WINDOW_S) };
    let dirty = false;
    let generation = 0;
    const history = (start: number, end: number, points: number): Promise<SeriesPublic[]> =>
      Promise.all(ALL.map((c) => context.api.get("/api/telemetry", { query: { channel: c.id, start, end, points } })))
        .then((answers) => answers.flatMap((a) => a.series));
    const startLive = () => {
      const mine = ++generation;
      live = { t: new LiveWindow(TEMPERATURES, LIVE_WINDOW_S), rh: new LiveWindow(HUMIDITY, LIVE_WINDOW_S) };
      const now = Date.now() / 1000;
      replace(rangeStatus, "live: the last 10 minutes (local time), reading the stored part…");
      history(now - LIVE_WINDOW_S, now, 600)
        .then((series) => {
          if (mine !== generation) return;
          const t = new LiveWindow(TEMPERATURES, LIVE_WINDOW_S);
          const rh = new LiveWindow(HUMIDITY, LIVE_WINDOW_S);
          t.seed(historyColumns(series, TEMPERATURES));
          rh.seed(historyColumns(series, HUMIDITY));
          // samples that came while the history was read follow the stored part
          for (const k of live.t.time.keys()) {
            const s: Record<string, unknown> = { t_host_s: live.t.time[k] };
            TEMPERATURES.forEach((c, i) => { s[c.id] = live.t.values[i]?.[k]; });
            HUMIDITY.forEach((c, i) => { s[c.id] = live.rh.values[i]?.[k]; });
            t.push(s);
            rh.push(s);
          }
          live = { t, rh };
          dirty = true;
          replace(rangeStatus, "live: the last 10 minutes (local time), new readings 5 a second");
        })
        .catch((e: unknown) => replace(rangeStatus, h("span", { class: "bad" }, `stored telemetry not read: ${e instanceof ApiError ? e.message : String(e)}`)));
    };
    const loadRange = (start: number, end: number) => {
      const mine = ++generation;
      replace(rangeStatus, `loading ${localTime(new Date(start * 1000).toISOString())} – ${localTime(new Date(end * 1000).toISOString())}…`);
      history(start, end, 600)
        .then((series) => {
          if (mine !== generation) return;
          temperatures.setData(historyColumns(series, TEMPERATURES), historyBands(series, TEMPERATURES));
          humidity.setData(historyColumns(series, HUMIDITY), historyBands(series, HUMIDITY));
          const bucket = series[0]?.bucket_s ?? (end - start) / 600;
          const stored = series.reduce((n, s) => Math.max(n, s.time.length), 0);
          replace(rangeStatus, `history ${localTime(new Date(start * 1000).toISOString())} – ${localTime(new Date(end * 1000).toISOString())} (local time): ` +
            (stored ? `means of ${fmt(bucket, bucket < 10 ? 1 : 0, "s")} buckets (lines), their lowest to highest reading (light bands), ${stored} with readings; gaps: no readings stored` : "no readings stored in this range"));
        })
        .catch((e: unknown) => replace(rangeStatus, h("span", { class: "bad" }, `history not read: ${e instanceof ApiError ? e.message : String(e)}`)));
    };
    const choose = (preset: RangePreset) => {
      mode = preset;
      for (const [p, b] of presetButtons) b.setAttribute("aria-pressed", String(p === preset));
      custom.hidden = preset !== "custom";
      if (preset === "live") startLive();
      else if (preset === "custom") {
        if (!from.value) {
          const local = (t: number) => { const d = new Date(t - new Date().getTimezoneOffset() * 60000); return d.toISOString().slice(0, 16); };
          from.value = local(Date.now() - 3600_000);
          to.value = local(Date.now());
        }
        replace(rangeStatus, "pick the start and the end (local time), then Show");
      } else {
        const r = rangeOf(preset, Date.now() / 1000);
        loadRange(r.start, r.end);
      }
    };
    loadCustom.addEventListener("click", () => {
      const r = customRange(from.value, to.value);
      if (typeof r === "string") replace(rangeStatus, h("span", { class: "bad" }, r));
      else loadRange(r.start, r.end);
    });

    const showReading = (sample: Record<string, unknown>) => {
      for (const c of ALL) {
        const el = readings.querySelector<HTMLElement>(`[data-channel=${c.id}]`);
        const v = sample[c.id];
        if (el) el.textContent = typeof v === "number" ? fmt(v, c.unit === "%RH" ? 0 : 1, c.unit) : "– (no reading)";
      }
    };
    const socket = new LiveSocket({
      url: () => context.api.socketUrl("/api/ws/telemetry"),
      staleAfterMs: 3000,
      onState: (state) => {
        link.className = `pill big ${state}`;
        link.textContent = stateLabel(state, socket.link.ageMs(Date.now()));
      },
      onText: (text) => {
        const message = parseTelemetry(text);
        if (message === null) return;
        if (message.type === "sample") {
          showReading(message.sample);
          live.t.push(message.sample);
          live.rh.push(message.sample);
          dirty = true;
        } else if (message.type === "alarm" || message.type === "hello") {
          alarms.refresh();
          past.refresh();
        } else if (message.type === "shutdown") past.refresh();
      },
      onRefused: () => void context.api.me().catch(() => undefined),
    });
    // redraw the live charts twice a second at most (samples come 5 a second)
    const redraw = setInterval(() => {
      if (mode !== "live" || !dirty) return;
      dirty = false;
      temperatures.setData(live.t.columns());
      humidity.setData(live.rh.columns());
    }, 500);
    const onResize = () => { temperatures.resize(); humidity.resize(); };
    addEventListener("resize", onResize);
    requestAnimationFrame(onResize);
    choose("live");
    socket.start();

    return () => {
      generation += 1;
      clearInterval(redraw);
      removeEventListener("resize", onResize);
      socket.stop();
      temperatures.destroy();
      humidity.destroy();
    };
  },
};
