// Calibrate: a wizard from a chessboard capture to a draft stereo version (issue 6).
// 1 setup (board, square, medium, the verge position), 2 capture (live raw images with the
// detected corners, Grab / Auto, coverage bars and the poses still missing), 3 run (finish the
// session into a dataset, the stereo job with its progress, cancel), 4 results (RMS, per-view
// errors with the outliers marked and more marked by hand, "Calibrate again without N views" with
// the old RMS beside the new, the rectified preview, range uncertainty: calibrate/results.ts).
// docs/capture.md, docs/jobs.md.
// Operator and admin drive it; other roles see the open session's and the running job's progress.
import type { components } from "../api/schema";
import { fmt, h, replace, shownSize } from "../dom";
import { coverageHints, coverageRows, pairsText, parseBoard, simulatedBoardHint, timeLeft, LOW_PERCENT, type Coverage, type CoverageRow } from "../calibrate/logic";
import { showResults } from "../calibrate/results";
import { loadImage, message, say } from "../calibrate/ui";
import "../calibrate/calibrate.css";
import { withJobKinds } from "../calibrate/jobs/panel";
import type { View, ViewContext } from "./view";

type Session = components["schemas"]["SessionPublic"];
type Grab = components["schemas"]["GrabPublic"];
type Job = components["schemas"]["JobPublic"];
type Side = "left" | "right";

const STEPS = ["Setup", "Capture", "Run", "Results"];

function line(testid: string): HTMLElement {
  return h("p", { class: "cal-line", "data-testid": testid, role: "status" }, "");
}

/** Coverage bars of one camera, 0-100 %, from the rows the hints read too (amber: low). */
function coverageBars(side: Side, rows: CoverageRow[]): HTMLElement {
  return h(
    "div",
    { "data-testid": `cal-coverage-${side}` },
    h("h3", {}, `${side} camera`),
    ...rows.map((row) => {
      const value = row[side];
      const tone = value >= 100 ? " full" : value < LOW_PERCENT ? " low" : "";
      return h(
        "div",
        { class: "cal-bar" },
        h("span", {}, row.label),
        h("div", { class: "cal-track" }, h("div", { class: `cal-fill${tone}`, style: `width: ${value}%` })),
        h("span", { class: "num", "data-testid": `cal-cov-${side}-${row.key}` }, `${value} %`),
      );
    }),
  );
}

/** The camera source's line: how to start the simulated chessboard when the simulated cameras
 * show something else (health's cameras detail names the URL); nothing otherwise. */
function simulatedLine(context: ViewContext): HTMLElement {
  const el = h("p", { class: "cal-line warn cal-sim", "data-testid": "cal-sim-hint", hidden: true }, "");
  context.api
    .get("/api/health")
    .then((health) => {
      const hint = simulatedBoardHint(health.parts?.cameras?.detail);
      el.textContent = hint;
      el.hidden = hint === "";
    })
    .catch(() => undefined);
  return el;
}

/** A camera image with an SVG over it for the corners (image pixels: the raw frame). */
function frame(side: Side): { element: HTMLElement; img: HTMLImageElement; svg: SVGSVGElement; caption: HTMLElement } {
  const img = h("img", { alt: `${side} camera`, "data-testid": `cal-image-${side}` });
  const svg = document.createElementNS("http://www.w3.org/2000/svg", "svg");
  svg.setAttribute("preserveAspectRatio", "none");
  svg.dataset.testid = `cal-corners-${side}`;
  const caption = h("figcaption", {}, `${side} camera (raw)`);
  const box = h("div", { class: "cal-frame" }, img);
  box.append(svg);
  return { element: h("figure", { class: "cal-figure" }, box, caption), img, svg, caption };
}

function drawCorners(svg: SVGSVGElement, img: HTMLImageElement, corners: number[][] | null | undefined): void {
  while (svg.firstChild) svg.removeChild(svg.firstChild);
  const { width: w, height: hgt } = shownSize(img);
  if (w > 0) svg.setAttribute("viewBox", `0 0 ${w} ${hgt}`); // else set when the first frame loads
  if (!corners || corners.length === 0) return;
  const ns = "http://www.w3.org/2000/svg";
  const poly = document.createElementNS(ns, "polyline");
  poly.setAttribute("points", corners.map(([x, y]) => `${x},${y}`).join(" "));
  svg.append(poly);
  const r = Math.max(3, w / 150);
  for (const [x, y] of corners) {
    const c = document.createElementNS(ns, "circle");
    c.setAttribute("cx", String(x));
    c.setAttribute("cy", String(y));
    c.setAttribute("r", String(r));
    svg.append(c);
  }
}

function coverBoth(left: Coverage | null | undefined, right: Coverage | null | undefined): HTMLElement[] {
  const rows = coverageRows(left, right);
  return [coverageBars("left", rows), coverageBars("right", rows)];
}

function jobLine(job: Job): string {
  const stage = job.stage && job.stage !== job.state ? ` · ${job.stage}` : "";
  const left = job.state === "running" ? ` · ${timeLeft(job.eta_s)}` : "";
  return `job ${job.id} (${job.kind}): ${job.state}${stage} · ${fmt(job.percent, 0, "%")}${left}`;
}

function progressBar(testid: string): { element: HTMLElement; set: (percentDone: number) => void } {
  const fill = h("div", { style: "width: 0%" });
  const element = h("div", { class: "cal-progress", "data-testid": testid, role: "progressbar" }, fill);
  return {
    element,
    set: (p: number) => {
      const v = Math.max(0, Math.min(100, p));
      fill.style.width = `${v}%`;
      element.setAttribute("aria-valuenow", String(Math.round(v)));
    },
  };
}

/** What a role that may not capture sees: the open session and the running job, read-only. */
function mountReadOnly(root: HTMLElement, context: ViewContext): () => void {
  const body = h("div", { "data-testid": "cal-readonly" }, "reading the capture sessions…");
  root.append(
    h(
      "div",
      { class: "cal", "data-testid": "view-calibrate" },
      h("section", { class: "panel" }, h("h2", {}, "Calibration in progress"), h("p", { class: "muted" }, "Read only: an operator runs the wizard."), body),
    ),
  );
  const bar = progressBar("cal-job-progress");
  const refresh = async () => {
    try {
      const [sessions, jobs] = await Promise.all([context.api.get("/api/capture/sessions"), context.api.get("/api/jobs", { query: { limit: 5 } })]);
      const open = sessions.find((s) => s.state === "open");
      const running = jobs.find((j) => j.state === "running" || j.state === "queued");
      const parts: (Node | string)[] = [];
      if (open) {
        parts.push(
          h("p", { class: "big" }, `capture session ${open.id} by ${open.created_by}: ${open.board} board, ${open.medium}, `, h("span", { class: "cal-count" }, String(open.pairs)), ` pairs kept of ${open.grabs} grabs`),
          h("div", { class: "cal-cover" }, ...coverBoth(open.coverage?.left, open.coverage?.right)),
        );
        if (open.auto_reason) parts.push(h("p", { class: "cal-line warn" }, `auto: ${open.auto_reason}`));
      } else parts.push(h("p", { class: "big" }, "no capture session is open"));
      if (running) {
        bar.set(running.percent);
        parts.push(h("p", { class: "big" }, jobLine(running)), bar.element);
      } else parts.push(h("p", { class: "muted" }, "no calibration job is running"));
      replace(body, ...parts);
    } catch (error) {
      replace(body, h("p", { class: "cal-line bad" }, message(error)));
    }
  };
  void refresh();
  const timer = setInterval(() => void refresh(), 2000);
  return () => clearInterval(timer);
}

export const calibrateView: View = {
  id: "calibrate",
  title: "Calibrate",
  mount(root, context) {
    if (!context.may("capture") || !context.may("jobs")) return mountReadOnly(root, context);
    const api = context.api;
    const timers: ReturnType<typeof setInterval>[] = [];
    let stopped = false;
    let step = 0;
    let session: Session | null = null;
    let lastGrab: Grab | null = null;
    let job: Job | null = null;
    let board = "9x6";
    let squareMm = 25;
    let medium: "air" | "water" = "air";

    const stepList = h("ol", { class: "cal-steps", "data-testid": "cal-steps" });
    const body = h("section", { class: "panel", "data-testid": "cal-step" });
    const view = h("div", { class: "cal", "data-testid": "view-calibrate" }, stepList, body);
    root.append(view);

    const clearTimers = () => {
      while (timers.length) clearInterval(timers.pop());
    };
    const go = (next: number, render: () => void) => {
      clearTimers();
      step = next;
      view.dataset.step = STEPS[step]?.toLowerCase() ?? "";
      replace(stepList, ...STEPS.map((name, i) => h("li", { class: i === step ? "current" : i < step ? "done" : "" }, `${i + 1} ${name}`)));
      replace(body);
      render();
    };

    // --- 1 setup ---
    const setup = () => {
      const boardInput = h("input", { name: "board", value: board, "data-control": "cal-board", inputmode: "text" });
      const squareInput = h("input", { name: "square", type: "number", min: "1", max: "500", step: "0.1", value: String(squareMm), "data-control": "cal-square" });
      const mediumSelect = h("select", { name: "medium", "data-control": "cal-medium" }, h("option", { value: "air" }, "air"), h("option", { value: "water" }, "water"));
      mediumSelect.value = medium;
      const verge = h("span", { class: "big", "data-testid": "cal-verge" }, "reading…");
      const status = line("cal-setup-line");
      const resume = h("div", { class: "cal-actions" });
      const start = h("button", { class: "big", "data-control": "cal-start", type: "submit" }, "Start capture");
      const form = h(
        "form",
        { novalidate: true },
        h("h2", {}, "1 · Board and medium"),
        h(
          "div",
          { class: "cal-form" },
          h("label", {}, "board (inner corners, cols × rows)", boardInput),
          h("label", {}, "square size (mm)", squareInput),
          h("label", {}, "medium", mediumSelect),
          h("div", {}, h("span", { class: "muted" }, "verge position now: "), verge),
        ),
        h("div", { class: "cal-actions" }, start),
        status,
        simulatedLine(context),
        resume,
      );
      form.addEventListener("submit", (event) => {
        event.preventDefault();
        const parsed = parseBoard(boardInput.value);
        const mm = Number(squareInput.value);
        if (!parsed) return say(status, "board: give the inner corners as COLSxROWS, e.g. 9x6", "bad");
        if (!(mm > 0 && mm <= 500)) return say(status, "square size: a length in mm above 0", "bad");
        board = `${parsed.cols}x${parsed.rows}`;
        squareMm = mm;
        medium = mediumSelect.value === "water" ? "water" : "air";
        start.disabled = true;
        say(status, "opening a capture session…");
        api
          .post("/api/capture/sessions", { board, square_m: squareMm / 1000, medium })
          .then((s) => {
            session = s;
            go(1, capture);
          })
          .catch((error) => {
            start.disabled = false;
            say(status, message(error), "bad");
          });
      });
      body.append(form);
      api
        .get("/api/rig/state")
        .then((state) => {
          verge.textContent = state.verge_steps === null ? "not symmetric (L and R differ)" : `S = ${state.verge_steps} steps`;
        })
        .catch((error) => (verge.textContent = message(error)));
      api
        .get("/api/jobs", { query: { limit: 5 } })
        .then((jobs) => {
          const running = jobs.find((j) => j.kind === "stereo" && (j.state === "running" || j.state === "queued"));
          if (!running || stopped || step !== 0) return;
          resume.prepend(
            h("div", { class: "cal-actions" },
              h("span", { class: "cal-line warn" }, `stereo job ${running.id} is ${running.state} (${fmt(running.percent, 0, "%")})`),
              h("button", { "data-control": "cal-follow", onclick: () => {
                job = running;
                session = null;
                go(2, run);
              } }, "Follow it"),
            ),
          );
        })
        .catch(() => undefined);
      api
        .get("/api/capture/sessions")
        .then((sessions) => {
          const open = sessions.find((s) => s.state === "open");
          if (!open || stopped) return;
          const row = h("div", { class: "cal-actions" });
          resume.append(row);
          replace(
            row,
            h("span", { class: "cal-line warn" }, `session ${open.id} (${open.board}, ${open.pairs} pairs, by ${open.created_by}) is open`),
            h("button", { "data-control": "cal-resume", onclick: () => {
              session = open;
              board = open.board;
              squareMm = +(open.square_m * 1000).toFixed(2);
              medium = open.medium as "air" | "water";
              go(1, capture);
            } }, "Resume it"),
            h("button", { "data-control": "cal-drop-open", onclick: () => {
              api.request("delete", "/api/capture/sessions/{session_id}", { params: { session_id: open.id } })
                .then(() => replace(row, h("span", { class: "cal-line ok" }, `session ${open.id} dropped`)))
                .catch((error) => say(status, message(error), "bad"));
            } }, "Drop it"),
          );
        })
        .catch(() => undefined);
    };

    // --- 2 capture ---
    const capture = () => {
      const s0 = session as Session;
      const frames = { left: frame("left"), right: frame("right") };
      const count = h("span", { class: "cal-count", "data-testid": "cal-pairs" }, String(s0.pairs));
      const grabLine = line("cal-grab-line");
      const advice = h("ul", { class: "cal-advice", "data-testid": "cal-advice" });
      const cover = h("div", { class: "cal-cover" });
      const grab = h("button", { class: "big", "data-control": "cal-grab" }, "Grab");
      const auto = h("input", { type: "checkbox", "data-control": "cal-auto" });
      auto.checked = s0.auto;
      const finish = h("button", { class: "big", "data-control": "cal-finish" }, "Finish and calibrate");
      const drop = h("button", { "data-control": "cal-drop" }, "Drop session");
      const head = h("h2", {}, `2 · Capture: session ${s0.id}, ${s0.board} board, ${+(s0.square_m * 1000).toFixed(2)} mm, ${s0.medium}`);
      const imageLine = h("p", { class: "muted", "data-testid": "cal-image-line" }, "waiting for the cameras…");

      const render = (s: Session) => {
        session = s;
        count.textContent = String(s.pairs);
        finish.disabled = s.pairs < s.min_pairs;
        finish.title = finish.disabled ? `needs ${s.min_pairs} kept pairs` : "";
        const rows = coverageRows(s.coverage?.left, s.coverage?.right);
        replace(cover, coverageBars("left", rows), coverageBars("right", rows));
        const hints = coverageHints(rows, s.pairs, s.min_pairs, Boolean(s.coverage?.left && s.coverage?.right));
        replace(advice, ...hints.map((hint) => h("li", { class: hint.tone }, hint.text)));
        if (s.auto && s.auto_reason) say(grabLine, `auto: ${s.auto_reason}`, "warn");
      };
      const showGrab = (g: Grab) => {
        lastGrab = g;
        for (const side of ["left", "right"] as Side[]) drawCorners(frames[side].svg, frames[side].img, g.corners?.[side] ?? null);
        if (g.kept) say(grabLine, `pair ${g.seq} kept: ${pairsText(g.pairs)}`, "ok");
        else say(grabLine, `not kept: ${g.reason}`, "warn");
      };

      grab.addEventListener("click", () => {
        grab.disabled = true;
        say(grabLine, "grabbing a still pair…");
        api
          .post("/api/capture/sessions/{session_id}/grab", undefined, { params: { session_id: s0.id } })
          .then((g) => {
            showGrab(g);
            return api.get("/api/capture/sessions/{session_id}", { params: { session_id: s0.id } });
          })
          .then(render)
          .catch((error) => say(grabLine, message(error), "bad"))
          .finally(() => (grab.disabled = false));
      });
      auto.addEventListener("change", () => {
        const on = auto.checked;
        say(grabLine, on ? "switching the auto mode on…" : "switching the auto mode off…");
        api
          .post("/api/capture/sessions/{session_id}/auto", { on }, { params: { session_id: s0.id } })
          .then((s) => {
            render(s);
            say(grabLine, on ? "auto mode on: hold the board still in a new pose" : "auto mode off", "ok");
          })
          .catch((error) => {
            auto.checked = !on;
            say(grabLine, message(error), "bad");
          });
      });
      drop.addEventListener("click", () => {
        drop.disabled = true;
        api
          .request("delete", "/api/capture/sessions/{session_id}", { params: { session_id: s0.id } })
          .then(() => {
            session = null;
            go(0, setup);
          })
          .catch((error) => {
            drop.disabled = false;
            say(grabLine, message(error), "bad");
          });
      });
      finish.addEventListener("click", () => go(2, run));

      body.append(
        head,
        h(
          "div",
          { class: "cal-capture" },
          h(
            "div",
            {},
            imageLine,
            h("div", { class: "cal-images" }, frames.left.element, frames.right.element),
            h(
              "div",
              { class: "cal-actions" },
              grab,
              h("label", { class: "check big" }, auto, "Auto: keep a pair each time the board holds still in a new pose"),
            ),
            grabLine,
            simulatedLine(context),
          ),
          h(
            "div",
            { class: "cal-side" },
            h("p", { class: "big" }, "kept pairs: ", count, h("span", { class: "muted" }, ` (at least ${s0.min_pairs})`)),
            h("div", { class: "cal-actions" }, finish, drop),
            h("h3", {}, "Coverage ", h("span", { class: "muted" }, "(100 % = every pose ROS's calibrator asks for)")),
            cover,
            h("h3", {}, "Still missing"),
            advice,
          ),
        ),
      );
      render(s0);
      if (lastGrab && lastGrab.session === s0.id) showGrab(lastGrab);

      // the raw camera images (the corners are in their pixels), two a second at most
      let loading = false;
      const loadFrames = async () => {
        if (loading || stopped) return;
        loading = true;
        try {
          for (const side of ["left", "right"] as Side[]) {
            const img = frames[side].img;
            const response = await loadImage(api, `/api/rig/frames/${side}.jpg`, img);
            if (!response.ok) {
              imageLine.textContent = response.status === 503 ? "no frame from the cameras yet" : `camera image: ${response.status}`;
              continue;
            }
            const { width, height } = shownSize(img);
            if (width === 0) {
              imageLine.textContent = `the ${side} camera image did not decode`; // the overlay waits
              continue;
            }
            frames[side].svg.setAttribute("viewBox", `0 0 ${width} ${height}`);
            imageLine.textContent = `live camera images, ${width}×${height} px; corners of the last grab drawn over them`;
          }
        } catch {
          imageLine.textContent = "the camera images do not load";
        } finally {
          loading = false;
        }
      };
      void loadFrames();
      timers.push(setInterval(() => void loadFrames(), 600));
      timers.push(
        setInterval(() => {
          api
            .get("/api/capture/sessions/{session_id}", { params: { session_id: s0.id } })
            .then((s) => {
              if (step === 1 && !stopped) render(s);
            })
            .catch(() => undefined);
        }, 1500),
      );
    };

    // --- 3 run ---
    const run = () => {
      const s = session;
      const stage = h("p", { class: "big", "data-testid": "cal-job-line" }, s ? `finishing session ${s.id}…` : "");
      const bar = progressBar("cal-job-progress");
      const status = line("cal-run-line");
      const cancel = h("button", { class: "big", "data-control": "cal-cancel", disabled: true }, "Cancel the job");
      const back = h("button", { "data-control": "cal-again", onclick: () => go(0, setup) }, "Back to setup");
      back.hidden = true;
      body.append(h("h2", {}, "3 · Calibrating"), stage, bar.element, status, h("div", { class: "cal-actions" }, cancel, back));

      const follow = (id: number) => {
        let busy = false;
        timers.push(
          setInterval(() => {
            if (busy || stopped) return;
            busy = true;
            api
              .get("/api/jobs/{job_id}", { params: { job_id: id } })
              .then((j) => {
                job = j;
                stage.textContent = jobLine(j);
                bar.set(j.percent);
                if (j.state === "finished" && j.result_version_id !== null) go(3, results);
                else if (j.state === "failed" || j.state === "cancelled") {
                  clearTimers();
                  cancel.disabled = true;
                  back.hidden = false;
                  say(status, j.state === "failed" ? `the job failed: ${j.error}` : "the job was cancelled", "bad");
                }
              })
              .catch((error) => say(status, message(error), "bad"))
              .finally(() => (busy = false));
          }, 500),
        );
      };
      cancel.addEventListener("click", () => {
        if (!job) return;
        cancel.disabled = true;
        say(status, "cancelling…");
        api
          .post("/api/jobs/{job_id}/cancel", undefined, { params: { job_id: job.id } })
          .then((j) => say(status, `job ${j.id} ${j.state}`, "warn"))
          .catch((error) => say(status, message(error), "bad"));
      });

      if (!s && job) {
        // a job started before (the view was left while it ran): follow it
        stage.textContent = jobLine(job);
        bar.set(job.percent);
        cancel.disabled = false;
        follow(job.id);
        return;
      }
      if (!s) return;
      api
        .post("/api/capture/sessions/{session_id}/finish", undefined, { params: { session_id: s.id } })
        .then((done) => {
          stage.textContent = `session ${s.id}: ${done.pairs.length} pairs stored as dataset ${done.dataset}; starting the stereo job…`;
          return api.post("/api/jobs", {
            kind: "stereo",
            dataset: done.dataset,
            board: s.board,
            square_m: s.square_m,
            medium: s.medium as "air" | "water",
            verge_steps: done.verge_steps ?? null,
            fix_k3: false, // the first solve fits k3; the results offer it held at 0
          });
        })
        .then((j) => {
          job = j;
          session = null;
          stage.textContent = jobLine(j);
          cancel.disabled = false;
          follow(j.id);
        })
        .catch((error) => {
          say(status, message(error), "bad");
          back.hidden = false;
        });
    };

    // --- 4 results (calibrate/results.ts: the outliers removable, the rectified preview) ---
    const results = () =>
      showResults(body, { api, every: (fn, ms) => timers.push(setInterval(fn, ms)), stopped: () => stopped, restart: () => go(0, setup) }, job as Job);

    go(0, setup);
    return () => {
      stopped = true;
      clearTimers();
      for (const img of view.querySelectorAll("img")) if (img.src.startsWith("blob:")) URL.revokeObjectURL(img.src);
    };
  },
};

// the job kinds (verged model, underwater, distance curve) above the stereo wizard
calibrateView.mount = withJobKinds(calibrateView.mount);
