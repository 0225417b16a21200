// The top bar: connection state (big, coloured), active alarms, rig health, the user and role,
// log-out, and the STOP button for the roles that may stop the motors.
import { alarmPill, alarmSummary, applyAlarmMessage, mergeAlarms, type AlarmMap } from "../api/alarms";
import { ApiError } from "../api/errors";
import { stateLabel, type LinkState } from "../api/link";
import { LiveSocket, parseTelemetry } from "../api/socket";
import { h, replace } from "../dom";
import { userMenu } from "../users/menu";
import { partLabel } from "./health";
import type { ViewContext } from "../views/view";
import "./shell.css";

export interface TopBar {
  element: HTMLElement;
  stop: () => void;
}

export function topBar(context: ViewContext, userName: string, onLogOut: () => void): TopBar {
  const link = h("span", { class: "pill big offline", "data-testid": "connection-state", title: "telemetry stream from the canister controller" }, "offline");
  const alarms = h("a", { class: "pill big unknown", href: "#/telemetry", "data-testid": "alarm-count" }, "alarms: unknown (offline)");
  const health = h("span", { class: "health muted", "data-testid": "rig-health" }, "");
  const who = userMenu(context, userName);
  const logout = h("button", { type: "button", class: "quiet", "data-testid": "logout" }, "Log out");
  const message = h("span", { class: "bar-message", role: "status" });
  logout.addEventListener("click", onLogOut);

  const right = h("div", { class: "bar-right" }, health, who.element, logout);
  if (context.may("rig.stop")) {
    const stop = h("button", { type: "button", class: "stop", "data-control": "rig-stop", "data-testid": "stop" }, "STOP");
    stop.addEventListener("click", () => {
      context.api
        .post("/api/rig/stop")
        .then(() => replace(message, "motors stopped"))
        .catch((e: unknown) => replace(message, e instanceof ApiError ? e.message : String(e)));
    });
    right.prepend(stop);
  }
  const element = h(
    "header",
    { class: "topbar" },
    h("span", { class: "brand" }, "vergecal"),
    link,
    alarms,
    message,
    right,
  );

  let active: AlarmMap = new Map();
  let linkState: LinkState = "offline";
  const showAlarms = () => {
    const pill = alarmPill(alarmSummary(active), linkState);
    alarms.className = `pill big ${pill.tone}`;
    alarms.textContent = pill.text;
    alarms.title = pill.text; // the whole line when the pill is cut short (a narrow window)
  };
  // alarms that cleared before anyone acknowledged them: the hello lists only the open ones
  const readUnacknowledged = () => {
    context.api
      .get("/api/alarms", { query: { state: "unacknowledged" } })
      .then((listed) => {
        const next = mergeAlarms(active, listed);
        if (next !== active) {
          active = next;
          showAlarms();
        }
      })
      .catch(() => undefined);
  };
  const setLink = (state: LinkState) => {
    link.className = `pill big ${state}`;
    link.textContent = stateLabel(state, socket.link.ageMs(Date.now()));
    if (state !== linkState) {
      linkState = state;
      showAlarms();
    }
  };
  const socket = new LiveSocket({
    url: () => context.api.socketUrl("/api/ws/telemetry"),
    staleAfterMs: 3000, // TEL lines come every 200 ms; the service's own alarm waits 3 s too
    onState: setLink,
    onText: (text) => {
      const message = parseTelemetry(text);
      if (message === null) return;
      if (message.type === "hello") readUnacknowledged();
      const next = applyAlarmMessage(active, message);
      if (next !== active) {
        active = next;
        showAlarms();
      }
    },
    onRefused: () => void context.api.me().catch(() => undefined),
  });
  const pollHealth = () => {
    context.api
      .get("/api/health", { anonymous: true })
      .then((answer) => {
        const parts = Object.entries(answer.parts).map(([name, part]) => {
          const label = partLabel(name, part);
          return h("span", { class: label.ok ? "ok" : "bad", title: part.detail, "data-part": name }, label.text);
        });
        replace(health, ...parts);
      })
      .catch(() => replace(health, h("span", { class: "bad" }, "service not answering")));
  };
  const ticker = setInterval(() => {
    setLink(socket.state());
  }, 500);
  const healthTicker = setInterval(pollHealth, 5000);
  socket.start();
  pollHealth();
  return {
    element,
    stop: () => {
      who.stop();
      clearInterval(ticker);
      clearInterval(healthTicker);
      socket.stop();
    },
  };
}
