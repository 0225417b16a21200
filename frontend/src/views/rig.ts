// Rig: the verge steppers (docs/rig_control.md). Everyone sees both axes' positions and targets
// in steps, the commanded and estimated angles in degrees, the convergence, idle/moving, the soft
// limits and the calibration in use; operator and admin also get the verge slider (sent on
// release, its target shown while dragged), -/+ step buttons per camera, home and auto-verge to
// a distance, and the soft limits of each axis (the slider's range follows them); the big STOP
// follows the top bar's (operator, lab, admin).
import { ApiError } from "../api/errors";
import type { CommandPublic, RigState } from "../api/types";
import { fmt, h, replace } from "../dom";
import {
  autoVergeSummary,
  AXES,
  AXIS_NAME,
  calibrationLine,
  DEFAULT_DEG_PER_STEP,
  latchedShutdown,
  limitsText,
  MAX_LIMIT_STEPS,
  parseDistance,
  parseLimits,
  parseTable,
  pollDelay,
  signed,
  sliderPreview,
  sliderRange,
  stateLabel,
  vergeCommand,
  type Axis,
} from "../rig/model";
import "../rig/rig.css";
import type { View } from "./view";

function readout(label: string, testid: string, unit: string): { element: HTMLElement; value: HTMLElement; unit: HTMLElement } {
  const value = h("span", { class: "rig-value", "data-testid": testid }, "–");
  const unitElement = h("span", { class: unit === "°" ? "rig-unit deg" : "rig-unit" }, unit);
  return {
    element: h("div", { class: "rig-readout" }, h("span", { class: "rig-label" }, label), h("span", {}, value, unitElement)),
    value,
    unit: unitElement,
  };
}

export const rigView: View = {
  id: "rig",
  title: "Rig",
  mount(root, context) {
    const canMove = context.may("rig.move");
    const canStop = context.may("rig.stop");

    // --- readouts (every role)
    const statePill = h("span", { class: "pill big", "data-testid": "rig-state" }, "…");
    const controller = h("span", { class: "muted", "data-testid": "rig-controller" }, "");
    const axisCards: Record<Axis, { element: HTMLElement; position: HTMLElement; target: HTMLElement; angle: HTMLElement; limits: HTMLElement; buttons: HTMLElement; tools: HTMLElement }> = {} as never;
    for (const axis of AXES) {
      const position = readout("position", `rig-position-${axis}`, "steps");
      const target = readout("target", `rig-target-${axis}`, "steps");
      const angle = readout("angle", `rig-angle-${axis}`, "°");
      const limits = h("p", { class: "muted rig-limits", "data-testid": `rig-limits-${axis}` }, "soft limits –");
      const buttons = h("div", { class: "rig-steps" });
      const tools = h("div", { class: "rig-axis-tools" });
      axisCards[axis] = {
        element: h(
          "section",
          { class: "panel rig-axis", "data-testid": `rig-axis-${axis}` },
          h("h2", {}, `${AXIS_NAME[axis]} (${axis})`),
          h("div", { class: "rig-readouts" }, position.element, target.element, angle.element),
          limits,
          buttons,
          tools,
        ),
        position: position.value,
        target: target.value,
        angle: angle.value,
        limits,
        buttons,
        tools,
      };
    }
    const commanded = readout("commanded", "rig-convergence", "°");
    const estimated = readout("estimated", "rig-estimated", "°");
    const symmetric = readout("verge position", "rig-verge-steps", "steps");
    const estimateSource = h("p", { class: "muted", "data-testid": "rig-estimate-source" }, "");
    const calibration = h("p", { class: "rig-calibration", "data-testid": "rig-calibration" }, "");
    const convergence = h(
      "section",
      { class: "panel rig-convergence" },
      h("h2", {}, "Angle between the cameras (+ converged)"),
      h("div", { class: "rig-readouts" }, commanded.element, estimated.element, symmetric.element),
      estimateSource,
      calibration,
    );

    // --- feedback of the commands: pending, done, the server's one-line error
    const message = h("p", { class: "rig-message", role: "status", "data-testid": "rig-message" }, "");
    message.hidden = !canMove && !canStop; // readouts only: no feedback line to keep room for
    const say = (text: string, tone: "pending" | "done" | "error") => {
      message.className = `rig-message ${tone}`;
      message.textContent = text;
    };

    let latest: RigState | null = null;
    let lastCommandAt = -Infinity;
    let dragging = false;
    let busy = false;

    const send = async (label: string, call: () => Promise<CommandPublic>): Promise<CommandPublic | null> => {
      busy = true;
      setDisabled(true);
      say(`${label}: sending…`, "pending");
      lastCommandAt = performance.now();
      try {
        const answer = await call();
        say(`${label}: accepted, targets ${signed(answer.targets.L)} / ${signed(answer.targets.R)} steps`, "done");
        render(answer.state);
        lastCommandAt = performance.now();
        return answer;
      } catch (e) {
        say(`${label}: ${e instanceof ApiError ? e.message : String(e)}`, "error");
        return null;
      } finally {
        busy = false;
        setDisabled(false);
        schedule(0);
      }
    };

    // --- controls (operator, admin)
    const limitInputs: Partial<Record<Axis, [HTMLInputElement, HTMLInputElement]>> = {};
    const limitEdits = new Set<Axis>(); // axes whose limit fields hold what the user typed
    const controlElements: (HTMLButtonElement | HTMLInputElement | HTMLTextAreaElement)[] = [];
    const slider = h("input", {
      type: "range", min: -8, max: 8, step: 1, value: 0, class: "rig-slider",
      "data-control": "rig-verge", "data-testid": "rig-slider", "aria-label": "verge position, steps (negative converges)",
    });
    const sliderMin = h("span", { class: "muted" }, "");
    const sliderMax = h("span", { class: "muted" }, "");
    const preview = h("p", { class: "rig-preview", "data-testid": "rig-preview" }, "");
    const degPerStep = () => latest?.angles.deg_per_step ?? DEFAULT_DEG_PER_STEP;
    slider.addEventListener("input", () => {
      dragging = true;
      preview.textContent = `${sliderPreview(Number(slider.value), degPerStep())} (release to send)`;
    });
    // released where it started: no change event, so the state shows again on the next poll
    slider.addEventListener("pointerup", () => setTimeout(() => (dragging = false), 0));
    slider.addEventListener("blur", () => (dragging = false));
    slider.addEventListener("change", () => {
      dragging = false;
      const target = Number(slider.value);
      preview.textContent = sliderPreview(target, degPerStep());
      const targets = latest?.targets ?? { L: 0, R: 0 };
      const command = vergeCommand(targets, target);
      if (command === null) {
        say(`already at ${signed(target)} steps`, "done");
        return;
      }
      if (command.kind === "verge")
        void send(`verge to ${signed(target)}`, () => context.api.post("/api/rig/verge", { steps: command.steps, wait_s: 0 }));
      else
        void send(`both cameras to ${signed(target)}`, async () => {
          await context.api.post("/api/rig/goto", { axis: "L", position: command.positions.L, wait_s: 0 });
          return context.api.post("/api/rig/goto", { axis: "R", position: command.positions.R, wait_s: 0 });
        });
    });

    const controls: HTMLElement[] = [];
    let verge: HTMLElement | null = null;
    if (canMove) {
      controlElements.push(slider);
      for (const axis of AXES) {
        for (const [steps, label] of [[-1, "−1 in"], [1, "+1 out"]] as const) {
          const button = h(
            "button",
            { type: "button", class: "quiet rig-step", "data-control": "rig-move", "data-testid": `rig-step-${axis}${steps < 0 ? "-" : "+"}` },
            label,
          );
          button.addEventListener("click", () =>
            void send(`${axis} ${signed(steps)} step`, () => context.api.post("/api/rig/move", { axis, steps, wait_s: 0 })),
          );
          controlElements.push(button);
          axisCards[axis].buttons.append(button);
        }
      }
      // soft limits of each axis: the current ones typed in, Set sends them (the server refuses
      // limits that leave the axis's target outside, in one line)
      for (const axis of AXES) {
        const field = (bound: "min" | "max") =>
          h("input", {
            type: "number", step: 1, min: bound === "min" ? -MAX_LIMIT_STEPS : 0, max: bound === "min" ? 0 : MAX_LIMIT_STEPS,
            class: "rig-limit-input", "data-testid": `rig-limit-${axis}-${bound}`, "aria-label": `${AXIS_NAME[axis]} ${bound === "min" ? "lower" : "upper"} soft limit, steps`,
          });
        const low = field("min");
        const high = field("max");
        const set = h("button", { type: "submit", class: "quiet", "data-control": "rig-limits", "data-testid": `rig-limits-set-${axis}` }, `Set ${axis} limits`);
        const form = h("form", { class: "rig-limits-form", novalidate: true }, h("label", {}, "from ", low), h("label", {}, "to ", high), h("span", { class: "muted" }, "steps"), set);
        for (const input of [low, high]) input.addEventListener("input", () => limitEdits.add(axis));
        form.addEventListener("submit", (e) => {
          e.preventDefault();
          const limits = parseLimits(low.value, high.value);
          if (typeof limits === "string") {
            say(`soft limits of ${axis}: ${limits}`, "error");
            return;
          }
          const label = `soft limits of ${axis} to ${limitsText([limits.min, limits.max])}`;
          void send(label, () => context.api.post("/api/rig/limits", { axis, min_steps: limits.min, max_steps: limits.max })).then(() => {
            // set or refused, the fields show the controller's limits again (the message says which)
            limitEdits.delete(axis);
            const current = latest?.limits?.[axis];
            if (current) [low.value, high.value] = [String(current[0]), String(current[1])];
            if (latest) render(latest);
          });
        });
        controlElements.push(low, high, set);
        limitInputs[axis] = [low, high];
        axisCards[axis].tools.append(h("p", { class: "rig-label" }, "soft limits (− converges)"), form);
      }
      const home = h("button", { type: "button", class: "primary", "data-control": "rig-home", "data-testid": "rig-home" }, "Home (0 / 0)");
      home.addEventListener("click", () => void send("home", () => context.api.post("/api/rig/home", { wait_s: 0 })));
      controlElements.push(home);
      verge = (
        h(
          "section",
          { class: "panel rig-verge" },
          h("h2", {}, "Verge both cameras (steps, − converges)"),
          h("div", { class: "rig-slider-row" }, sliderMin, slider, sliderMax, home),
          preview,
        )
      );

      const distance = h("input", {
        type: "text", inputmode: "decimal", name: "distance_m", placeholder: "1.5", size: 6,
        "data-control": "rig-auto-verge", "data-testid": "rig-distance", "aria-label": "target distance, metres",
      });
      const go = h("button", { type: "submit", class: "primary", "data-control": "rig-auto-verge", "data-testid": "rig-auto-verge" }, "Verge for this distance");
      const table = h("textarea", {
        name: "table", rows: 5, class: "rig-table", placeholder: "-2 1.0 0.5\n-2 2.0 1.5",
        "data-control": "rig-auto-verge", "data-testid": "rig-table", "aria-label": "measured range errors",
      });
      controlElements.push(distance, go, table);
      const answer = h("div", { class: "rig-answer", "data-testid": "rig-auto-answer" });
      const form = h(
        "form",
        { class: "rig-auto-form" },
        h("label", {}, "target distance ", distance, " m"),
        go,
      );
      form.addEventListener("submit", (event) => {
        event.preventDefault();
        const value = parseDistance(distance.value);
        const rows = parseTable(table.value);
        if (typeof value === "string" || typeof rows === "string") {
          replace(answer, h("p", { class: "rig-message error" }, typeof value === "string" ? value : (rows as string)));
          return;
        }
        replace(answer, h("p", { class: "rig-message pending" }, `auto-verge for ${value} m: asking…`));
        busy = true;
        setDisabled(true);
        lastCommandAt = performance.now();
        context.api
          .post("/api/rig/auto-verge", { distance_m: value, wait_s: 0, table: rows })
          .then((a) => {
            const s = autoVergeSummary(a);
            replace(
              answer,
              h("p", { class: "rig-headline", "data-testid": "rig-auto-headline" }, s.headline),
              h("ul", { class: "rig-why" }, ...s.why.map((line) => h("li", {}, line))),
              h("p", { class: "rig-calibration", "data-testid": "rig-auto-calibration" }, s.calibration),
              ...s.notes.map((n) => h("p", { class: "warning" }, n)),
            );
            render(a.command.state);
          })
          .catch((e: unknown) =>
            replace(answer, h("p", { class: "rig-message error" }, `auto-verge for ${value} m: ${e instanceof ApiError ? e.message : String(e)}`)),
          )
          .finally(() => {
            busy = false;
            setDisabled(false);
            lastCommandAt = performance.now();
            schedule(0);
          });
      });
      controls.push(
        h(
          "section",
          { class: "panel rig-auto" },
          h("h2", {}, "Auto-verge to a distance"),
          h("p", { class: "muted small" }, "Moves to the verge position with the smallest expected range error there, and says which calibration the live pipeline will use. Nothing is activated."),
          h(
            "div",
            { class: "rig-auto-body" },
            h(
              "div",
              {},
              form,
              h(
                "details",
                { class: "rig-table-box" },
                h("summary", {}, "measured range errors (optional; else the calibrations' own figures)"),
                h("label", { class: "muted small" }, "one row a line: verge steps, distance m, range error % (measured − true)"),
                table,
              ),
            ),
            answer,
          ),
        ),
      );
    }
    let stopButton: HTMLButtonElement | null = null;
    if (canStop) {
      stopButton = h("button", { type: "button", class: "stop rig-stop", "data-control": "rig-stop", "data-testid": "rig-stop" }, "STOP");
      stopButton.addEventListener("click", () => {
        // never disabled: a stop goes out even while another command waits
        say("STOP: sending…", "pending");
        lastCommandAt = performance.now();
        context.api
          .post("/api/rig/stop")
          .then((a) => {
            say(`motors stopped at ${signed(a.targets.L)} / ${signed(a.targets.R)} steps`, "done");
            render(a.state);
          })
          .catch((e: unknown) => say(`STOP: ${e instanceof ApiError ? e.message : String(e)}`, "error"));
      });
    }
    let latched = false; // the controller latched SHUTDOWN: it refuses every motion command
    const setDisabled = (disabled: boolean) => {
      for (const element of controlElements) element.disabled = disabled || latched;
    };
    const shutdown = h("p", { class: "rig-shutdown", role: "alert", "data-testid": "rig-shutdown", hidden: true });

    const head = h("div", { class: "rig-head" }, h("span", { class: "muted" }, "steppers"), statePill, controller, stopButton);
    const view = h(
      "div",
      { class: "rig", "data-testid": "view-rig" },
      head,
      shutdown,
      message,
      verge,
      h("div", { class: "rig-grid" }, axisCards.L.element, axisCards.R.element, convergence, ...controls),
    );
    root.append(view);

    const render = (s: RigState) => {
      latest = s;
      const label = stateLabel(s);
      statePill.className = `pill big ${label.tone}`;
      statePill.textContent = label.text;
      const down = latchedShutdown(s);
      controller.textContent = down ? down.port : s.controller;
      shutdown.hidden = down === null;
      shutdown.textContent = down ? down.line : "";
      if (latched !== (down !== null)) {
        latched = down !== null;
        setDisabled(busy);
      }
      for (const axis of AXES) {
        const card = axisCards[axis];
        card.position.textContent = signed(s.positions[axis]);
        card.target.textContent = signed(s.targets[axis]);
        card.angle.textContent = signed(s.angles.commanded_deg[axis], 2);
        card.limits.textContent = s.limits ? `soft limits ${limitsText(s.limits[axis])}` : "soft limits not read yet";
        const inputs = limitInputs[axis];
        if (inputs && s.limits && !limitEdits.has(axis) && !inputs.includes(document.activeElement as HTMLInputElement)) {
          inputs[0].value = String(s.limits[axis][0]);
          inputs[1].value = String(s.limits[axis][1]);
        }
        card.element.classList.toggle("moving", s.positions[axis] !== s.targets[axis]);
      }
      commanded.value.textContent = fmt(s.angles.commanded_convergence_deg, 2);
      estimated.value.textContent = fmt(s.angles.estimated_convergence_deg, 2);
      estimated.unit.hidden = s.angles.estimated_convergence_deg === null;
      symmetric.value.textContent = s.verge_steps === null ? "apart" : signed(s.verge_steps);
      symmetric.unit.hidden = s.verge_steps === null;
      estimateSource.textContent = s.angles.estimated_convergence_deg === null
        ? "estimated: none here (no calibration made at this position)"
        : `estimated by the calibration in use, ${s.angles.estimate_source ?? ""}: the loose mount makes it differ from the commanded angle`;
      replace(calibration, "calibration in use: ", calibrationLine(s.calibration),
        ...s.calibration.warnings.map((w) => h("span", { class: "warning-inline" }, ` · ${w}`)));
      const [lo, hi] = sliderRange(s.limits);
      slider.min = String(lo);
      slider.max = String(hi);
      sliderMin.textContent = signed(lo);
      sliderMax.textContent = signed(hi);
      if (!dragging && s.targets.L === s.targets.R) {
        slider.value = String(s.targets.L);
        preview.textContent = sliderPreview(s.targets.L, s.angles.deg_per_step);
      } else if (!dragging) {
        preview.textContent = `axes apart (${signed(s.targets.L)} / ${signed(s.targets.R)}): move the slider to send both to one position`;
      }
    };

    // --- polling: GET /api/rig/state, fast while moving or just after a command
    let timer: ReturnType<typeof setTimeout> | null = null;
    let stopped = false;
    let inFlight = false;
    const poll = () => {
      timer = null;
      if (stopped || inFlight) return;
      inFlight = true;
      context.api
        .get("/api/rig/state")
        .then((s) => {
          if (!busy) render(s);
        })
        .catch((e: unknown) => {
          statePill.className = "pill big offline";
          statePill.textContent = e instanceof ApiError ? e.message : "service not answering";
        })
        .finally(() => {
          inFlight = false;
          schedule(pollDelay(latest, performance.now() - lastCommandAt));
        });
    };
    const schedule = (ms: number) => {
      if (stopped) return;
      if (timer !== null) clearTimeout(timer);
      timer = setTimeout(poll, ms);
    };
    poll();
    return () => {
      stopped = true;
      if (timer !== null) clearTimeout(timer);
    };
  },
};
